//! `tfdqn bench sweep`: how much of a blob's score its lost-target sweep
//! carries, measured episode by episode.
//!
//! Each blob flies each scenario's held-out episodes twice, with the sweep
//! and without it (as `eval --no-sweep`), the same episodes both times. The
//! sweep flies only after a long loss, so most episodes come out the same,
//! and what to average is the per-episode difference: its mean over the
//! mean with the sweep is the network alone's gap, with a 95 % interval
//! over the episodes (Student's t, as every interval here). Two separate
//! evals' intervals would count the episodes' own spread, which is far wider
//! than the sweep's effect; hence this bench. The goal of a learned search
//! (docs/training.md, "A second generation") is a gap within 2 %, and at a
//! few hundred episodes the interval is wider than that goal, so the
//! default is 2,000 episodes (a few seconds a row).

use anyhow::Context as _;
use serde_json::json;
use world::metrics::Stat;
use world::Scenario;

use crate::cmd::eval::evaluate_with;
use crate::output;

/// Arguments of `tfdqn bench sweep`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// A blob to fly with and without its sweep; repeatable.
    #[arg(long = "policy", required = true)]
    pub policies: Vec<String>,
    /// A scenario to fly (name or TOML path); repeatable.
    #[arg(long = "scenario", required = true)]
    pub scenarios: Vec<String>,
    /// Episodes per scenario, the same for every blob and both flights.
    #[arg(long, default_value_t = 2000, value_parser = crate::cmd::episodes_parser())]
    pub episodes: u64,
    /// Evaluation seed.
    #[arg(long, default_value_t = 2026)]
    pub seed: u64,
    /// Threads per evaluation (default: every core; the figures do not
    /// depend on it).
    #[arg(long, value_parser = crate::cmd::jobs_parser())]
    pub jobs: Option<usize>,
    /// Also write the figures as JSON: `-` for standard output (then the
    /// table is left out), or a file path.
    #[arg(long)]
    pub json: Option<String>,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
}

/// Runs `tfdqn bench sweep`.
pub fn run(args: &Args) -> anyhow::Result<()> {
    crate::policies::require_blobs(&args.policies, "only a blob has a sweep")?;
    let jobs = args.jobs.unwrap_or_else(crate::cmd::default_jobs);
    let mut rows = Vec::new();
    for name in &args.scenarios {
        let scenario = Scenario::load(name)?;
        for policy in &args.policies {
            let fly = |sweep: bool| {
                evaluate_with(
                    scenario.clone(),
                    policy,
                    args.episodes,
                    args.seed,
                    args.quiet,
                    perception::Search::from(sweep).into(),
                    false,
                    jobs,
                )
                .with_context(|| format!("{policy} on {}", scenario.name))
            };
            let visible = |e: &crate::cmd::eval::Evaluation| -> Vec<f64> {
                e.episodes
                    .iter()
                    .map(|m| f64::from(m.visible_steps))
                    .collect()
            };
            let (with, alone) = (visible(&fly(true)?), visible(&fly(false)?));
            let diff: Vec<f64> = with.iter().zip(&alone).map(|(w, a)| w - a).collect();
            let with_stat = Stat::of(with.iter().copied());
            let gap = Stat::of(diff.iter().copied());
            // A blob that never sees its target has no share to lose.
            let share = |x: f64| (with_stat.mean > 0.0).then(|| x / with_stat.mean);
            rows.push(json!({
                "scenario": scenario.name,
                "policy": policy,
                "with_sweep": with_stat,
                "alone": Stat::of(alone.iter().copied()),
                "gap_steps": gap,
                "gap": share(gap.mean),
                "gap_ci95": share(gap.ci95),
                "changed": diff.iter().filter(|&&d| d != 0.0).count(),
                "sweep_wins": diff.iter().filter(|&&d| d > 0.0).count(),
                "sweep_losses": diff.iter().filter(|&&d| d < 0.0).count(),
            }));
        }
    }
    let report = json!({
        "episodes": args.episodes,
        "seed": args.seed,
        "rows": rows,
    });
    output::table_and_json(args.json.as_deref(), || table(&report), &report)
}

/// The table `bench sweep` prints.
fn table(report: &serde_json::Value) -> String {
    let pm = |v: &serde_json::Value| match (v["mean"].as_f64(), v["ci95"].as_f64()) {
        (Some(m), Some(c)) => format!("{m:.1} ± {c:.1}"),
        _ => "-".into(),
    };
    let pct = |r: &serde_json::Value| match (r["gap"].as_f64(), r["gap_ci95"].as_f64()) {
        (Some(g), Some(c)) => format!("{:.2} ± {:.2} %", 100.0 * g, 100.0 * c),
        _ => "-".into(),
    };
    let mut out = format!(
        "{} episodes per scenario, seed {}; visible steps\n\
         {:<16} {:<34} {:>14} {:>14} {:>16} {:>18}\n",
        report["episodes"],
        report["seed"],
        "scenario",
        "policy",
        "with sweep",
        "alone",
        "gap",
        "changed (w, l)",
    );
    for r in report["rows"].as_array().into_iter().flatten() {
        let policy = r["policy"].as_str().unwrap_or("?");
        let policy = std::path::Path::new(policy)
            .file_name()
            .map_or(policy.into(), |f| f.to_string_lossy());
        out += &format!(
            "{:<16} {:<34} {:>14} {:>14} {:>16} {:>18}\n",
            r["scenario"].as_str().unwrap_or("?"),
            policy,
            pm(&r["with_sweep"]),
            pm(&r["alone"]),
            pct(r),
            format!(
                "{} ({}, {})",
                r["changed"], r["sweep_wins"], r["sweep_losses"]
            ),
        );
    }
    out += "gap: the mean per-episode loss without the sweep, of the mean with it, \
            with its 95 % interval over episodes; changed: episodes that differ \
            (w: the sweep won them, l: lost)\n";
    out
}
