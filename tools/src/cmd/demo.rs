//! `tfdqn demo`: the main job a new user runs first.

use anyhow::Context as _;

use crate::cmd::eval;

/// Arguments of `tfdqn demo`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Scenario to fly.
    #[arg(long, default_value = "paper-n3")]
    pub scenario: String,
    /// Episodes per policy.
    #[arg(long, default_value_t = 20, value_parser = crate::cmd::episodes_parser())]
    pub episodes: u64,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
}

/// Run `tfdqn demo`: evaluate the baselines and both ceilings (the belief
/// planner, the causal one, and the clairvoyant oracle) on the scenario,
/// and the scenario's blob if the repository has one, side by side with the
/// paper's figures, then fly the blob in SITL.
pub fn run(args: &Args) -> anyhow::Result<()> {
    crate::outln!(
        "tfdqn demo: baselines on {} ({} episodes, seed {})\n",
        args.scenario,
        args.episodes,
        args.seed
    )?;
    crate::outln!(
        "{:<24} {:>16} {:>14} {:>12} {:>11}",
        "policy",
        "visible steps",
        "distance m",
        "reward",
        "collisions"
    )?;
    // The trained policy for the scenario (flown through the runtime's
    // integer path), if the repository has one: shipped, or an experiment
    // such as paper-n5-multicopter's.
    let shipped = crate::policies::find_named_blob(&args.scenario);
    // Under a multicopter the belief planner flies through it and the
    // oracle is the hop that bounds it (`eval`'s rule).
    let scenario = world::Scenario::load(&args.scenario)?;
    let multicopter = scenario.dynamics.multicopter().is_some();
    let mut policies: Vec<String> = crate::policies::BASELINES
        .iter()
        .map(|s| s.to_string())
        .collect();
    if let Some(shipped) = &shipped {
        policies.push(shipped.clone());
    }
    for policy in &policies {
        let policy = policy.as_str();
        let e = eval::evaluate(&args.scenario, policy, args.episodes, args.seed, args.quiet)?;
        let label = match (multicopter, policy) {
            (true, "oracle") => "oracle (hop bound)",
            _ => policy,
        };
        row(label, &e.summary(), "")?;
    }
    if let (false, Some(shipped)) = (multicopter, &shipped) {
        flown_row(args, &scenario, shipped)?;
    }
    // The one general blob, trained for every shipped vehicle on the hop and
    // in the flying world, beside the scenario's own: on the hop, then flown.
    let general = "policies/general.tfdqn";
    if shipped.as_deref() != Some(general) && std::path::Path::new(general).is_file() {
        match eval::evaluate(
            &args.scenario,
            general,
            args.episodes,
            args.seed,
            args.quiet,
        ) {
            Ok(e) => {
                row(
                    general,
                    &e.summary(),
                    "  (the general blob: docs/training.md)",
                )?;
                if !multicopter {
                    flown_row(args, &scenario, general)?;
                }
            }
            // A scenario outside its envelope: say so, and go on.
            Err(e) => crate::outln!("{general:<24} not flown here: {e:#}")?,
        }
    }
    crate::outln!(
        "{:<24} {:>9.1}        {:>8.1}       {:>12.1}  (paper Table II, 3 obstacles)",
        "TF-DQN paper",
        205.4,
        24.6,
        160.4
    )?;
    fly_in_sitl(args, shipped.as_deref())?;
    crate::outln!(
        "\nTrained policies: `tfdqn train --scenario {}` learns one, `tfdqn reproduce` rebuilds Table II;\n\
         shipped blobs live in policies/, experiments in policies/experiments/ (flown here through the runtime's integer path when present).\n\
         SITL by hand: `tfdqn sitl vehicle` and `tfdqn sitl firmware` in two terminals (docs/mavlink.md).",
        args.scenario
    )?;
    Ok(())
}

/// `blob` on the scenario again, its moves flown by the multicopter
/// (docs/dynamics.md) at a decision rate the vehicle can fly them.
fn flown_row(args: &Args, scenario: &world::Scenario, blob: &str) -> anyhow::Result<()> {
    let tick_ms = crate::cmd::flyable_tick_ms(scenario);
    let flown = crate::cmd::with_dynamics(scenario.clone(), Some("multicopter"), tick_ms)?;
    let e = eval::evaluate_with(
        flown,
        blob,
        args.episodes,
        args.seed,
        args.quiet,
        crate::policies::Flight::default(),
        false,
        crate::cmd::default_jobs(),
    )?;
    let hz = 1000.0 / f64::from(tick_ms);
    row(
        &format!("  multicopter, {hz:.0} Hz"),
        &e.summary(),
        &format!(
            "  (flown by a multicopter within PX4's limits, a move every {tick_ms} ms: docs/dynamics.md)"
        ),
    )
}

/// One row of the demo's table: `label`, then `s`'s figures, then `note`.
fn row(label: &str, s: &world::metrics::Summary, note: &str) -> anyhow::Result<()> {
    crate::outln!(
        "{:<24} {:>9.1} ± {:<4.1} {:>8.1} ± {:<3.1} {:>12.0} {:>8}/{}{note}",
        label,
        s.visible_steps.mean,
        s.visible_steps.ci95,
        s.avg_distance_m.mean,
        s.avg_distance_m.ci95,
        s.reward.mean,
        s.collision_episodes,
        s.episodes
    )
}

/// Flies the repository's blob for the scenario, `shipped` (else a
/// random-weight blob of the default shape, made in memory), through MAVLink
/// SITL over loopback UDP, in lockstep, and prints its metrics and the link's.
fn fly_in_sitl(args: &Args, shipped: Option<&str>) -> anyhow::Result<()> {
    let (blob, policy) = if let Some(shipped) = shipped {
        let blob = crate::policies::read_blob(shipped)?;
        (blob, shipped.to_owned())
    } else {
        let scenario = world::Scenario::load(&args.scenario)?;
        let set = scenario.uav.action_set();
        let (_, _, bytes) = runtime::host::default_blob(set, runtime::host::DEFAULT_SEED);
        let blob =
            runtime::PolicyBlob::from_vec("random.tfdqn", bytes).context("the default blob")?;
        let name = blob.name().to_owned();
        (blob, name)
    };
    crate::outln!(
        "\nMAVLink SITL: {policy} flown by the runtime's firmware over UDP (lockstep, {} episodes)",
        args.episodes
    )?;
    let run = crate::cmd::sitl::RunArgs {
        scenario: args.scenario.clone(),
        policy,
        episodes: args.episodes,
        seed: args.seed,
        clock: crate::cmd::sitl::ClockArgs {
            lockstep: true,
            rate: None,
            speed: 1.0,
            dynamics: None,
        },
        loss: 0.0,
        corrupt: 0.0,
        duplicate: 0.0,
        reorder: 0.0,
        delay_ms: 0,
        cut_at: None,
        cut_for: None,
        fault_seed: 1,
        proxy: false,
        json: None,
        max_s: 600.0,
        quiet: true,
        force: false,
        no_sweep: false,
        belief_sweep: false,
        sensor: crate::cmd::eval::SensorArgs {
            sensor: "truth".into(),
            detector: "policies/detector.tfdet".into(),
            traffic: None,
        },
        firmware: crate::cmd::sitl::FirmwareOn::Host,
        qemu_image: None,
        qemu: "qemu-system-arm".into(),
        jobs: None,
        signing: crate::cmd::sitl::SigningArgs::default(),
    };
    crate::cmd::sitl::run_policy(&run, blob)
}
