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
    #[arg(long, default_value_t = 40_000, value_parser = crate::cmd::steps_parser())]
    pub steps: u64,
}

/// Environment steps per second over rounds until `t` reaches its budget.
fn time_rounds(t: &mut Trainer) -> anyhow::Result<(f64, u64, f64)> {
    let (steps0, t0) = (t.env_steps, std::time::Instant::now());
    while !t.finished() {
        t.run_round()?;
    }
    let dt = t0.elapsed().as_secs_f64();
    Ok(((t.env_steps - steps0) as f64 / dt, t.env_steps - steps0, dt))
}

/// Microseconds per gradient step, over `n` of them.
fn time_gradient_steps(t: &mut Trainer, n: u32) -> anyhow::Result<f64> {
    let t1 = std::time::Instant::now();
    for _ in 0..n {
        t.train_step()?;
    }
    Ok(t1.elapsed().as_secs_f64() / f64::from(n) * 1e6)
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
    // The float phase first: no quantisation-aware training, no validation.
    let (qat_steps, select_every) = (cfg.qat_steps, cfg.select_every);
    cfg.qat_steps = 0;
    cfg.select_every = 0;
    let scenario = world::Scenario::load(&cfg.scenario)?;
    let mut t = Trainer::new(cfg.clone(), scenario)?;
    let (rate, steps, dt) = time_rounds(&mut t)?;
    let n: u32 = 2_000;
    let grad_us = time_gradient_steps(&mut t, n)?;
    // Then as many steps quantisation-aware, the phase the default runs last.
    t.cfg.total_steps += a.steps.max(1);
    t.cfg.qat_steps = a.steps.max(1);
    let (qat_rate, qat_steps_run, qat_dt) = time_rounds(&mut t)?;
    let qat_grad_us = time_gradient_steps(&mut t, n)?;
    let t2 = std::time::Instant::now();
    let v = t.validate();
    let validate_s = t2.elapsed().as_secs_f64();
    crate::outln!("bench train on {} (default config: {} envs, {:?} hidden, batch {}, a gradient step every {} env steps)", a.scenario, cfg.n_envs, cfg.hidden, cfg.batch_size, cfg.train_every)?;
    crate::outln!(
        "  env steps with learning on   {rate:>10.0} steps/s  ({steps} steps, {:.2} s)",
        dt
    )?;
    crate::outln!(
        "  one gradient step            {grad_us:>10.1} us        ({:.0} per second)",
        1e6 / grad_us
    )?;
    // The same rounds with no learning at all: stepping the envs, acting
    // and filling the replay, which is all that worker threads stepping the
    // envs beside the learner could hide.
    let mut acting = cfg.clone();
    acting.learning_starts = u64::MAX;
    let mut t_acting = Trainer::new(acting, world::Scenario::load(&cfg.scenario)?)?;
    let (acting_rate, _, _) = time_rounds(&mut t_acting)?;
    crate::outln!(
        "  env steps, acting only       {acting_rate:>10.0} steps/s  ({:.1} % of a step with learning on)",
        100.0 * rate / acting_rate
    )?;
    crate::outln!(
        "  quantisation-aware           {qat_rate:>10.0} steps/s  ({qat_steps_run} steps, {qat_dt:.2} s; the last {qat_steps} steps of a default run)"
    )?;
    crate::outln!("  one quantisation-aware step  {qat_grad_us:>10.1} us")?;
    crate::outln!(
        "  one validation               {:>10.2} s         ({} episodes, every {select_every} steps of that phase; {:.1} visible)",
        validate_s, cfg.select_episodes, v.visible_steps
    )?;
    crate::outln!("  goal: at least 2,000 env steps/s with learning on")?;
    Ok(())
}
