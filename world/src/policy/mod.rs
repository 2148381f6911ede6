//! Policies: anything that picks a move from what the vehicle senses.
//!
//! The baselines here (`random`, `greedy`, `lookahead`) give a learned policy
//! something honest to beat; the clairvoyant `oracle` gives the ceiling. A learned policy flown through the integer
//! runtime implements the same trait elsewhere (the trainer crate).

mod greedy;
mod lookahead;
mod oracle;
mod random;

pub use greedy::Greedy;
pub use lookahead::Lookahead;
pub use oracle::Oracle;
pub use random::RandomPolicy;

use crate::sense::Sensed;
use crate::uav::Action;

/// Counters a policy may report per episode; all zero unless it says otherwise.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct PolicyCounters {
    /// Moves the action shield replaced, for any hazard (a building, the
    /// arena's edge, or the altitude band, where `up` at the top level is
    /// masked although the world would just ignore it).
    pub shield_interventions: u64,
    /// Of those, the moves that would have entered a known building or
    /// come too close to a moving one (`shield_static_blocks +
    /// shield_moving_blocks`).
    pub shield_collision_blocks: u64,
    /// Of those, the moves into a static building.
    pub shield_static_blocks: u64,
    /// Of those, the moves too close to a moving building, over the tick or
    /// the one after.
    pub shield_moving_blocks: u64,
    /// Of the interventions, the moves out of the altitude band (mostly `up`
    /// at the top level, which the vehicle would ignore).
    pub shield_altitude_masks: u64,
    /// Ticks with no safe move, where the shield flew the least bad one.
    pub shield_forced: u64,
}

/// A controller that picks one discrete move per tick.
pub trait Policy {
    /// A short name for tables and JSON (`greedy`, `paper-n3.tfdqn`, ...).
    fn name(&self) -> String;

    /// Forget everything from the last episode; `episode_seed` seeds any randomness.
    fn reset(&mut self, episode_seed: u64);

    /// Pick the move for this tick from what the vehicle senses.
    fn act(&mut self, sensed: &Sensed<'_>) -> Action;

    /// This episode's counters so far.
    fn counters(&self) -> PolicyCounters {
        PolicyCounters::default()
    }
}
