//! Upper bound on visibility: the share of ticks the target spends under a
//! building (hidden from any viewpoint), over evaluation episodes:
//! `cargo run --release -p tfdqn-world --example hidden_share -- paper-n3 100`.

use world::policy::RandomPolicy;
use world::{Scenario, World};

fn main() {
    let mut args = std::env::args().skip(1);
    let name = args.next().unwrap_or_else(|| "paper-n3".to_string());
    let episodes: u64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(100);
    let scenario = match Scenario::load(&name) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    };
    let mut world = World::new(scenario.clone());
    let mut policy = RandomPolicy::new(0);
    let (mut hidden, mut ticks) = (0u64, 0u64);
    for k in 0..episodes {
        world.reset(world::eval::eval_episode_seed(0, k));
        use world::policy::Policy;
        policy.reset(k);
        // The target's path does not depend on the UAV, so step until t_max
        // with the collision rule ignored: count the target's ticks only.
        for _ in 0..scenario.t_max {
            if world.done() {
                // A crash ended the episode early; replay the rest with `continue` semantics is not
                // possible, so stop counting this episode here.
                break;
            }
            let _ = world.step(world::Action::Up);
            let t = world.target_position();
            ticks += 1;
            if world
                .obstacles()
                .iter()
                .any(|c| (t.xy() - c.center).norm() <= c.radius_m)
            {
                hidden += 1;
            }
        }
    }
    println!(
        "{name}: the target is under a building {:.1} % of {ticks} ticks: at most {:.1} of {} visible steps on average",
        100.0 * hidden as f64 / ticks as f64,
        scenario.t_max as f64 * (1.0 - hidden as f64 / ticks as f64),
        scenario.t_max
    );
}
