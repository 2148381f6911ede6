//! Policies: anything that picks a move from what the vehicle senses.
//!
//! The baselines here (`random`, `greedy`, `lookahead`) give a learned policy
//! something honest to beat; the clairvoyant `oracle` gives the ceiling. A learned policy flown through the integer
//! runtime implements the same trait elsewhere (`perception::BlobPolicy`).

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

/// What a policy's action shield did this episode: the workspace's one
/// counter type (`base::shield`); all zero for a policy without a shield.
pub use base::ShieldCounters;

/// A controller that picks one discrete move per tick.
pub trait Policy {
    /// A short name for tables and JSON (`greedy`, `paper-n3.tfdqn`, ...).
    fn name(&self) -> String;

    /// Forget everything from the last episode; `episode_seed` seeds any randomness.
    fn reset(&mut self, episode_seed: u64);

    /// Pick the move for this tick from what the vehicle senses.
    fn act(&mut self, sensed: &Sensed<'_>) -> Action;

    /// This episode's shield counters so far.
    fn counters(&self) -> ShieldCounters {
        ShieldCounters::default()
    }
}
