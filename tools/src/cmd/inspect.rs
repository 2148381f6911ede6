//! `tfdqn inspect FILE.tfdqn [--json -]`: what a policy blob holds, and
//! whether the runtime would fly it.
//!
//! The structure is decoded with `RawBlob::parse` so a damaged blob still
//! shows its header and CRC; the verdict is the runtime loader's
//! (`Blob::load`), and a blob it refuses exits non-zero with its error.

use std::path::PathBuf;

use anyhow::Context as _;
use runtime::format::{Activation, Footprint, LayerKind};
use runtime::{ActionSet, Blob, Contract, RawBlob, OBS_LEN};
use serde_json::json;

/// Arguments of `tfdqn inspect`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The `.tfdqn` policy blob.
    pub file: PathBuf,
    /// Also write the report as JSON: `-` for standard output (then the
    /// text report is left out), or a file path.
    #[arg(long)]
    pub json: Option<String>,
}

fn f32s(bytes: &[u8]) -> Vec<f32> {
    bytes
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

fn i32s(bytes: &[u8]) -> Vec<i32> {
    bytes
        .chunks_exact(4)
        .map(|c| i32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

fn range<T: PartialOrd + Copy>(v: &[T]) -> Option<(T, T)> {
    let first = *v.first()?;
    Some(v.iter().fold((first, first), |(lo, hi), &x| {
        (if x < lo { x } else { lo }, if x > hi { x } else { hi })
    }))
}

/// The report as JSON, from the structure alone.
fn report(raw: &RawBlob<'_>, file_bytes: usize) -> serde_json::Value {
    let b = &raw.body;
    let scales = f32s(b.input.scales);
    let zps: Vec<i8> = b.input.zero_points.iter().map(|&z| z as i8).collect();
    let mut total_params = 0usize;
    let mut total_macs = 0usize;
    let layers: Vec<serde_json::Value> = b
        .layers
        .kept
        .iter()
        .enumerate()
        .map(|(idx, l)| {
            let (n_in, n_out) = (usize::from(l.in_len), usize::from(l.out_len));
            let params = n_in * n_out + n_out;
            total_params += params;
            total_macs += n_in * n_out;
            let ws = f32s(l.weight_scales);
            let weights: Vec<i8> = l.weights.iter().map(|&w| w as i8).collect();
            let mults = i32s(l.multipliers);
            let shifts: Vec<i8> = l.shifts.iter().map(|&s| s as i8).collect();
            let out = l.output;
            json!({
                "index": idx,
                "kind": match LayerKind::from_wire(l.kind) { Some(LayerKind::Dense) => "dense".to_string(), Some(LayerKind::Conv2d) => "conv2d".to_string(), None => format!("unknown({})", l.kind) },
                "activation": match Activation::from_wire(l.activation) {
                    Some(Activation::Identity) => "none".to_string(),
                    Some(Activation::Relu) => "relu".to_string(),
                    None => format!("unknown({})", l.activation),
                },
                "in": n_in,
                "out": n_out,
                "params": params,
                "macs": n_in * n_out,
                "weight_int8_range": range(&weights),
                "weight_scale_range": range(&ws),
                "bias_int32_range": range(&i32s(l.bias)),
                "multiplier_range": range(&mults),
                "shift_range": range(&shifts),
                "output_scale": out.scale,
                "output_zero_point": out.zero_point,
                // The real interval an int8 output covers (for the last
                // layer, one accumulator step instead).
                "output_real_range": [
                    out.scale * (-128.0 - f32::from(out.zero_point)),
                    out.scale * (127.0 - f32::from(out.zero_point)),
                ],
            })
        })
        .collect();
    let e = b.metadata.envelope;
    let vehicles: Vec<serde_json::Value> = e
        .vehicles()
        .iter()
        .map(|v| {
            json!({
                "step_m": v.step_m,
                "h_min_m": v.h_min_m,
                "h_max_m": v.h_max_m,
                "n_levels": v.n_levels,
                "footprint": match Footprint::from_wire(v.footprint) {
                    Some(Footprint::Square) => "square".to_string(),
                    Some(Footprint::Disk) => "disk".to_string(),
                    None => format!("unknown({})", v.footprint),
                },
                "fov_half_angle_deg": v.fov_half_angle_deg,
            })
        })
        .collect();
    let envelope = json!({
        "vehicles": vehicles,
        "side_m": e.side_m,
        "buildings": e.buildings,
        "target_speed": e.target_speed,
    });
    let h = b.header;
    json!({
        "file_bytes": file_bytes,
        "format_version": h.version,
        "spec_id": format!("{:#010x}", h.spec_id),
        "spec_id_matches_runtime": Contract::from_id(h.spec_id).is_some(),
        "contract": Contract::from_id(h.spec_id).map(Contract::name),
        "obs_len": h.obs_len,
        "action_set": ActionSet::from_wire(h.action_set).map_or_else(|| format!("unknown({})", h.action_set), |s| s.name().to_string()),
        "n_actions": ActionSet::from_wire(h.action_set).map(ActionSet::len),
        "metadata": {
            "scenario": b.metadata.scenario,
            "training_steps": b.metadata.training_steps,
            "tool_version": b.metadata.tool_version,
        },
        "export_gate": {
            "states": b.metadata.gate.states,
            "agreeing": b.metadata.gate.agreeing,
            "agreement": b.metadata.gate.agreement(),
            "min_agreement": f64::from(b.metadata.gate.min_agreement_ppm) / 1e6,
            "passed": b.metadata.gate.passed(),
        },
        "envelope": envelope,
        "input": {
            "features": scales.len(),
            "scale_range": range(&scales),
            "zero_point_range": range(&zps),
        },
        "layers": layers,
        "n_layers": b.layers.found,
        "params": total_params,
        "macs_per_decision": total_macs,
        "crc": {
            "stored": format!("{:#010x}", raw.stored_crc),
            "computed": format!("{:#010x}", raw.computed_crc),
            "verifies": raw.crc_ok(),
        },
        "trailing_bytes": raw.trailing,
    })
}

/// A JSON number as Rust prints it (`2`, not `2.0`).
fn num(v: &serde_json::Value) -> String {
    v.as_f64()
        .map_or_else(|| "?".to_string(), |x| x.to_string())
}

/// `a` for `[a, a]`, `a-b` for `[a, b]`.
fn span(r: &serde_json::Value) -> String {
    if r[0] == r[1] {
        num(&r[0])
    } else {
        format!("{}-{}", num(&r[0]), num(&r[1]))
    }
}

fn print_text(path: &str, v: &serde_json::Value, verdict: &str) -> anyhow::Result<()> {
    let crc = &v["crc"];
    crate::outln!(
        "{path}: {} bytes, format v{}, CRC {} ({})",
        v["file_bytes"],
        v["format_version"],
        crc["stored"].as_str().unwrap_or("?"),
        if crc["verifies"].as_bool() == Some(true) {
            "verifies".to_string()
        } else {
            format!(
                "does not verify: computed {}",
                crc["computed"].as_str().unwrap_or("?")
            )
        }
    )?;
    crate::outln!(
        "observation spec {} ({}), {} features; action set {}",
        v["spec_id"].as_str().unwrap_or("?"),
        if v["spec_id_matches_runtime"].as_bool() == Some(true) {
            "this runtime's"
        } else {
            "not this runtime's"
        },
        v["obs_len"],
        v["action_set"].as_str().unwrap_or("?"),
    )?;
    let m = &v["metadata"];
    crate::outln!(
        "trained on {} for {} steps; written by {}",
        m["scenario"],
        m["training_steps"],
        m["tool_version"]
    )?;
    let g = &v["export_gate"];
    match (g["passed"].as_bool(), g["agreement"].as_f64()) {
        (Some(passed), Some(agreement)) => crate::outln!(
            "export gate: {} ({:.2} % agreement on {} calibration states, bar {:.0} %)",
            if passed {
                "passed"
            } else {
                "FAILED (written with --allow-low-agreement)"
            },
            100.0 * agreement,
            g["states"],
            100.0 * g["min_agreement"].as_f64().unwrap_or(f64::NAN)
        )?,
        _ => crate::outln!("export gate: not measured (no export wrote this blob)")?,
    }
    let e = &v["envelope"];
    let vehicles: Vec<String> = e["vehicles"]
        .as_array()
        .map(Vec::as_slice)
        .unwrap_or_default()
        .iter()
        .map(|v| {
            format!(
                "{} m moves, {} levels {}-{} m, {} footprint at {} deg",
                num(&v["step_m"]),
                v["n_levels"],
                num(&v["h_min_m"]),
                num(&v["h_max_m"]),
                v["footprint"].as_str().unwrap_or("?"),
                num(&v["fov_half_angle_deg"]),
            )
        })
        .collect();
    crate::outln!(
        "envelope: {}; trained on arenas {} m, {} buildings, targets at {} m/tick",
        vehicles.join(" | "),
        span(&e["side_m"]),
        span(&e["buildings"]),
        span(&e["target_speed"])
    )?;
    let pair = |r: &serde_json::Value, prec: usize| match (r[0].as_f64(), r[1].as_f64()) {
        (Some(lo), Some(hi)) => format!("{lo:.prec$}..{hi:.prec$}"),
        _ => "-".to_string(),
    };
    let sci = |r: &serde_json::Value| match (r[0].as_f64(), r[1].as_f64()) {
        (Some(lo), Some(hi)) => format!("{lo:.2e}..{hi:.2e}"),
        _ => "-".to_string(),
    };
    crate::outln!(
        "input: {} features, scales {}, zero points {}",
        v["input"]["features"],
        sci(&v["input"]["scale_range"]),
        pair(&v["input"]["zero_point_range"], 0)
    )?;
    crate::outln!(
        "{:<5} {:<6} {:<5} {:>10} {:>7} {:>20} {:>10} {:>5} {:>16}",
        "layer",
        "kind",
        "act",
        "shape",
        "params",
        "weight scales",
        "out scale",
        "zp",
        "out range"
    )?;
    for l in v["layers"].as_array().into_iter().flatten() {
        crate::outln!(
            "{:<5} {:<6} {:<5} {:>10} {:>7} {:>20} {:>10.3e} {:>5} {:>16}",
            l["index"].to_string(),
            l["kind"].as_str().unwrap_or("?"),
            l["activation"].as_str().unwrap_or("?"),
            format!("{} -> {}", l["in"], l["out"]),
            l["params"].to_string(),
            sci(&l["weight_scale_range"]),
            l["output_scale"].as_f64().unwrap_or(f64::NAN),
            l["output_zero_point"].to_string(),
            pair(&l["output_real_range"], 3),
        )?;
    }
    crate::outln!(
        "{} layers, {} parameters, {} multiply-accumulates per decision",
        v["n_layers"],
        v["params"],
        v["macs_per_decision"]
    )?;
    if v["trailing_bytes"].as_u64().unwrap_or(0) > 0 {
        crate::outln!("{} bytes follow the CRC", v["trailing_bytes"])?;
    }
    crate::outln!("verdict: {verdict}")?;
    Ok(())
}

/// Runs `tfdqn inspect`.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let path = args.file.display().to_string();
    let bytes = runtime::host::policy_blob::read_blob_file(&args.file)?;
    // A blob whose structure does not even decode has nothing more to show.
    let raw = RawBlob::parse(&bytes).with_context(|| path.clone())?;
    let verdict = Blob::load(&bytes);
    let mut v = report(&raw, bytes.len());
    v["valid"] = json!(verdict.is_ok());
    v["error"] = json!(verdict.as_ref().err().map(ToString::to_string));
    v["runtime_obs_len"] = json!(OBS_LEN);
    let verdict_text = match &verdict {
        Ok(blob) => match runtime::host::policy_blob::gate_warning(&path, &blob.metadata().gate) {
            Some(warning) => {
                eprintln!("{warning}");
                "valid, but it FAILED its export gate: the runtime loads this blob".to_string()
            }
            None => "valid: the runtime loads this blob".to_string(),
        },
        Err(e) => format!("refused: {e}"),
    };
    match args.json.as_deref() {
        Some("-") => crate::output::write_json("-", &v)?,
        Some(dest) => {
            print_text(&path, &v, &verdict_text)?;
            crate::output::write_json(dest, &v)?;
        }
        None => print_text(&path, &v, &verdict_text)?,
    }
    verdict.map(|_| ()).with_context(|| path)
}
