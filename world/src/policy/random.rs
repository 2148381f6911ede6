//! The `random` baseline: a uniformly random move every tick.

use super::Policy;
use crate::rng::{derive_seed, Rng};
use crate::sense::Sensed;
use crate::uav::Action;

/// Picks uniformly among the scenario's moves.
#[derive(Clone, Debug)]
pub struct RandomPolicy {
    seed: u64,
    rng: Rng,
}

impl RandomPolicy {
    /// A random policy; `seed` is mixed with each episode's seed.
    pub fn new(seed: u64) -> RandomPolicy {
        RandomPolicy {
            seed,
            rng: Rng::new(seed),
        }
    }
}

impl Policy for RandomPolicy {
    fn name(&self) -> String {
        "random".to_string()
    }

    fn reset(&mut self, episode_seed: u64) {
        self.rng = Rng::new(derive_seed(self.seed, episode_seed));
    }

    fn act(&mut self, sensed: &Sensed<'_>) -> Action {
        let actions = sensed.uav_spec.actions();
        actions[self.rng.below(actions.len() as u64) as usize]
    }
}
