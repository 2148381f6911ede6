//! The world's randomness: the workspace's seeded generators, from `base`.
//!
//! The world owns its randomness so that one seed gives the same episode bit
//! for bit on every machine, run and thread count; nothing here reads a clock
//! or the operating system's entropy.

pub use base::rng::{derive_seed, splitmix64, Rng};
