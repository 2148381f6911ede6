//! One module per subcommand.

pub use trainer::config::{MAX_CALIBRATION_STATES, MAX_EPISODES, MAX_TOTAL_STEPS};
use world::dynamics::Dynamics;
use world::Scenario;

/// The `--episodes` parser: 1 to [`MAX_EPISODES`], checked before any work.
pub fn episodes_parser() -> clap::builder::RangedU64ValueParser {
    clap::value_parser!(u64).range(1..=MAX_EPISODES)
}

/// The `--dynamics` parser: one of [`Dynamics::PRESETS`].
pub fn dynamics_parser() -> clap::builder::PossibleValuesParser {
    clap::builder::PossibleValuesParser::new(Dynamics::PRESETS)
}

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

/// The parser of step counts (`--steps`): 1 to [`MAX_TOTAL_STEPS`].
pub fn steps_parser() -> clap::builder::RangedU64ValueParser {
    clap::value_parser!(u64).range(1..=MAX_TOTAL_STEPS)
}

/// The `--calibration-states` parser: 1 to [`MAX_CALIBRATION_STATES`].
pub fn calibration_states_parser() -> clap::builder::RangedU64ValueParser<usize> {
    clap::builder::RangedU64ValueParser::<usize>::new().range(1..=MAX_CALIBRATION_STATES as u64)
}

/// Most threads `--jobs` takes: far more than any machine this runs on,
/// and few enough that a typo cannot ask for millions.
pub const MAX_JOBS: u64 = 1024;

/// The `--jobs` parser: 1 to [`MAX_JOBS`].
pub fn jobs_parser() -> clap::builder::RangedU64ValueParser<usize> {
    clap::builder::RangedU64ValueParser::<usize>::new().range(1..=MAX_JOBS)
}

/// Threads when `--jobs` is not given: every core, as cargo does (one where
/// the count is unknown).
pub fn default_jobs() -> usize {
    std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
}

pub mod bench_generalise;
pub mod bench_planner;
pub mod bench_runtime;
pub mod bench_sitl;
pub mod bench_sweep;
pub mod bench_train;
pub mod bench_world;
pub mod demo;
pub mod docs;
pub mod eval;
pub mod export;
pub mod inspect;
pub mod plot;
pub mod replay;
pub mod reproduce;
pub mod scenarios;
pub mod sitl;
mod sitl_report;
pub mod train;
