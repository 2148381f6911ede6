//! Several worlds stepped together, each seen exactly as the flown agent
//! sees it.
//!
//! Per tick and world this mirrors `runtime::Agent::step`: the world's
//! `Sensed` becomes a runtime `Perception`, the `Tracker` is updated *before*
//! `encode`, and the shield's mask (`safe_actions`, minus `hold` where the
//! vehicle has none) is the set of moves the policy may choose from. The
//! network therefore trains on the very observations and choices it flies.

use runtime::{encode, ActionMask, ActionSet, Tracker, OBS_LEN};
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
        };
        e.observe(true);
        e
    }

    /// Start an episode from `seed`.
    pub fn reset(&mut self, seed: u64, shield: bool) {
        self.world.reset(seed);
        self.tracker.reset();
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
