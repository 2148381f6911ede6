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
use crate::observation::{encode, BeliefSummary, Context, Observation};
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
    /// What contract v2 encodes beyond the perception: the belief as set
    /// ([`Pilot::set_belief`]), the own motion as remembered.
    context: Context,
    /// The last decision's position, tick, and the move's steps: where
    /// the next tick's own motion and setpoint lag are measured from.
    last: Option<Decided>,
}

/// What [`Pilot::prepare`] remembers of its tick for the next one.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Decided {
    tick: u32,
    uav_m: [f32; 3],
    step_m: f32,
    level_step_m: f32,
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
            context: Context::default(),
            last: None,
        }
    }

    /// What a road-map belief says of the target this tick
    /// (`crate::belief::Belief::summary`), or `None` without one: contract
    /// v2's belief features. Set before [`Pilot::prepare`]; it lasts until
    /// set again.
    pub fn set_belief(&mut self, belief: Option<BeliefSummary>) {
        self.context.belief = belief;
    }

    /// What it encoded beyond the perception at its last
    /// [`Pilot::prepare`]: the own motion and the belief.
    pub fn context(&self) -> &Context {
        &self.context
    }

    /// The move flown after [`Pilot::prepare`]: remembered as the setpoint
    /// the next tick's lag is measured to (`Action::target_from` of the
    /// prepared position, as the firmware sends it). [`Pilot::finish`]
    /// calls it; a caller that picks the move itself (the trainer) calls
    /// it with that move.
    pub fn flown(&mut self, action: Action) {
        self.context.last_setpoint_m = self
            .last
            .map(|d| action.target_from(d.uav_m, d.step_m, d.level_step_m));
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
        self.context = Context::default();
        self.last = None;
    }

    /// The first half of a tick: remember `p`, encode it, mask the moves,
    /// and let the sweep decide whether it flies.
    ///
    /// `hold` is only offered when the vehicle has it
    /// (`VehicleSpec::hold_enabled`), shield or not.
    pub fn prepare(&mut self, p: &Perception) -> Prepared {
        self.tracker.update(p);
        self.motion.update(p);
        self.context.velocity_m_per_tick = self.last.map(|d| {
            // Ticks the firmware missed spread the change over them.
            let ticks = p.tick.saturating_sub(d.tick).max(1) as f32;
            [0, 1, 2].map(|i| (p.uav_m[i] - d.uav_m[i]) / ticks)
        });
        self.last = Some(Decided {
            tick: p.tick,
            uav_m: p.uav_m,
            step_m: p.vehicle.step_m,
            level_step_m: p.vehicle.level_step_m(),
        });
        let obs = encode(p, &self.tracker, &self.context);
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
            self.flown(action);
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
        let action = chosen.or(greedy).unwrap_or(Action::Hold);
        self.flown(action);
        Choice {
            action,
            greedy,
            shielded,
            shield_gave_up: prepared.shield_gave_up,
            swept: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::observation::{BELIEF_BASE, MOTION_BASE, V1_LEN};
    use crate::shield::tests::paper_at;

    /// The paper's vehicle at `uav_m` on `tick`, nothing near.
    fn at(tick: u32, uav_m: [f32; 3]) -> Perception {
        paper_at(tick, uav_m, &[])
    }

    #[test]
    fn v2_reads_its_own_motion_and_the_setpoint_it_flew() {
        let mut pilot = Pilot::new(ActionSet::Paper);
        pilot.set_shield(false);
        let first = pilot.prepare(&at(0, [50.0, 50.0, 20.0]));
        assert_eq!(
            first.obs.0[MOTION_BASE..BELIEF_BASE],
            [0.0; 6],
            "nothing to measure yet"
        );
        // East asks for (52, 50, 20); the vehicle got 1.5 m of it.
        pilot.finish(&first, |_| Some(Action::East));
        assert_eq!(pilot.context().last_setpoint_m, Some([52.0, 50.0, 20.0]));
        let second = pilot.prepare(&at(1, [51.5, 50.0, 20.0]));
        let motion = &second.obs.0[MOTION_BASE..BELIEF_BASE];
        // 1.5 m over a 2 m move; 0.5 m short of the setpoint.
        assert_eq!(motion, [0.75, 0.0, 0.0, 0.25, 0.0, 0.0]);
        // A tick the firmware missed: the change is spread over both.
        pilot.flown(Action::North);
        let third = pilot.prepare(&at(3, [51.5, 54.0, 20.0]));
        assert_eq!(
            third.obs.0[MOTION_BASE + 1],
            1.0,
            "4 m over two ticks of 2 m moves"
        );
        assert_eq!(
            third.obs.0[MOTION_BASE + 4],
            -1.0,
            "2 m past the setpoint (51.5, 52)"
        );
        // A belief set before the tick is read; v1's features never change.
        pilot.set_belief(Some(BeliefSummary::default()));
        let fourth = pilot.prepare(&at(4, [51.5, 54.0, 20.0]));
        assert_eq!(fourth.obs.0[BELIEF_BASE], 1.0);
        pilot.reset();
        let fresh = pilot.prepare(&at(0, [50.0, 50.0, 20.0]));
        assert_eq!(
            fresh.obs.0[V1_LEN..],
            first.obs.0[V1_LEN..],
            "reset forgets the motion and the belief"
        );
        assert_eq!(fresh.obs, first.obs);
    }
}
