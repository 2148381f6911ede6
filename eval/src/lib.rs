//! A policy argument flown on a scenario: the figures `tfdqn eval` prints
//! and writes.
//!
//! The CLI (`tfdqn eval`, the benches, the demo) and the Python package
//! (`tfdqn.evaluate`) both evaluate here, so a figure from Python is the
//! CLI's by construction: the same policy sources, the same episodes, the
//! same JSON.
//!
//! - [`policies`]: a `--policy` argument (a baseline's name or a `.tfdqn`
//!   path) as a policy, with a blob's envelope checked against the scenario.
//! - [`evaluation`]: the episodes flown and their summary, as a table and
//!   as `eval --json`'s object.

pub mod evaluation;
pub mod policies;

pub use evaluation::{evaluate_with, Evaluation};

use world::dynamics::Dynamics;
use world::Scenario;

/// `scenario` with the `--dynamics` preset `preset` (its own `[dynamics]`
/// when `None`), deciding every `tick_ms`; a scenario whose own multicopter
/// decides at another period is refused, naming both.
pub fn with_dynamics(
    mut scenario: Scenario,
    preset: Option<&str>,
    tick_ms: u32,
) -> anyhow::Result<Scenario> {
    if let Some(name) = preset {
        scenario.dynamics = Dynamics::preset(name, tick_ms).ok_or_else(|| {
            anyhow::anyhow!(
                "--dynamics: unknown model `{name}` (give one of {})",
                Dynamics::PRESETS.join(", ")
            )
        })?;
    }
    if let Some(m) = scenario.dynamics.multicopter() {
        anyhow::ensure!(
            m.tick_ms == tick_ms,
            "scenario {}: its [dynamics] decides every {} ms (tick_ms), but this run ticks every \
             {tick_ms} ms: give a matching --rate, or --dynamics multicopter",
            scenario.source,
            m.tick_ms
        );
    }
    Ok(scenario)
}

/// The decision period a scenario's own dynamics give, milliseconds (SITL's
/// 100 ms in the discrete model, which has none).
pub fn own_tick_ms(scenario: &Scenario) -> u32 {
    scenario.dynamics.multicopter().map_or(100, |m| m.tick_ms)
}

/// The decision period a multicopter flies `scenario` at when a run asks
/// for dynamics but names no rate (`bench generalise --dynamics`, the
/// demo's flown rows): its own ([`own_tick_ms`]), raised where that asks
/// the longest move of its vehicles to be flown faster than the default
/// multicopter flies it (`MulticopterSpec::flyable_tick_ms`), so every
/// move is one a vehicle can make in one tick: the paper's 2 m moves at
/// 4 Hz, not SITL's 10 Hz, where they would ask 20 m/s.
pub fn flyable_tick_ms(scenario: &Scenario) -> u32 {
    let longest = scenario
        .vehicle_scenarios()
        .iter()
        .map(|s| s.uav.step_m)
        .fold(0.0, f64::max);
    let least = world::dynamics::MulticopterSpec::default().flyable_tick_ms(longest);
    own_tick_ms(scenario).max(least)
}

/// Threads when none are asked for: every core, as cargo does (one where
/// the count is unknown).
pub fn default_jobs() -> usize {
    std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
}
