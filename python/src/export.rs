//! A network trained in Python as a flash-ready blob
//! (`tfdqn._core.export_layers`, behind `tfdqn.export_torch`).
//!
//! The layers become the trainer's float network ([`trainer::net::QNet`]),
//! and from there the export is `tfdqn export`'s: calibration states from
//! the network's own shielded flights on the scenario, the same
//! quantiser, the same 98 % agreement gate and the scenario's envelope.
//! Only the metadata differs, and it says only what the caller states: the
//! training steps (0 when not given, which `tfdqn inspect` shows as
//! such) and the recipe, in the writer's name.

use std::path::Path;

use numpy::{PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use runtime::host::BlobMetadata;
use runtime::Contract;
use trainer::config::{Config, ObsContract};
use trainer::export::{calibration_states, MIN_AGREEMENT};
use trainer::net::QNet;

use crate::policy::value_error;

/// Longest recipe name kept in a blob's writer field.
pub const MAX_RECIPE_CHARS: usize = 64;

/// One linear layer as PyTorch stores it: weight `out x in`, bias `out`.
type Layer<'py> = (PyReadonlyArray2<'py, f32>, PyReadonlyArray1<'py, f32>);

/// The float network of `layers` (ReLU between them, none after the last),
/// its weights transposed to the trainer's `in x out`, checked.
fn network(layers: &[Layer<'_>]) -> anyhow::Result<QNet> {
    anyhow::ensure!(
        (2..=runtime::limits::MAX_LAYERS).contains(&layers.len()),
        "{} linear layers: the runtime flies 2 to {} (hidden layers and the head; \
         runtime::limits::MAX_LAYERS)",
        layers.len(),
        runtime::limits::MAX_LAYERS
    );
    let mut shape = vec![layers[0].0.shape()[1]];
    for (k, (w, b)) in layers.iter().enumerate() {
        let [rows, cols] = [w.shape()[0], w.shape()[1]];
        anyhow::ensure!(
            cols == shape[k],
            "layer {k} reads {cols} inputs, but the layer before gives {}",
            shape[k]
        );
        anyhow::ensure!(
            b.len() == rows,
            "layer {k}'s bias has {} entries for {rows} outputs",
            b.len()
        );
        anyhow::ensure!(
            rows <= runtime::limits::MAX_WIDTH,
            "layer {k} has {rows} outputs, more than the runtime's {} (runtime::limits::MAX_WIDTH)",
            runtime::limits::MAX_WIDTH
        );
        shape.push(rows);
    }
    anyhow::ensure!(
        Contract::of_len(shape[0]).is_some(),
        "the network reads {} features; an observation contract has {} (v1) or {} (v2)",
        shape[0],
        Contract::V1.len(),
        Contract::V2.len()
    );
    let mut net = QNet::new(&shape, false, 0);
    for (k, (w, b)) in layers.iter().enumerate() {
        let (rows, cols) = (shape[k + 1], shape[k]);
        let w = w.as_array();
        let b = b.as_array();
        anyhow::ensure!(
            w.iter().chain(b.iter()).all(|v| v.is_finite()),
            "layer {k} holds a value that is not finite"
        );
        net.params[2 * k] = (0..cols)
            .flat_map(|i| (0..rows).map(move |o| (i, o)))
            .map(|(i, o)| w[[o, i]])
            .collect();
        net.params[2 * k + 1] = b.to_vec();
    }
    net.sync();
    Ok(net)
}

/// Writes the blob of `layers` to `out` (and its report to
/// `<out>.export.json`), calibrated on `scenario` with `states` states;
/// returns the report as JSON text. Refuses, writing nothing, below the
/// agreement gate unless `allow_low_agreement`.
#[pyfunction]
#[pyo3(signature = (layers, scenario, out, steps, recipe, states, allow_low_agreement))]
#[allow(clippy::too_many_arguments, reason = "one per `export_torch` argument")]
pub fn export_layers(
    py: Python<'_>,
    layers: Vec<Layer<'_>>,
    scenario: &str,
    out: &str,
    steps: Option<u64>,
    recipe: Option<&str>,
    states: Option<usize>,
    allow_low_agreement: bool,
) -> PyResult<String> {
    let out = Path::new(out);
    if out.extension().is_none_or(|e| e != "tfdqn") {
        return Err(PyValueError::new_err(format!(
            "out_path {} must end in .tfdqn",
            out.display()
        )));
    }
    if let Some(r) = recipe {
        if r.chars().count() > MAX_RECIPE_CHARS || r.chars().any(char::is_control) {
            return Err(PyValueError::new_err(format!(
                "recipe {r:?}: at most {MAX_RECIPE_CHARS} printable characters"
            )));
        }
    }
    let defaults = Config::default_preset();
    let states = states.unwrap_or(defaults.calibration_states);
    if !(1..=trainer::config::MAX_CALIBRATION_STATES).contains(&states) {
        return Err(PyValueError::new_err(format!(
            "calibration_states must be 1 to {}, got {states}",
            trainer::config::MAX_CALIBRATION_STATES
        )));
    }
    let net = network(&layers).map_err(value_error)?;
    let run = || -> anyhow::Result<serde_json::Value> {
        let loaded = world::Scenario::load(scenario)?;
        let n_actions = loaded.uav.action_set().len();
        anyhow::ensure!(
            net.n_actions() == n_actions,
            "the network scores {} actions but {} offers {n_actions}",
            net.n_actions(),
            loaded.name
        );
        // The environment the calibration flights fly: the trainer's
        // defaults on this scenario, with the network's contract.
        let cfg = Config {
            scenario: scenario.to_owned(),
            observation: match Contract::of_len(net.shape[0]) {
                Some(Contract::V2) => ObsContract::V2,
                _ => ObsContract::V1,
            },
            ..defaults
        };
        let (calibration, masks) = calibration_states(&net, &loaded, states, &cfg);
        let writer = match recipe {
            Some(r) => format!("tfdqn-python {} (recipe: {r})", env!("CARGO_PKG_VERSION")),
            None => format!("tfdqn-python {}", env!("CARGO_PKG_VERSION")),
        };
        let meta = BlobMetadata::new(
            scenario,
            steps.unwrap_or(0),
            &writer,
            trainer::export::envelope(&loaded)?,
        );
        let (bytes, rep) = trainer::export::export(&net, &loaded, &calibration, &masks, &meta)?;
        eprintln!(
            "export {}: agreement {:.2} % of {} calibration states (int8 vs the float network, \
             move among the safe ones), {} bytes",
            out.display(),
            100.0 * rep.agreement,
            rep.states,
            rep.blob_bytes
        );
        let json = serde_json::json!({
            "source": "python",
            "blob": out.display().to_string(),
            "scenario": loaded.name,
            "env_steps": steps,
            "recipe": recipe,
            "min_agreement": MIN_AGREEMENT,
            "report": rep,
        });
        trainer::export::check_gate(&rep, allow_low_agreement, "allow_low_agreement=True")?;
        if let Some(dir) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .map_err(|e| anyhow::anyhow!("cannot create {}: {e}", dir.display()))?;
        }
        let text = serde_json::to_string_pretty(&json)? + "\n";
        trainer::output_file::write_atomic(out, &bytes)?;
        let mut report = out.as_os_str().to_owned();
        report.push(".export.json");
        trainer::output_file::write_atomic(Path::new(&report), text.as_bytes())?;
        Ok(json)
    };
    let json = py.detach(run).map_err(value_error)?;
    Ok(json.to_string())
}
