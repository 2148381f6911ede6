//! One module per subcommand.

pub use trainer::config::{MAX_CALIBRATION_STATES, MAX_EPISODES, MAX_TOTAL_STEPS};
use world::dynamics::Dynamics;

/// The `--episodes` parser: 1 to [`MAX_EPISODES`], checked before any work.
pub fn episodes_parser() -> clap::builder::RangedU64ValueParser {
    clap::value_parser!(u64).range(1..=MAX_EPISODES)
}

/// The `--dynamics` parser: one of [`Dynamics::PRESETS`].
pub fn dynamics_parser() -> clap::builder::PossibleValuesParser {
    clap::builder::PossibleValuesParser::new(Dynamics::PRESETS)
}

pub use ::eval::{default_jobs, flyable_tick_ms, own_tick_ms, with_dynamics};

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

pub mod bench_detector;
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
pub mod import_osm;
pub mod inspect;
pub mod plot;
pub mod render;
pub mod replay;
pub mod reproduce;
pub mod scenarios;
pub mod sitl;
mod sitl_args;
mod sitl_report;
pub mod sweep;
pub mod train;
pub mod train_detector;
