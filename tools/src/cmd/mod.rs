//! One module per subcommand.

/// Most episodes one command flies (`--episodes`), checked by the argument
/// parser before any work: a million paper episodes are a day of `lookahead`
/// and about 100 MB of per-episode figures, and a count past it is a typo,
/// not a plan (`--episodes 18446744073709551615` used to abort allocating).
pub const MAX_EPISODES: u64 = 1_000_000;

/// The `--episodes` parser: 1 to [`MAX_EPISODES`].
pub fn episodes_parser() -> clap::builder::RangedU64ValueParser {
    clap::value_parser!(u64).range(1..=MAX_EPISODES)
}

pub mod bench_runtime;
pub mod bench_sitl;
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
pub mod train;
