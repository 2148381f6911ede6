//! A `.tfdqn` blob flying in the simulator through the runtime's integer
//! path: the exact code that would run on the flight controller.

use runtime::belief::BeliefConfig;
use runtime::{Agent, Blob, Contract, PolicyBlob};
use world::policy::{Policy, ShieldCounters};
use world::{Action, Sensed};

use crate::{perceive, EpisodeBelief};

/// How a blob searches once the target has been lost for long
/// (`runtime::sweep`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Search {
    /// Not at all: the network flies on (`eval --no-sweep`).
    Off,
    /// The runtime's sweep along its waypoint grid (the default, and what
    /// the firmware flies without a road map). A contract v2 blob reads the
    /// road-map belief, and so flies [`Search::Belief`] instead.
    #[default]
    Grid,
    /// The sweep flown to where a road-map belief of the target
    /// (`runtime::belief`) puts the most probability mass; the grid until
    /// the first sighting (`eval --belief-sweep`). The firmware flies the
    /// same with a road map in its partition (`sitl run --belief-sweep`):
    /// the same settings (`BeliefConfig::for_envelope`) and seed, at every
    /// episode's start.
    Belief,
}

impl Search {
    /// How `blob` flies when asked to search this way: a contract v2 blob
    /// reads the belief, so its sweep searches it instead of the grid.
    pub fn flown_by(self, blob: &Blob<'_>) -> Search {
        match self {
            Search::Grid if blob.contract() == Contract::V2 => Search::Belief,
            other => other,
        }
    }
}

impl From<bool> for Search {
    /// The sweep on (its grid) or off.
    fn from(on: bool) -> Search {
        if on {
            Search::Grid
        } else {
            Search::Off
        }
    }
}

/// A policy that decides with a validated blob, the shield on by default.
pub struct BlobPolicy {
    name: String,
    agent: Agent<'static>,
    search: Search,
    /// The road-map belief of the target, updated each tick for a
    /// [`Search::Belief`] sweep and for a contract v2 blob, which reads it.
    belief: EpisodeBelief,
}

impl BlobPolicy {
    /// A policy flying `policy`, with the shield and the sweep on.
    pub fn new(policy: &PolicyBlob) -> BlobPolicy {
        let cfg = BeliefConfig::for_envelope(&policy.blob().metadata().envelope);
        BlobPolicy {
            name: policy.name().to_owned(),
            agent: Agent::new(policy.blob().clone()),
            search: Search::Grid,
            belief: EpisodeBelief::new(cfg),
        }
    }

    /// Turns the lost-target sweep on (the default) or off.
    pub fn with_sweep(self, on: bool) -> BlobPolicy {
        self.with_search(on.into())
    }

    /// How it searches for a target lost for long (see [`Search`]).
    pub fn with_search(mut self, search: Search) -> BlobPolicy {
        self.agent.set_sweep(search != Search::Off);
        self.search = search;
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
        // The runtime is deterministic; only its memory needs clearing. The
        // belief starts from its fixed seed, as the firmware's does: a
        // flight controller never learns the simulator's episode seed.
        self.agent.reset();
        self.belief.reset();
    }

    fn act(&mut self, sensed: &Sensed<'_>) -> Action {
        let p = perceive(sensed);
        let v2 = self.agent.blob().contract() == Contract::V2;
        // A v2 blob flies with its belief, so its sweep searches where the
        // belief says, as the firmware's does with a flashed road map.
        let sweep_to_it = self.search.flown_by(self.agent.blob()) == Search::Belief;
        if sweep_to_it || v2 {
            // The firmware's order: the belief, then the sweep's goal and
            // the features, then the decision.
            let belief = self.belief.update(sensed, &p, v2);
            if sweep_to_it {
                self.agent.set_search_goal(belief.and_then(|b| b.goal_m));
            }
            self.agent.set_belief(belief.filter(|_| v2));
        }
        self.agent.step(&p).action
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
