//! One module per subcommand.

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
