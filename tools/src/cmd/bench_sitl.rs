//! `tfdqn bench sitl`: lockstep SITL ticks per second over loopback UDP.

use anyhow::Context as _;
use serde_json::json;
use world::eval::eval_episode_seed;
use world::Scenario;

use firmware_sim::{session, SitlConfig};
use runtime::host::{default_blob, DEFAULT_SEED};

use crate::output;

/// Arguments of `tfdqn bench sitl`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Scenario to fly.
    #[arg(long, default_value = "paper-n3")]
    pub scenario: String,
    /// Episodes to time (500 ticks each on the paper scenarios).
    #[arg(long, default_value_t = 8, value_parser = crate::cmd::episodes_parser())]
    pub episodes: u64,
    /// Write the figures as JSON to FILE, or to standard output with `-`.
    #[arg(long, value_name = "FILE|-")]
    pub json: Option<String>,
}

/// Run `tfdqn bench sitl`.
///
/// Each tick is the whole loop a real vehicle pays for: the vehicle flies the
/// setpoint and steps the world, sends the tick's telemetry datagram, the
/// firmware decodes it, builds the perception, runs the integer network and
/// the shield, and sends its setpoint datagram back; every frame is encoded,
/// checksummed, sent through the kernel's loopback and scanned. The policy is
/// a random-weight blob of the default shape (same cost as a trained one).
pub fn run(args: &Args) -> anyhow::Result<()> {
    anyhow::ensure!(args.episodes > 0, "--episodes must be at least 1");
    let scenario = Scenario::load(&args.scenario)?;
    let set = scenario.uav.action_set();
    let (_, _, bytes) = default_blob(set, DEFAULT_SEED);
    let blob = runtime::PolicyBlob::from_vec("random.tfdqn", bytes).context("the default blob")?;
    let seeds = (0..args.episodes)
        .map(|k| eval_episode_seed(0, k))
        .collect();
    let report = session::run(SitlConfig::lockstep(scenario.clone(), blob, seeds))?;
    let ticks = report.vehicle.ticks;
    let rate = report.ticks_per_s();
    let per_500 = if rate > 0.0 {
        500.0 / rate
    } else {
        f64::INFINITY
    };
    let value = json!({
        "bench": "sitl",
        "scenario": scenario.name,
        "clock": "lockstep",
        "episodes": args.episodes,
        "ticks": ticks,
        "wall_s": report.wall_s,
        "ticks_per_s": rate,
        "s_per_500_step_episode": per_500,
        "frames": report.vehicle.frames_sent + report.firmware.counters.frames_sent,
        "lockstep_retransmits": report.vehicle.lockstep_retransmits,
        "goal_ticks_per_s": 2000,
    });
    if args.json.as_deref() == Some("-") {
        return output::write_json("-", &value);
    }
    crate::outln!(
        "bench sitl: {ticks} lockstep ticks of {} over loopback UDP in {:.3} s: {rate:.0} ticks/s ({per_500:.3} s per 500-step episode; goal 2000 ticks/s)",
        scenario.name, report.wall_s
    )?;
    if let Some(path) = args.json.as_deref() {
        output::write_json(path, &value)?;
    }
    Ok(())
}
