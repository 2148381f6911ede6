//! `tfdqn bench sitl`: lockstep SITL ticks per second over loopback UDP,
//! with the discrete vehicle and with the multicopter, in one run.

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
    crate::cmd::sitl::one_vehicle(&scenario)?;
    let set = scenario.uav.action_set();
    let (_, _, bytes) = default_blob(set, DEFAULT_SEED);
    let blob = runtime::PolicyBlob::from_vec("random.tfdqn", bytes).context("the default blob")?;
    let seeds: Vec<u64> = (0..args.episodes)
        .map(|k| eval_episode_seed(0, k))
        .collect();
    // The same episodes twice, side by side: the discrete hop, then the
    // multicopter (PX4's limits, 10 Hz decisions, 250 Hz physics).
    let discrete = crate::cmd::with_dynamics(scenario.clone(), Some("discrete"), 100)?;
    let multicopter = crate::cmd::with_dynamics(scenario.clone(), Some("multicopter"), 100)?;
    let mut rows = Vec::new();
    for flown in [discrete, multicopter] {
        let report = session::run(SitlConfig::lockstep(
            flown.clone(),
            blob.clone(),
            seeds.clone(),
        ))?;
        let rate = report.ticks_per_s();
        let physics_hz = flown.dynamics.multicopter().map(|m| m.physics_hz);
        rows.push(json!({
            "dynamics": flown.dynamics.name(),
            "physics_hz": physics_hz,
            "ticks": report.vehicle.ticks,
            "wall_s": report.wall_s,
            "ticks_per_s": rate,
            // 10 Hz decisions: ticks per second over 10 is real time's multiple.
            "times_real_time": rate / 10.0,
            "s_per_500_step_episode": if rate > 0.0 { 500.0 / rate } else { f64::INFINITY },
            "frames": report.vehicle.frames_sent + report.firmware.counters.frames_sent,
            "lockstep_retransmits": report.vehicle.lockstep_retransmits,
        }));
    }
    let value = json!({
        "bench": "sitl",
        "scenario": scenario.name,
        "clock": "lockstep",
        "episodes": args.episodes,
        "tick_ms": 100,
        "ticks_per_s": rows[0]["ticks_per_s"],
        "multicopter_ticks_per_s": rows[1]["ticks_per_s"],
        "multicopter_times_real_time": rows[1]["times_real_time"],
        "runs": rows,
        "goal_ticks_per_s": 2000,
        "goal_multicopter_times_real_time": 20,
    });
    if args.json.as_deref() == Some("-") {
        return output::write_json("-", &value);
    }
    for r in value["runs"].as_array().into_iter().flatten() {
        crate::outln!(
            "bench sitl: {} lockstep ticks of {} ({}) over loopback UDP in {:.3} s: {:.0} ticks/s, {:.0}x real time at 10 Hz",
            r["ticks"],
            scenario.name,
            r["dynamics"].as_str().unwrap_or("?"),
            r["wall_s"].as_f64().unwrap_or(0.0),
            r["ticks_per_s"].as_f64().unwrap_or(0.0),
            r["times_real_time"].as_f64().unwrap_or(0.0),
        )?;
    }
    crate::outln!(
        "goals: 2000 ticks/s discrete; the multicopter (250 Hz physics) at least 20x real time"
    )?;
    if let Some(path) = args.json.as_deref() {
        output::write_json(path, &value)?;
    }
    Ok(())
}
