//! The decide path around the network: everything of one tick but the
//! forward pass.
//!
//! [`Pilot::prepare`] updates the tracker, encodes the observation, works
//! out which moves the vehicle offers and which of them the shield lets
//! through, and asks the lost-target sweep whether it flies this tick.
//! The caller then scores the moves with a network, and
//! [`Pilot::finish`] turns the scores into the move to fly and counts the
//! shield's work.
//!
//! The flown agent ([`crate::Agent`]) scores with the integer network of its
//! blob; the trainer's environments score with the float network they are
//! learning, through this same code. So the network learns on exactly the
//! observations, masks and sweep it flies with, by construction.

use crate::action::{Action, ActionMask, ActionSet};
use crate::motion::ObstacleMotion;
use crate::observation::{encode, Observation};
use crate::perception::Perception;
use crate::shield::{assess, Hazard};
use crate::sweep::Sweep;
use crate::tracker::Tracker;

/// What [`Pilot::prepare`] hands the network at one tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Prepared {
    /// The observation the network scores.
    pub obs: Observation,
    /// The moves the vehicle offers: the action set, less `hold` where the
    /// vehicle has none.
    pub available: ActionMask,
    /// The moves the network may choose from: `available` less the moves the
    /// shield finds unsafe, or all of `available` when the shield is off or
    /// finds none safe.
    pub allowed: ActionMask,
    /// Whether the shield was on and found no safe move. It then allows
    /// only its least bad move (the largest predicted clearance), or, when
    /// every move leaves the arena or the altitude band, every available one.
    pub shield_gave_up: bool,
    /// The sweep's move, when it flies instead of the network this tick.
    pub forced: Option<Action>,
    /// Why the shield found each move unsafe, by [`Action::index`] (all
    /// `None` with the shield off).
    pub hazards: [Option<Hazard>; Action::ALL.len()],
}

/// What the shield did this flight: the workspace's one counter type.
pub use base::ShieldCounters;

/// What [`Pilot::finish`] decided.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Choice {
    /// The move to fly.
    pub action: Action,
    /// The network's own choice among the available moves (`None` only for a
    /// network that scores none of them, which `Blob::load` refuses).
    pub greedy: Option<Action>,
    /// Whether the shield replaced `greedy` with `action`.
    pub shielded: bool,
    /// Whether the shield found no safe move and let `greedy` through.
    pub shield_gave_up: bool,
    /// Whether the lost-target sweep flew this move instead of the network
    /// (see [`crate::sweep`]).
    pub swept: bool,
}

/// The decide path's state between ticks: target memory, the shield and
/// sweep switches, the sweep's memory and the shield's counters.
#[derive(Clone, Debug)]
pub struct Pilot {
    set: ActionSet,
    tracker: Tracker,
    motion: ObstacleMotion,
    shield: bool,
    counters: ShieldCounters,
    sweep_on: bool,
    sweep: Sweep,
    /// Where the sweep searches this tick, if a belief says
    /// ([`Pilot::set_search_goal`]).
    search_goal: Option<[f32; 2]>,
}

impl Pilot {
    /// A pilot for a network scoring `set`, with the shield and the sweep on
    /// (the firmware's defaults).
    pub fn new(set: ActionSet) -> Pilot {
        Pilot {
            set,
            tracker: Tracker::new(),
            motion: ObstacleMotion::new(),
            shield: true,
            counters: ShieldCounters::default(),
            sweep_on: true,
            sweep: Sweep::new(),
            search_goal: None,
        }
    }

    /// Where the sweep flies this tick when it flies: a belief's search
    /// goal (`crate::belief::Belief::search_goal`), or `None` for its grid.
    /// Set before [`Pilot::prepare`]; it lasts until set again.
    pub fn set_search_goal(&mut self, goal: Option<[f32; 2]>) {
        self.search_goal = goal;
    }

    /// The action set it decides over.
    pub fn action_set(&self) -> ActionSet {
        self.set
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

    /// Its target memory.
    pub fn tracker(&self) -> &Tracker {
        &self.tracker
    }

    /// The shield's work since the last reset, by cause. Most
    /// interventions are harmless: a policy that holds its height by asking
    /// for `up` at the top level (a no-op for the vehicle) is masked as
    /// leaving the altitude band; `collision_blocks` counts the ones that
    /// matter.
    pub fn shield_counters(&self) -> ShieldCounters {
        self.counters
    }

    /// How the known obstacles move, as the shield predicts with.
    pub fn motion(&self) -> &ObstacleMotion {
        &self.motion
    }

    /// Forgets the episode: tracker, obstacle motion, sweep and counters.
    pub fn reset(&mut self) {
        self.tracker.reset();
        self.motion.reset();
        self.counters = ShieldCounters::default();
        self.sweep.reset();
        self.search_goal = None;
    }

    /// The first half of a tick: remember `p`, encode it, mask the moves,
    /// and let the sweep decide whether it flies.
    ///
    /// `hold` is only offered when the vehicle has it
    /// (`VehicleSpec::hold_enabled`), shield or not.
    pub fn prepare(&mut self, p: &Perception) -> Prepared {
        self.tracker.update(p);
        self.motion.update(p);
        let obs = encode(p, &self.tracker);
        let mut available = ActionMask::of_set(self.set);
        if !p.vehicle.hold_enabled {
            available = available.without(Action::Hold);
        }
        let mut allowed = available;
        let mut shield_gave_up = false;
        let mut hazards = [None; Action::ALL.len()];
        if self.shield {
            let verdict = assess(p, &self.motion, available);
            hazards = verdict.hazards;
            if verdict.safe.is_empty() {
                shield_gave_up = true;
                // The least bad move; with none (every move leaves the arena
                // or the band, or the perception is broken) the network's own.
                if let Some(least_bad) = verdict.least_bad {
                    allowed = ActionMask::NONE.with(least_bad);
                }
            } else {
                allowed = verdict.safe;
            }
        }
        let forced = if self.sweep_on {
            self.sweep
                .step_toward(p, &self.tracker, allowed, self.search_goal)
        } else {
            None
        };
        Prepared {
            obs,
            available,
            allowed,
            shield_gave_up,
            forced,
            hazards,
        }
    }

    /// The second half: `best_in(mask)` is the network's best move among
    /// `mask` (ties to the lowest index); the sweep's move, if it flies,
    /// wins, else the best allowed move. Counts the shield's interventions.
    ///
    /// A network that scores no move at all (which `Blob::load` refuses)
    /// makes the vehicle hold its position: the one move that goes nowhere.
    pub fn finish(
        &mut self,
        prepared: &Prepared,
        mut best_in: impl FnMut(ActionMask) -> Option<Action>,
    ) -> Choice {
        let greedy = best_in(prepared.available);
        if prepared.shield_gave_up && prepared.allowed != prepared.available {
            self.counters.forced = self.counters.forced.saturating_add(1);
        }
        if let Some(action) = prepared.forced {
            return Choice {
                action,
                greedy,
                shielded: false,
                shield_gave_up: prepared.shield_gave_up,
                swept: true,
            };
        }
        let chosen = if prepared.allowed == prepared.available {
            greedy
        } else {
            best_in(prepared.allowed)
        };
        let shielded = chosen != greedy;
        if let (true, Some(greedy)) = (shielded, greedy) {
            let c = &mut self.counters;
            c.interventions = c.interventions.saturating_add(1);
            let cause = match prepared.hazards[greedy.index()] {
                Some(Hazard::Collision) => Some(&mut c.static_blocks),
                Some(Hazard::MovingObstacle) => Some(&mut c.moving_blocks),
                Some(Hazard::OutOfAltitude) => Some(&mut c.altitude_masks),
                Some(Hazard::OutOfArena) => Some(&mut c.arena_masks),
                None => None,
            };
            if let Some(n) = cause {
                *n = n.saturating_add(1);
            }
        }
        Choice {
            action: chosen.or(greedy).unwrap_or(Action::Hold),
            greedy,
            shielded,
            shield_gave_up: prepared.shield_gave_up,
            swept: false,
        }
    }
}
