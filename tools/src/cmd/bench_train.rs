//! `tfdqn bench train`: environment steps per second with learning on, default config.

use trainer::config::Config;
use trainer::dqn::Trainer;

/// Arguments of `tfdqn bench train`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Scenario.
    #[arg(long, default_value = "paper-n3")]
    pub scenario: String,
    /// Environment steps to time (learning on from the first rounds).
    #[arg(long, default_value_t = 40_000)]
    pub steps: u64,
}

/// Run `tfdqn bench train`.
pub fn run(a: &Args) -> anyhow::Result<()> {
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        std::env::set_var("RAYON_NUM_THREADS", "1");
    }
    let mut cfg = Config::default_preset();
    cfg.scenario.clone_from(&a.scenario);
    cfg.total_steps = a.steps.max(1);
    cfg.learning_starts = cfg.learning_starts.min(cfg.total_steps / 4);
    let scenario = world::Scenario::load(&cfg.scenario)?;
    let mut t = Trainer::new(cfg.clone(), scenario)?;
    let t0 = std::time::Instant::now();
    while !t.finished() {
        t.run_round().map_err(anyhow::Error::new)?;
    }
    let dt = t0.elapsed().as_secs_f64();
    // The learner alone: gradient steps on the filled buffer.
    let n: u32 = 2_000;
    let t1 = std::time::Instant::now();
    for _ in 0..n {
        t.train_step().map_err(anyhow::Error::new)?;
    }
    let per_step = t1.elapsed().as_secs_f64() / f64::from(n);
    println!("bench train on {} (default config: {} envs, {:?} hidden, batch {}, a gradient step every {} env steps)", a.scenario, cfg.n_envs, cfg.hidden, cfg.batch_size, cfg.train_every);
    println!(
        "  env steps with learning on   {:>10.0} steps/s  ({} steps, {} gradient steps, {:.2} s)",
        t.env_steps as f64 / dt,
        t.env_steps,
        t.train_steps - u64::from(n),
        dt
    );
    println!(
        "  one gradient step            {:>10.1} us        ({:.0} per second)",
        per_step * 1e6,
        1.0 / per_step
    );
    println!("  goal: at least 2,000 env steps/s with learning on");
    Ok(())
}
