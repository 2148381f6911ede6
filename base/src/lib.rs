//! The vocabulary every tfdqn crate shares, and nothing else.
//!
//! - [`action`]: the UAV's discrete moves ([`Action`]), the sets of them a
//!   network scores ([`ActionSet`]) and masks over them ([`ActionMask`]).
//!   The move indices are the network's output indices and part of the blob
//!   contract, so the world that trains a network and the runtime that flies
//!   it must agree on them by construction: this is the one definition.
//! - [`setpoint`]: the position-and-velocity setpoint a move becomes, which
//!   the firmware sends and the world's multicopter flies.
//! - [`shield`]: what the action shield did in a flight ([`ShieldCounters`]),
//!   counted by the runtime and reported by the world's metrics, and the
//!   margin it keeps from walls and roofs ([`WALL_CLEARANCE_M`]).
//! - [`footprint`]: the circle a building over a polygon is known by where
//!   only cylinders are, which the world and the firmware compute alike.
//! - [`rng`]: the seeded generators (SplitMix64 and xoshiro256**). Every
//!   random draw in the workspace, from a building's position to a weight's
//!   initial value or a dropped datagram, comes from one of them.
//! - [`input_file`] (feature `std`, host only): reading a file the user
//!   named, refusing FIFOs, devices and oversized files before reading.
//!
//! The crate depends on nothing and, without `std`, is `no_std` and
//! allocates nothing, so both the simulator (`world`) and the flight runtime
//! (`runtime`) build on it without pulling the other in.
#![cfg_attr(not(any(test, feature = "std")), no_std)]
#![deny(unsafe_code)]
#![warn(missing_docs)]

pub mod action;
pub mod footprint;
#[cfg(any(test, feature = "std"))]
pub mod input_file;
pub mod rng;
pub mod setpoint;
pub mod shield;

pub use action::{Action, ActionMask, ActionSet};
pub use rng::{derive_seed, splitmix64, Rng, SplitMix64};
pub use setpoint::Setpoint;
pub use shield::{ShieldCounters, WALL_CLEARANCE_M};
