//! One tick of the flight loop: perception in, move out.
//!
//! [`Agent`] owns the validated blob, the tracker, the shield switch and the
//! lost-target sweep, and is what the firmware and the simulator glue call
//! each tick. It is the whole decide path: `Tracker::update`, `encode`, the
//! integer forward pass, the shield, and the sweep, which flies instead of
//! the network once the target has been lost for [`crate::sweep::SWEEP_AFTER_TICKS`].

use crate::action::{Action, ActionMask};
use crate::blob::Blob;
use crate::network::QValues;
use crate::observation::encode;
use crate::perception::Perception;
use crate::shield::{hazard, safe_actions, Hazard};
use crate::sweep::Sweep;
use crate::tracker::Tracker;

/// What the agent decided at one tick, with what it would have done unshielded.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decision {
    /// The move to fly.
    pub action: Action,
    /// The network's own choice among the available moves.
    pub greedy: Action,
    /// Whether the shield replaced `greedy` with `action`.
    pub shielded: bool,
    /// Whether the shield found no safe move and let `greedy` through.
    pub shield_gave_up: bool,
    /// Whether the lost-target sweep flew this move instead of the network
    /// (see [`crate::sweep`]).
    pub swept: bool,
    /// The quantised Q-values behind the choice.
    pub q: QValues,
}

/// A policy blob flying a vehicle.
#[derive(Clone, Debug)]
pub struct Agent<'a> {
    blob: Blob<'a>,
    tracker: Tracker,
    shield: bool,
    shield_interventions: u32,
    shield_collision_blocks: u32,
    sweep_on: bool,
    sweep: Sweep,
}

impl<'a> Agent<'a> {
    /// An agent for `blob`, with the shield on (the firmware default).
    pub fn new(blob: Blob<'a>) -> Agent<'a> {
        Agent {
            blob,
            tracker: Tracker::new(),
            shield: true,
            shield_interventions: 0,
            shield_collision_blocks: 0,
            sweep_on: true,
            sweep: Sweep::new(),
        }
    }

    /// Turns the shield on or off.
    pub fn set_shield(&mut self, on: bool) {
        self.shield = on;
    }

    /// Whether the shield is on.
    pub fn shield(&self) -> bool {
        self.shield
    }

    /// Turns the lost-target sweep on (the default) or off.
    pub fn set_sweep(&mut self, on: bool) {
        self.sweep_on = on;
        self.sweep.reset();
    }

    /// Whether the sweep is on.
    pub fn sweep(&self) -> bool {
        self.sweep_on
    }

    /// The blob it flies.
    pub fn blob(&self) -> &Blob<'a> {
        &self.blob
    }

    /// Its target memory.
    pub fn tracker(&self) -> &Tracker {
        &self.tracker
    }

    /// Times the shield replaced the network's move since the last reset,
    /// for any hazard.
    ///
    /// Most are harmless: a policy that holds its height by asking for `up`
    /// at the top level (a no-op for the vehicle) is masked as leaving the
    /// altitude band. [`Agent::shield_collision_blocks`] counts the ones that
    /// matter.
    pub fn shield_interventions(&self) -> u32 {
        self.shield_interventions
    }

    /// Of [`Agent::shield_interventions`], the times the network's move
    /// would have entered a known obstacle.
    pub fn shield_collision_blocks(&self) -> u32 {
        self.shield_collision_blocks
    }

    /// Forgets the episode: tracker and counters.
    pub fn reset(&mut self) {
        self.tracker.reset();
        self.shield_interventions = 0;
        self.shield_collision_blocks = 0;
        self.sweep.reset();
    }

    /// Decides this tick's move.
    ///
    /// `hold` is only chosen when the vehicle offers it
    /// (`VehicleSpec::hold_enabled`), shield or not.
    pub fn step(&mut self, p: &Perception) -> Decision {
        self.tracker.update(p);
        let obs = encode(p, &self.tracker);
        let q = self.blob.q_values(&obs);
        let set = self.blob.action_set();
        let mut available = ActionMask::of_set(set);
        if !p.vehicle.hold_enabled {
            available = available.without(Action::Hold);
        }
        let greedy_idx = q.best_in(available).unwrap_or(0);
        let greedy = Action::from_index(greedy_idx).unwrap_or(Action::North);
        let mut idx = greedy_idx;
        let mut shield_gave_up = false;
        let mut allowed = available;
        if self.shield {
            let safe = available.intersect(safe_actions(p, set));
            match q.best_in(safe) {
                Some(best) => {
                    idx = best;
                    allowed = safe;
                }
                None => shield_gave_up = true,
            }
        }
        if self.sweep_on {
            if let Some(a) = self.sweep.step(p, &self.tracker, allowed) {
                return Decision {
                    action: a,
                    greedy,
                    shielded: false,
                    shield_gave_up,
                    swept: true,
                    q,
                };
            }
        }
        let shielded = idx != greedy_idx;
        if shielded {
            self.shield_interventions = self.shield_interventions.saturating_add(1);
            if hazard(p, greedy) == Some(Hazard::Collision) {
                self.shield_collision_blocks = self.shield_collision_blocks.saturating_add(1);
            }
        }
        Decision {
            action: Action::from_index(idx).unwrap_or(Action::North),
            greedy,
            shielded,
            shield_gave_up,
            swept: false,
            q,
        }
    }
}
