//! Several worlds stepped together, each seen exactly as the flown agent
//! sees it.
//!
//! Per tick and world this mirrors `runtime::Agent::step`: the world's
//! `Sensed` becomes a runtime `Perception`, the `Tracker` is updated *before*
//! `encode`, and the shield's mask (`safe_actions`, minus `hold` where the
//! vehicle has none) is the set of moves the policy may choose from. The
//! network therefore trains on the very observations and choices it flies.
//! In flight the agent's lost-target sweep takes over after a long loss;
//! with `sweep_on` an environment does the same (`forced` holds the move of
//! the runtime's own `Sweep`), and without it (the trainer's default) the
//! network flies those ticks itself.

use runtime::{encode, ActionMask, ActionSet, Sweep, Tracker, OBS_LEN};
use world::{Action, Scenario, World};

use crate::perception::perceive;

/// One environment: a world and the agent-side memory that goes with it.
#[derive(Clone, Debug)]
pub struct Env {
    /// The simulator.
    pub world: World,
    /// The agent's target memory (reset with the world).
    pub tracker: Tracker,
    /// The observation of the current state.
    pub obs: [f32; OBS_LEN],
    /// The moves the policy may take now (shield applied if on).
    pub mask: ActionMask,
    /// Whether the lost-target sweep flies, as in the agent (on for a bare
    /// `Env::new`; the trainer sets its config's `sweep`).
    pub sweep_on: bool,
    /// The sweep's memory (reset with the world).
    pub sweep: Sweep,
    /// The sweep's move this tick, if it flies instead of the network.
    pub forced: Option<usize>,
}

/// The action set a scenario's UAV offers.
pub fn action_set(scenario: &Scenario) -> ActionSet {
    if scenario.uav.hold_enabled {
        ActionSet::WithHold
    } else {
        ActionSet::Paper
    }
}

impl Env {
    /// A world on `scenario`.
    pub fn new(scenario: &Scenario) -> Env {
        let mut e = Env {
            world: World::new(scenario.clone()),
            tracker: Tracker::new(),
            obs: [0.0; OBS_LEN],
            mask: ActionMask::NONE,
            sweep_on: true,
            sweep: Sweep::new(),
            forced: None,
        };
        e.observe(true);
        e
    }

    /// The same, with the sweep on or off.
    pub fn with_sweep(mut self, on: bool) -> Env {
        self.sweep_on = on;
        self.sweep.reset();
        self.observe(true);
        self
    }

    /// Start an episode from `seed`.
    pub fn reset(&mut self, seed: u64, shield: bool) {
        self.world.reset(seed);
        self.tracker.reset();
        self.sweep.reset();
        self.observe(shield);
    }

    /// Sense, update the tracker, encode, and compute the mask, as the agent does.
    pub fn observe(&mut self, shield: bool) {
        let p = perceive(&self.world.sense());
        self.tracker.update(&p);
        self.obs = encode(&p, &self.tracker).0;
        let set = action_set(self.world.scenario());
        let mut available = ActionMask::of_set(set);
        if !p.vehicle.hold_enabled {
            available = available.without(runtime::Action::Hold);
        }
        self.mask = available;
        if shield {
            let safe = available.intersect(runtime::shield::safe_actions(&p, set));
            // The agent lets the network's choice through when no move is safe.
            if !safe.is_empty() {
                self.mask = safe;
            }
        }
        self.forced = if self.sweep_on {
            self.sweep
                .step(&p, &self.tracker, self.mask)
                .map(|a| a.index())
        } else {
            None
        };
    }

    /// The move flown now: the sweep's if it flies, else `choose()`, the
    /// policy's pick.
    pub fn flown(&self, choose: impl FnOnce() -> usize) -> usize {
        self.forced.unwrap_or_else(choose)
    }

    /// Take `action` and observe the result; returns the world's outcome.
    pub fn step(&mut self, action: usize, shield: bool) -> world::StepOutcome {
        let out = self
            .world
            .step(Action::from_index(action).unwrap_or(Action::North));
        self.observe(shield);
        out
    }
}

/// The best action of `q` among `mask` (ties to the lowest index, as the runtime).
pub fn masked_argmax(q: &[f32], mask: ActionMask) -> usize {
    let mut best: Option<usize> = None;
    for (i, v) in q.iter().enumerate() {
        if mask.contains(i) && best.is_none_or(|b| *v > q[b]) {
            best = Some(i);
        }
    }
    best.unwrap_or(0)
}

/// A uniformly random action of `mask` drawn with `u` in `[0, 1)`.
pub fn random_in(mask: ActionMask, n_actions: usize, r: u64) -> usize {
    let allowed: Vec<usize> = (0..n_actions).filter(|&i| mask.contains(i)).collect();
    if allowed.is_empty() {
        return (r % n_actions.max(1) as u64) as usize;
    }
    allowed[(r % allowed.len() as u64) as usize]
}

#[cfg(test)]
mod tests {
    use super::*;
    use runtime::build::{default_blob, DEFAULT_SEED};
    use runtime::{Agent, Blob};

    #[test]
    fn the_sweep_flies_here_exactly_as_in_the_agent() {
        // Drive one world with the flown agent's moves and check, tick by
        // tick, that the environment's mask and sweep agree with the agent.
        let (_, _, bytes) = default_blob(ActionSet::Paper, DEFAULT_SEED);
        let mut agent = Agent::new(Blob::load(&bytes).unwrap());
        let mut env = Env::new(&Scenario::load("paper-n3").unwrap());
        let mut swept = 0;
        for seed in 0..4 {
            env.reset(seed, true);
            agent.reset();
            while !env.world.done() {
                let d = agent.step(&perceive(&env.world.sense()));
                assert_eq!(
                    d.swept,
                    env.forced.is_some(),
                    "seed {seed} tick {}",
                    env.world.tick()
                );
                assert!(env.mask.contains(d.action.index()), "seed {seed}");
                if let Some(f) = env.forced {
                    assert_eq!(f, d.action.index(), "seed {seed} tick {}", env.world.tick());
                    swept += 1;
                }
                env.step(d.action.index(), true);
            }
        }
        // Random weights lose the target, so the sweep must have flown.
        assert!(swept > 100, "{swept}");

        // Off, it never flies.
        let mut env = Env::new(&Scenario::load("paper-n3").unwrap()).with_sweep(false);
        env.reset(0, true);
        while !env.world.done() {
            assert_eq!(env.forced, None);
            env.step(0, true);
        }
    }
}
