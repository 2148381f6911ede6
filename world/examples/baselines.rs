//! Evaluate the three baselines on a scenario without the CLI:
//! `cargo run --release -p tfdqn-world --example baselines -- paper-n3 100`.

use world::metrics::Summary;
use world::policy::{Greedy, Lookahead, Policy, RandomPolicy};
use world::{Scenario, World};

fn main() {
    let mut args = std::env::args().skip(1);
    let name = args.next().unwrap_or_else(|| "paper-n3".to_string());
    let episodes: u64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(20);
    let scenario = match Scenario::load(&name) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    };
    let mut world = World::new(scenario.clone());
    let mut policies: Vec<Box<dyn Policy>> = vec![
        Box::new(RandomPolicy::new(0)),
        Box::new(Greedy::new()),
        Box::new(Lookahead::new(
            scenario.roads.clone(),
            scenario.reward.clone(),
            1.0,
            3,
        )),
    ];
    for p in &mut policies {
        let start = std::time::Instant::now();
        let eps = world::eval::evaluate(&mut world, p.as_mut(), episodes, 0, |_| {});
        let s = Summary::of(&eps);
        println!(
            "{:<10} visible {:6.1} ± {:4.1}  dist {:5.1}  reward {:9.0}  occluded {:5.1}  longest loss {:5.1}  crashes {}  ({:.1} s)",
            p.name(),
            s.visible_steps.mean,
            s.visible_steps.ci95,
            s.avg_distance_m.mean,
            s.reward.mean,
            s.occluded_steps.mean,
            s.longest_loss.mean,
            s.collision_episodes,
            start.elapsed().as_secs_f64()
        );
    }
}
