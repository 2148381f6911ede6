//! The world's [`world::Sensed`] as the runtime's [`runtime::Perception`]:
//! the `tfdqn-perception` crate, re-exported where the trainer's callers
//! have always found it.

pub use perception::{perceive, vehicle_spec};
