//! The discrete moves and which of them a network scores.
//!
//! Defined once for the whole workspace in `base::action` (the world applies
//! the same moves); re-exported here so firmware code names them from the
//! runtime alone.

pub use base::action::{Action, ActionMask, ActionSet};
pub use base::setpoint::Setpoint;
