//! `tfdqn bench world`: environment steps per second on one core.

use std::time::Instant;

use serde_json::json;
use world::rng::Rng;
use world::{Action, Scenario, World};

use crate::output;

/// Arguments of `tfdqn bench world`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Scenario to step.
    #[arg(long, default_value = "paper-n7")]
    pub scenario: String,
    /// Environment steps to time.
    #[arg(long, default_value_t = 20_000_000, value_parser = crate::cmd::steps_parser())]
    pub steps: u64,
    /// Write the figures as JSON to FILE, or to standard output with `-`.
    #[arg(long, value_name = "FILE|-")]
    pub json: Option<String>,
}

/// Run `tfdqn bench world`.
///
/// Each step is what a training loop pays for: `sense()` (read by a cheap
/// policy, random moves drawn from a seeded generator), `step()` with the
/// reward, visibility and occlusion tests, and a `reset()` whenever an
/// episode ends. Runs on the calling thread only, so the figure is per core.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let scenario = Scenario::load(&args.scenario)?;
    let mut world = World::new(scenario.clone());
    let mut rng = Rng::new(1);
    let actions = scenario.uav.actions();
    let mut episodes = 0u64;
    let mut visible = 0u64;
    let start = Instant::now();
    for _ in 0..args.steps {
        let s = world.sense();
        // Use the detection so the optimiser cannot drop sensing.
        let bias = u64::from(s.target_from_uav.is_some());
        let a: Action = actions[((rng.next_u64() >> 32) + bias) as usize % actions.len()];
        let out = world.step(a);
        visible += u64::from(out.visible);
        if out.done {
            episodes += 1;
            world.reset(rng.next_u64());
        }
    }
    let secs = start.elapsed().as_secs_f64();
    let per_s = args.steps as f64 / secs;
    let v = json!({
        "bench": "world",
        "scenario": scenario.name,
        "steps": args.steps,
        "episodes": episodes,
        "seconds": secs,
        "steps_per_second": per_s,
        "visible_share": visible as f64 / args.steps as f64,
        "threads": 1,
    });
    match args.json.as_deref() {
        Some(dest) => output::write_json(dest, &v)?,
        None => crate::outln!(
            "bench world on {}: {:.2} M steps/s on one core ({} steps, {} episodes, {:.2} s)",
            scenario.name,
            per_s / 1e6,
            args.steps,
            episodes,
            secs
        )?,
    }
    Ok(())
}
