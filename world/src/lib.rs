//! A deterministic model of the TF-DQN urban arena (Bhagat & Sujit).
//!
//! One UAV tracks one ground vehicle among buildings, cylinders (the
//! paper's) or prisms over polygons (a real city's):
//!
//! - [`roads`]: the road graph the target drives (a lattice helper builds the
//!   authors' layout);
//! - [`target`]: the target's varying speed and uniform, no-U-turn choices at junctions;
//! - [`obstacles`]: static and slowly moving buildings, and a seeded layout generator;
//! - [`uav`]: the six discrete moves (plus an optional `hold`) and height levels;
//! - [`dynamics`]: how the UAV flies between decisions: the paper's discrete
//!   hop, or a multicopter under PX4-like position control;
//! - [`fov`] and [`geometry`]: the footprint `d_FOV = 2 z tan(theta)`, the exact
//!   segment/cylinder occlusion test, the collision test;
//! - [`prism`]: the same tests for buildings over polygons, and the grid
//!   that finds the few near a point or a line of sight;
//! - [`city`]: an OpenStreetMap import (the `osm` crate) as roads the
//!   target can drive and prisms;
//! - [`reward`]: Algorithm 1, first matching branch wins;
//! - [`scenario`]: every setting, from a validated TOML file;
//! - [`env`](mod@env): [`World`], which resets from a seed and steps one tick per move;
//! - [`sense`]: what a real vehicle knows — the only thing policies see;
//! - [`camera`]: the downward camera's picture at the true pose, for a
//!   detector to learn from (no policy sees it yet);
//! - [`policy`]: the trait, the `random`, `greedy` and `lookahead` baselines,
//!   and the clairvoyant `oracle` that bounds them all;
//! - [`metrics`] and [`eval`]: per-episode metrics, averages with 95 % intervals,
//!   and the episode runner.
//!
//! Frames and units: x east, y north, z altitude up, metres; speeds are
//! metres per tick. The discrete world never needs a tick's duration; a
//! multicopter's `[dynamics] tick_ms` gives it (0.1 s by default, SITL's
//! tick), and with it the vehicle's speeds in m/s.
//!
//! Determinism: all randomness comes from [`rng::Rng`] seeded by the caller;
//! nothing reads a clock. The world knows nothing of MAVLink or candle.

pub mod camera;
pub mod city;
pub mod dynamics;
pub mod env;
pub mod eval;
pub mod fov;
pub mod geometry;
pub mod layout;
pub mod metrics;
pub mod obstacles;
pub mod policy;
pub mod prism;
pub mod reward;
pub mod rng;
pub mod roads;
pub mod scenario;
pub mod sense;
pub mod target;
pub mod uav;

pub use env::{StepOutcome, TargetSensor, World};
pub use scenario::Scenario;
pub use sense::Sensed;
pub use uav::Action;
