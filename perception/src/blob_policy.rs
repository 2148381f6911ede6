//! A `.tfdqn` blob flying in the simulator through the runtime's integer
//! path: the exact code that would run on the flight controller.

use runtime::{Agent, Blob, PolicyBlob};
use world::policy::{Policy, ShieldCounters};
use world::{Action, Sensed};

use crate::perceive;

/// A policy that decides with a validated blob, the shield on by default.
pub struct BlobPolicy {
    name: String,
    agent: Agent<'static>,
}

impl BlobPolicy {
    /// A policy flying `policy`, with the shield and the sweep on.
    pub fn new(policy: &PolicyBlob) -> BlobPolicy {
        BlobPolicy {
            name: policy.name().to_owned(),
            agent: Agent::new(policy.blob().clone()),
        }
    }

    /// Turns the lost-target sweep on (the default) or off.
    pub fn with_sweep(mut self, on: bool) -> BlobPolicy {
        self.agent.set_sweep(on);
        self
    }

    /// Turns the action shield on (the default) or off.
    pub fn with_shield(mut self, on: bool) -> BlobPolicy {
        self.agent.set_shield(on);
        self
    }

    /// The validated blob.
    pub fn blob(&self) -> &Blob<'static> {
        self.agent.blob()
    }
}

impl Policy for BlobPolicy {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn reset(&mut self, _episode_seed: u64) {
        // The runtime is deterministic; only its memory needs clearing.
        self.agent.reset();
    }

    fn act(&mut self, sensed: &Sensed<'_>) -> Action {
        self.agent.step(&perceive(sensed)).action
    }

    fn counters(&self) -> ShieldCounters {
        self.agent.shield_counters()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use runtime::host::{default_blob, DEFAULT_SEED};
    use runtime::ActionSet;
    use world::{Scenario, World};

    fn policy() -> BlobPolicy {
        let (_, _, bytes) = default_blob(ActionSet::Paper, DEFAULT_SEED);
        BlobPolicy::new(&PolicyBlob::from_vec("random.tfdqn", bytes).unwrap())
    }

    #[test]
    fn flies_an_episode_deterministically() {
        let mut world = World::new(Scenario::load("paper-n5").unwrap());
        let run = |p: &mut BlobPolicy, world: &mut World| {
            let m = world::eval::run_episode(world, p, 11, None);
            (format!("{m:?}"), p.counters())
        };
        let mut a = policy();
        let first = run(&mut a, &mut world);
        let second = run(&mut a, &mut world);
        assert_eq!(first, second, "same seed, same flight");
        assert_eq!(a.name(), "random.tfdqn");
    }

    #[test]
    fn the_shield_changes_random_weights_moves() {
        let mut world = World::new(Scenario::load("paper-n7").unwrap());
        let mut shielded = policy();
        let mut bare = policy().with_shield(false);
        let (mut interventions, mut blocks) = (0, 0);
        for seed in 0..5 {
            world::eval::run_episode(&mut world, &mut shielded, seed, None);
            let c = shielded.counters();
            interventions += c.interventions;
            blocks += c.collision_blocks();
            world::eval::run_episode(&mut world, &mut bare, seed, None);
            assert_eq!(bare.counters().interventions, 0);
        }
        // A random network runs into walls and edges; the shield must catch
        // some of each, and a block into a building is one intervention.
        assert!(blocks > 0);
        assert!(interventions > blocks, "{interventions} {blocks}");
    }
}
