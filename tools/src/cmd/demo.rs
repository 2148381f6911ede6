//! `tfdqn demo`: the main job a new user runs first.

use crate::cmd::eval;

/// Arguments of `tfdqn demo`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Scenario to fly.
    #[arg(long, default_value = "paper-n3")]
    pub scenario: String,
    /// Episodes per policy.
    #[arg(long, default_value_t = 20)]
    pub episodes: u64,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
}

/// Run `tfdqn demo`: evaluate the three baselines on the scenario, side by
/// side with the paper's figures, and say what is still to come.
pub fn run(args: &Args) -> anyhow::Result<()> {
    println!(
        "tfdqn demo: baselines on {} ({} episodes, seed {})\n",
        args.scenario, args.episodes, args.seed
    );
    println!(
        "{:<12} {:>16} {:>14} {:>12} {:>11}",
        "policy", "visible steps", "distance m", "reward", "collisions"
    );
    // The shipped, trained policy for the scenario (flown through the runtime's integer path), if there is one.
    let shipped = format!("policies/{}.tfdqn", args.scenario);
    let mut policies: Vec<String> = crate::policies::BASELINES
        .iter()
        .map(|s| s.to_string())
        .collect();
    if std::path::Path::new(&shipped).exists() {
        policies.push(shipped);
    }
    for policy in &policies {
        let policy = policy.as_str();
        let e = eval::evaluate(&args.scenario, policy, args.episodes, args.seed, args.quiet)?;
        let s = e.summary();
        println!(
            "{:<12} {:>9.1} ± {:<4.1} {:>8.1} ± {:<3.1} {:>12.0} {:>8}/{}",
            policy,
            s.visible_steps.mean,
            s.visible_steps.ci95,
            s.avg_distance_m.mean,
            s.avg_distance_m.ci95,
            s.reward.mean,
            s.collision_episodes,
            s.episodes
        );
    }
    println!(
        "{:<12} {:>9.1}        {:>8.1}       {:>12.1}  (paper Table II, 3 obstacles)",
        "TF-DQN paper", 205.4, 24.6, 160.4
    );
    println!(
        "\nTrained policies: `tfdqn train --scenario {}` learns one, `tfdqn reproduce` rebuilds Table II;\n\
         shipped blobs live in policies/ (flown here through the runtime's integer path when present).\n\
         Still to come: MAVLink SITL (the runtime flying the simulated vehicle over UDP).",
        args.scenario
    );
    Ok(())
}
