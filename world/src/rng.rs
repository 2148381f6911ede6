//! The world's randomness: the workspace's seeded generators, from `base`.
//!
//! The world owns its randomness so that one seed gives the same episode bit
//! for bit on every machine, run and thread count; nothing here reads a clock
//! or the operating system's entropy.

pub use base::rng::{derive_seed, splitmix64, Rng};

/// Seed streams of an episode, so that changing how one part draws numbers
/// does not shift the others.
pub(crate) mod stream {
    pub(crate) const LAYOUT: u64 = 1;
    pub(crate) const TARGET: u64 = 2;
    pub(crate) const SENSOR: u64 = 3;
    // 4 draws a family's city (`scenario::family`).
    pub(crate) const AIR: u64 = 5;
}
