//! One tick of the flight loop: perception in, move out.
//!
//! [`Agent`] is a validated blob and a [`Pilot`]: the pilot does everything
//! of the decide path but the forward pass (`Tracker::update`, `encode`, the
//! shield's mask, and the sweep, which flies instead of the network once the
//! target has been lost for [`crate::sweep::SWEEP_AFTER_TICKS`]), and the
//! blob's integer network scores the moves in between. The firmware and the
//! simulator glue call [`Agent::step`] each tick.

use crate::action::Action;
use crate::blob::Blob;
use crate::network::QValues;
use crate::perception::Perception;
use crate::pilot::Pilot;
use crate::tracker::Tracker;

/// What the agent decided at one tick, with what it would have done unshielded.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decision {
    /// The move to fly.
    pub action: Action,
    /// The network's own choice among the available moves (`None` only for a
    /// network that scores none, which `Blob::load` refuses).
    pub greedy: Option<Action>,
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
    pilot: Pilot,
}

impl<'a> Agent<'a> {
    /// An agent for `blob`, with the shield and the sweep on (the firmware
    /// defaults).
    pub fn new(blob: Blob<'a>) -> Agent<'a> {
        Agent {
            pilot: Pilot::new(blob.action_set()),
            blob,
        }
    }

    /// Turns the shield on or off.
    pub fn set_shield(&mut self, on: bool) {
        self.pilot.set_shield(on);
    }

    /// Whether the shield is on.
    pub fn shield(&self) -> bool {
        self.pilot.shield()
    }

    /// Turns the lost-target sweep on (the default) or off.
    pub fn set_sweep(&mut self, on: bool) {
        self.pilot.set_sweep(on);
    }

    /// Where the sweep searches once it flies: see
    /// [`Pilot::set_search_goal`].
    pub fn set_search_goal(&mut self, goal: Option<[f32; 2]>) {
        self.pilot.set_search_goal(goal);
    }

    /// What a road-map belief says of the target this tick: see
    /// [`Pilot::set_belief`].
    pub fn set_belief(&mut self, belief: Option<crate::BeliefSummary>) {
        self.pilot.set_belief(belief);
    }

    /// Whether the sweep is on.
    pub fn sweep(&self) -> bool {
        self.pilot.sweep()
    }

    /// The blob it flies.
    pub fn blob(&self) -> &Blob<'a> {
        &self.blob
    }

    /// The decide path around the network: tracker, shield, sweep, counters.
    pub fn pilot(&self) -> &Pilot {
        &self.pilot
    }

    /// Its target memory.
    pub fn tracker(&self) -> &Tracker {
        self.pilot.tracker()
    }

    /// See [`Pilot::shield_counters`].
    pub fn shield_counters(&self) -> crate::pilot::ShieldCounters {
        self.pilot.shield_counters()
    }

    /// Forgets the episode: tracker, sweep and counters.
    pub fn reset(&mut self) {
        self.pilot.reset();
    }

    /// Decides this tick's move: [`Pilot::prepare`], the integer forward
    /// pass, [`Pilot::finish`].
    pub fn step(&mut self, p: &Perception) -> Decision {
        let prepared = self.pilot.prepare(p);
        let q = self.blob.q_values(&prepared.obs);
        let choice = self.pilot.finish(&prepared, |mask| q.best_action_in(mask));
        Decision {
            action: choice.action,
            greedy: choice.greedy,
            shielded: choice.shielded,
            shield_gave_up: choice.shield_gave_up,
            swept: choice.swept,
            q,
        }
    }
}
