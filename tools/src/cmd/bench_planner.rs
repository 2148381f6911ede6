//! `tfdqn bench planner`: what the belief planner's budget costs, in wall
//! time per decision on one core, beside the oracle's plan for the same
//! episodes and the runtime's belief update alone.

use std::time::Instant;

use serde_json::json;
use world::policy::{Oracle, Policy};
use world::{Scenario, World};

use crate::cmd::eval::PlannerArgs;
use crate::output;

/// Arguments of `tfdqn bench planner`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Scenario to fly.
    #[arg(long, default_value = "authors-sim")]
    pub scenario: String,
    /// Episodes to time (seeds from `--seed`, as `eval`'s).
    #[arg(long, default_value_t = 4, value_parser = crate::cmd::episodes_parser())]
    pub episodes: u64,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The planner's budget per decision.
    #[command(flatten)]
    pub planner: PlannerArgs,
    /// Write the figures as JSON to FILE, or to standard output with `-`.
    #[arg(long, value_name = "FILE|-")]
    pub json: Option<String>,
}

/// Seconds and decisions `policy` takes to fly `episodes` episodes of
/// `scenario` on this thread, and the visible steps it scored.
fn time(scenario: &Scenario, policy: &mut dyn Policy, episodes: u64, seed: u64) -> (f64, u64, u64) {
    let mut world = World::new(scenario.clone());
    let start = Instant::now();
    let eps = world::eval::evaluate(&mut world, policy, episodes, seed, |_| {});
    let secs = start.elapsed().as_secs_f64();
    let decisions = eps.iter().map(|m| u64::from(m.steps)).sum();
    let visible = eps.iter().map(|m| u64::from(m.visible_steps)).sum();
    (secs, decisions, visible)
}

/// Runs `tfdqn bench planner`.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let scenario = Scenario::load(&args.scenario)?;
    anyhow::ensure!(
        scenario.dynamics.multicopter().is_none(),
        "the belief planner plans the discrete hop: scenario {} flies a multicopter",
        scenario.name
    );
    let cfg = args.planner.config();
    let mut planner = perception::BeliefPlanner::new(&scenario, cfg);
    let (secs, decisions, visible) = time(&scenario, &mut planner, args.episodes, args.seed);
    let mut oracle = Oracle::new(scenario.clone());
    let (oracle_secs, _, oracle_visible) = time(&scenario, &mut oracle, args.episodes, args.seed);
    let per_decision_ms = 1e3 * secs / decisions.max(1) as f64;
    let v = json!({
        "bench": "planner",
        "scenario": scenario.name,
        "episodes": args.episodes,
        "seed": args.seed,
        "planner": cfg,
        "decisions": decisions,
        "seconds": secs,
        "ms_per_decision": per_decision_ms,
        "visible_steps": visible as f64 / args.episodes as f64,
        "oracle_seconds": oracle_secs,
        "oracle_visible_steps": oracle_visible as f64 / args.episodes as f64,
        "threads": 1,
    });
    match args.json.as_deref() {
        Some(dest) => output::write_json(dest, &v)?,
        None => crate::outln!(
            "bench planner on {}: {per_decision_ms:.2} ms a decision on one core \
             ({} futures, {} ticks, {} chases; {decisions} decisions, {secs:.1} s), \
             {:.1} visible steps an episode; the oracle plans and flies the same {} \
             episodes in {oracle_secs:.1} s for {:.1}",
            scenario.name,
            cfg.hypotheses,
            cfg.horizon,
            cfg.chases,
            visible as f64 / args.episodes as f64,
            args.episodes,
            oracle_visible as f64 / args.episodes as f64,
        )?,
    }
    Ok(())
}
