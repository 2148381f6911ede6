//! `tfdqn export`: a run or checkpoint to a flash-ready `.tfdqn` blob.

use std::path::{Path, PathBuf};

use anyhow::Context;
use runtime::host::BlobMetadata;
use trainer::export::{calibration_states, AgreementReport, MIN_AGREEMENT};
use world::Scenario;

use crate::output;

/// Arguments of `tfdqn export`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// A run folder (its latest checkpoint) or a checkpoint folder.
    pub run_or_checkpoint: PathBuf,
    /// Where to write the blob; the agreement report goes beside it as `<FILE>.export.json`.
    #[arg(long, value_name = "FILE.tfdqn")]
    pub out: PathBuf,
    /// Calibrate on this scenario instead of the one trained on.
    #[arg(long)]
    pub scenario: Option<String>,
    /// Calibration states (default: the run's `calibration_states`).
    #[arg(long, value_parser = crate::cmd::calibration_states_parser())]
    pub calibration_states: Option<usize>,
    /// Write the blob even when int8 and float argmaxes agree on fewer than 98 % of states.
    #[arg(long)]
    pub allow_low_agreement: bool,
}

/// Where the agreement report of blob `out` goes.
pub fn report_path(out: &Path) -> PathBuf {
    let mut s = out.as_os_str().to_owned();
    s.push(".export.json");
    PathBuf::from(s)
}

/// Export `source` (run or checkpoint) to `out`, and the report to `report`.
/// Refuses (and writes nothing) below 98 % agreement unless `allow_low`.
pub fn export(
    source: &Path,
    out: &Path,
    report: &Path,
    scenario: Option<&str>,
    states: Option<usize>,
    allow_low: bool,
) -> anyhow::Result<AgreementReport> {
    anyhow::ensure!(
        out.extension().is_some_and(|e| e == "tfdqn"),
        "--out {} must end in .tfdqn",
        out.display()
    );
    let loaded = trainer::checkpoint::load(source)?;
    let scenario_arg = scenario.unwrap_or(&loaded.config.scenario);
    let scenario = Scenario::load(scenario_arg)?;
    let n_actions = scenario.uav.action_set().len();
    let policy = loaded.policy();
    anyhow::ensure!(
        policy.n_actions() == n_actions,
        "the network scores {} actions but {} offers {n_actions}",
        policy.n_actions(),
        scenario.name
    );
    let (calibration, masks) = calibration_states(
        &policy,
        &scenario,
        states.unwrap_or(loaded.config.calibration_states),
        &loaded.config,
    );
    let meta = BlobMetadata::new(
        &loaded.config.scenario,
        loaded.state.env_steps,
        concat!("tfdqn-trainer ", env!("CARGO_PKG_VERSION")),
        trainer::export::envelope(&scenario)?,
    );
    let (bytes, rep) = trainer::export::export(&policy, &scenario, &calibration, &masks, &meta)?;
    let trained = if policy.fake_quant.is_some() {
        "the network as trained, quantisation-aware"
    } else {
        "the float network"
    };
    let mut line = format!(
        "export {}: agreement {:.2} % of {} calibration states (int8 vs {trained}, move among the safe ones; {:.2} % over all moves), \
         largest Q error {:.4} (|Q| up to {:.3}), {} bytes",
        out.display(),
        100.0 * rep.agreement,
        rep.states,
        100.0 * rep.agreement_all_moves,
        rep.max_q_error,
        rep.max_abs_q,
        rep.blob_bytes
    );
    if let Some(u) = rep.agreement_unquantised {
        line += &format!("; {:.2} % with its float parameters unquantised", 100.0 * u);
    }
    if let Some(b) = &loaded.best {
        line += &format!(
            "; snapshot of step {} (validation: {:.1} visible steps, reward {:.0}, {} collision episodes)",
            b.env_steps, b.score.visible_steps, b.score.reward, b.score.collision_episodes
        );
    }
    eprintln!("{line}");
    let json = serde_json::json!({
        "source": loaded.dir.display().to_string(),
        "blob": out.display().to_string(),
        "scenario": scenario.name,
        "env_steps": loaded.state.env_steps,
        "snapshot_env_steps": loaded.best.as_ref().map(|b| b.env_steps),
        "snapshot_validation_visible_steps": loaded.best.as_ref().map(|b| b.score.visible_steps),
        "snapshot_validation_reward": loaded.best.as_ref().map(|b| b.score.reward),
        "objective": loaded.config.objective,
        "min_agreement": MIN_AGREEMENT,
        "report": rep,
    });
    trainer::export::check_gate(&rep, allow_low, "--allow-low-agreement")?;
    if let Some(dir) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    output::write_atomic(out, &bytes)?;
    output::write_json(&report.display().to_string(), &json)?;
    Ok(rep)
}

/// Run `tfdqn export`.
pub fn run(args: &Args) -> anyhow::Result<()> {
    export(
        &args.run_or_checkpoint,
        &args.out,
        &report_path(&args.out),
        args.scenario.as_deref(),
        args.calibration_states,
        args.allow_low_agreement,
    )?;
    Ok(())
}
