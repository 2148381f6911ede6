//! Several worlds stepped together, each seen exactly as the flown agent
//! sees it.
//!
//! Each environment drives the runtime's own decide path, a
//! [`runtime::Pilot`]: per tick the world's `Sensed` becomes a runtime
//! `Perception` and [`Pilot::prepare`] updates the tracker, encodes the
//! observation, applies the shield's mask and asks the lost-target sweep
//! whether it flies. Only the forward pass differs from flight: the trainer
//! scores with its float network instead of the blob's integer one. With
//! the sweep off (the trainer's default) the network flies the long-loss
//! ticks itself.

use runtime::{ActionMask, Pilot, OBS_LEN};
use world::policy::{Oracle, Policy};
use world::{Action, Scenario, World};

use perception::perceive;

/// One environment: a world and the agent-side decide path that goes with it.
#[derive(Clone, Debug)]
pub struct Env {
    /// The simulator.
    pub world: World,
    /// The runtime's decide path around the network (reset with the world).
    pub pilot: Pilot,
    /// The observation of the current state.
    pub obs: [f32; OBS_LEN],
    /// The moves the policy may take now (shield applied if on).
    pub mask: ActionMask,
    /// The sweep's move this tick, if it flies instead of the network.
    pub forced: Option<Action>,
    /// The clairvoyant oracle, if it flies this environment instead of the
    /// network (a demonstration environment, `Config::demo_envs`); it plans
    /// each episode at reset.
    pub oracle: Option<Oracle>,
}

impl Env {
    /// A world on `scenario`, with the sweep on.
    pub fn new(scenario: &Scenario) -> Env {
        let mut e = Env {
            world: World::new(scenario.clone()),
            pilot: Pilot::new(scenario.uav.action_set()),
            obs: [0.0; OBS_LEN],
            mask: ActionMask::NONE,
            forced: None,
            oracle: None,
        };
        e.observe(true);
        e
    }

    /// The same, with the sweep on or off.
    pub fn with_sweep(mut self, on: bool) -> Env {
        self.pilot.set_sweep(on);
        self.observe(true);
        self
    }

    /// The same, flown by the clairvoyant oracle instead of the network.
    pub fn with_oracle(mut self) -> Env {
        self.oracle = Some(Oracle::new(self.world.scenario().clone()));
        self
    }

    /// Start an episode from `seed`.
    pub fn reset(&mut self, seed: u64, shield: bool) {
        self.world.reset(seed);
        if let Some(o) = &mut self.oracle {
            o.reset(seed);
        }
        self.pilot.reset();
        self.observe(shield);
    }

    /// Sense and prepare the decision, as the agent does.
    pub fn observe(&mut self, shield: bool) {
        let p = perceive(&self.world.sense());
        self.pilot.set_shield(shield);
        let prepared = self.pilot.prepare(&p);
        self.obs = prepared.obs.0;
        self.mask = prepared.allowed;
        self.forced = prepared.forced;
    }

    /// The move flown now: the oracle's in a demonstration environment,
    /// else the sweep's if it flies, else `choose()`, the policy's pick (an
    /// action index).
    pub fn flown(&mut self, choose: impl FnOnce() -> usize) -> usize {
        if let Some(o) = &mut self.oracle {
            return o.act(&self.world.sense()).index();
        }
        self.forced.map_or_else(choose, Action::index)
    }

    /// Take the move with index `action` and observe the result; returns
    /// the world's outcome, or `None` for an index that names no move of
    /// this world's action set.
    pub fn step(&mut self, action: usize, shield: bool) -> Option<world::StepOutcome> {
        let action = *self.pilot.action_set().actions().get(action)?;
        let out = self.world.step(action);
        self.observe(shield);
        Some(out)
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

    #[test]
    fn a_move_outside_the_action_set_is_refused() {
        let mut env = Env::new(&Scenario::load("paper-n3").unwrap());
        env.reset(0, true);
        assert!(
            env.step(Action::Hold.index(), true).is_none(),
            "paper-n3 has no hold"
        );
        assert!(env.step(Action::Up.index(), true).is_some());
        assert_eq!(env.world.tick(), 1);
    }

    #[test]
    fn without_the_sweep_nothing_is_forced() {
        let mut env = Env::new(&Scenario::load("paper-n3").unwrap()).with_sweep(false);
        env.reset(0, true);
        while !env.world.done() {
            assert_eq!(env.forced, None);
            env.step(0, true).unwrap();
        }
    }
}
