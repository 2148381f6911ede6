//! The sweep: what the agent flies once the target has been lost too long.
//!
//! The network decides from the observation, and after [`SWEEP_AFTER_TICKS`]
//! without a sighting the observation stops changing except for the
//! vehicle's own position (the tracker's staleness saturates, the dead
//! reckoning stops). A deterministic policy then often settles into a loop,
//! two cells back and forth, and never finds the target again: on the
//! shipped policies these episodes cost most of the distance to the
//! clairvoyant ceiling. The sweep replaces the network in that state with a
//! plain search, the way a flight controller hands a lost target to a search
//! pattern:
//!
//! 1. climb to the top level, where the footprint is widest;
//! 2. fly to the waypoint nearest the dead-reckoned target (or to the
//!    vehicle's own, if it never saw one) on a grid whose cells the top-level
//!    footprint covers;
//! 3. visit the grid's waypoints back and forth in boustrophedon order, a
//!    waypoint counting as reached once the footprint covers its whole cell,
//!    or given up when a building keeps the vehicle from it too long; a
//!    building in the way is passed on one side, chosen once per leg.
//!
//! An expanding square around the dead-reckoned target, the textbook search
//! for a target last seen at a known point, measured worse than this grid
//! on every scenario tried (docs/experiments.md, "What no flight sees"),
//! probably because the target has been driving for 32 ticks by then.
//!
//! It only ever picks among the moves it is allowed (the shield's), and hands
//! control back to the network at the first sighting. Like the rest of the
//! runtime it reads no clock: the same perceptions give the same moves.

use crate::action::{Action, ActionMask};
use crate::observation::T_NV_CAP;
use crate::perception::Perception;
use crate::tracker::Tracker;

/// Ticks without a sighting before the sweep takes over: the tracker's
/// staleness cap, after which the network's observation no longer changes
/// with the loss. Measured on the gen-2 fleet blobs (docs/experiments.md,
/// "What no flight sees", which cites the evaluations): after 16 ticks the
/// sweep cuts short searches the network would have won; after 64 it wins
/// authors-sim and loses urban-hard and the fleet.
pub const SWEEP_AFTER_TICKS: u32 = T_NV_CAP;

/// Most waypoints along one axis of the grid.
const MAX_PER_AXIS: u8 = 4;

/// A leg is given up after this many times its straight-line ticks, plus
/// [`LEG_SLACK_TICKS`] (a building may stand in the way).
const LEG_PATIENCE: f32 = 2.0;
const LEG_SLACK_TICKS: f32 = 8.0;

/// The waypoint being flown to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Leg {
    /// Index in the boustrophedon order.
    index: u8,
    /// Walking the order upwards.
    forward: bool,
    /// Ticks spent on this leg.
    ticks: u16,
    /// The way round a building that blocks the straight line, once chosen
    /// kept for the leg, so that the vehicle does not step back and forth.
    detour: Option<Action>,
}

/// The sweep's memory. Call [`Sweep::step`] once per tick, after the
/// tracker's update.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Sweep {
    leg: Option<Leg>,
    /// Flying to a search goal (a belief's): the way round a building,
    /// once chosen, as a leg keeps it.
    goal_detour: Option<Action>,
}

/// The waypoint grid over the arena.
#[derive(Clone, Copy, Debug)]
struct Grid {
    min: [f32; 2],
    cell: [f32; 2],
    n: [u8; 2],
}

impl Grid {
    fn of(p: &Perception) -> Grid {
        let reach = 2.0 * p.vehicle.fov_half_width_m(p.vehicle.h_max_m);
        let mut n = [1u8; 2];
        let mut cell = [0.0f32; 2];
        for k in 0..2 {
            let span = (p.arena.max_m[k] - p.arena.min_m[k]).max(0.0);
            let cells = if reach > 0.0 {
                libm::ceilf(span / reach)
            } else {
                1.0
            };
            n[k] = if cells >= f32::from(MAX_PER_AXIS) {
                MAX_PER_AXIS
            } else if cells >= 1.0 {
                cells as u8
            } else {
                1
            };
            cell[k] = span / f32::from(n[k]);
        }
        Grid {
            min: p.arena.min_m,
            cell,
            n,
        }
    }

    fn len(&self) -> u8 {
        self.n[0] * self.n[1]
    }

    /// Waypoint `index` of the boustrophedon order: rows along x, every
    /// other row reversed, so consecutive waypoints are neighbours.
    fn waypoint(&self, index: u8) -> [f32; 2] {
        let row = index / self.n[0];
        let mut col = index % self.n[0];
        if row % 2 == 1 {
            col = self.n[0] - 1 - col;
        }
        [
            self.min[0] + self.cell[0] * (f32::from(col) + 0.5),
            self.min[1] + self.cell[1] * (f32::from(row) + 0.5),
        ]
    }

    fn nearest(&self, at: [f32; 2]) -> u8 {
        let mut best = (f32::INFINITY, 0);
        for i in 0..self.len() {
            let w = self.waypoint(i);
            let d = (w[0] - at[0]) * (w[0] - at[0]) + (w[1] - at[1]) * (w[1] - at[1]);
            if d < best.0 {
                best = (d, i);
            }
        }
        best.1
    }
}

impl Leg {
    /// The next waypoint, turning back at either end of the order.
    fn advance(&mut self, len: u8) {
        self.ticks = 0;
        self.detour = None;
        if len <= 1 {
            return;
        }
        if self.forward && self.index + 1 >= len {
            self.forward = false;
        } else if !self.forward && self.index == 0 {
            self.forward = true;
        }
        if self.forward {
            self.index += 1;
        } else {
            self.index -= 1;
        }
    }
}

/// Where the target probably is: the last sighting carried on by its
/// velocity for at most [`T_NV_CAP`] ticks; the vehicle itself if it never
/// saw one.
fn guess(p: &Perception, tracker: &Tracker) -> [f32; 2] {
    match (tracker.last_seen(), tracker.t_nv(p.tick)) {
        (Some(s), Some(t)) => {
            let v = tracker.velocity_m_per_tick();
            let dt = t.min(T_NV_CAP) as f32;
            [s.pos_m[0] + v[0] * dt, s.pos_m[1] + v[1] * dt]
        }
        _ => [p.uav_m[0], p.uav_m[1]],
    }
}

/// The horizontal move back the other way.
fn opposite(a: Action) -> Action {
    match a {
        Action::North => Action::South,
        Action::South => Action::North,
        Action::East => Action::West,
        Action::West => Action::East,
        other => other,
    }
}

impl Sweep {
    /// A sweep that is not flying.
    pub const fn new() -> Sweep {
        Sweep {
            leg: None,
            goal_detour: None,
        }
    }

    /// Forgets everything (start of an episode).
    pub fn reset(&mut self) {
        *self = Sweep::new();
    }

    /// Whether the sweep is in charge: the target was lost long enough at
    /// the last step (it may still have found no allowed move to fly).
    pub fn active(&self) -> bool {
        self.leg.is_some()
    }

    /// This tick's move, or `None` when the network should decide: the target
    /// was seen less than [`SWEEP_AFTER_TICKS`] ago, or no allowed move
    /// helps.
    pub fn step(
        &mut self,
        p: &Perception,
        tracker: &Tracker,
        allowed: ActionMask,
    ) -> Option<Action> {
        self.step_toward(p, tracker, allowed, None)
    }

    /// [`Sweep::step`], but with a search `goal` (where a belief of the
    /// target puts it, `crate::belief::Belief::search_goal`) the sweep flies
    /// there at the top level instead of along its grid; with `None` it is
    /// exactly [`Sweep::step`].
    pub fn step_toward(
        &mut self,
        p: &Perception,
        tracker: &Tracker,
        allowed: ActionMask,
        goal: Option<[f32; 2]>,
    ) -> Option<Action> {
        let lost = tracker.t_nv(p.tick).unwrap_or(p.tick);
        if lost < SWEEP_AFTER_TICKS {
            self.leg = None;
            self.goal_detour = None;
            return None;
        }
        if let Some(goal) = goal {
            return fly_toward(p, allowed, goal, &mut self.goal_detour);
        }
        let grid = Grid::of(p);
        let here = [p.uav_m[0], p.uav_m[1]];
        let leg = self.leg.get_or_insert_with(|| Leg {
            index: grid.nearest(guess(p, tracker)),
            forward: true,
            ticks: 0,
            detour: None,
        });

        // Reached once the top-level footprint covers the waypoint's whole
        // cell (or within a step, where the cells are wider than that);
        // given up when overdue.
        let half_top = p.vehicle.fov_half_width_m(p.vehicle.h_max_m);
        let step = p.vehicle.step_m.max(1e-3);
        let spacing = grid.cell[0].max(grid.cell[1]);
        let reach = (half_top - 0.5 * spacing).max(step);
        let patience = LEG_PATIENCE * (spacing / step) + LEG_SLACK_TICKS;
        for _ in 0..grid.len() {
            let w = grid.waypoint(leg.index);
            let d = [w[0] - here[0], w[1] - here[1]];
            let reached = libm::fabsf(d[0]).max(libm::fabsf(d[1])) <= reach;
            if reached || f32::from(leg.ticks) > patience {
                leg.advance(grid.len());
            } else {
                break;
            }
        }
        leg.ticks = leg.ticks.saturating_add(1);
        fly_toward(p, allowed, grid.waypoint(leg.index), &mut leg.detour)
    }
}

/// One move toward `w` at the top level: climb first; then along the axis
/// with the larger gap, round a building on the side `detour` chose the
/// first time (toward `w` if it can); then any allowed horizontal move.
fn fly_toward(
    p: &Perception,
    allowed: ActionMask,
    w: [f32; 2],
    detour: &mut Option<Action>,
) -> Option<Action> {
    let here = [p.uav_m[0], p.uav_m[1]];
    let step = p.vehicle.step_m.max(1e-3);
    let climbing = p.uav_m[2] < p.vehicle.h_max_m - 0.5 * p.vehicle.level_step_m();
    if climbing && allowed.contains(Action::Up.index()) {
        return Some(Action::Up);
    }
    let d = [w[0] - here[0], w[1] - here[1]];
    let toward_x = if d[0] > 0.0 {
        Action::East
    } else {
        Action::West
    };
    let toward_y = if d[1] > 0.0 {
        Action::North
    } else {
        Action::South
    };
    let ((first, first_d), (second, second_d)) = if libm::fabsf(d[0]) >= libm::fabsf(d[1]) {
        ((toward_x, d[0]), (toward_y, d[1]))
    } else {
        ((toward_y, d[1]), (toward_x, d[0]))
    };
    let ok = |a: Action| allowed.contains(a.index());
    let needed = |dist: f32| libm::fabsf(dist) >= 0.5 * step;
    if needed(first_d) && !ok(first) {
        // A building in the way: go round it along the other axis, on the
        // side chosen the first time (toward the waypoint if possible).
        let side = [*detour, Some(second), Some(opposite(second))]
            .into_iter()
            .flatten()
            .find(|a| ok(*a));
        *detour = side.or(*detour);
        if side.is_some() {
            return side;
        }
    }
    // Toward the waypoint along either axis that still needs it, then
    // any other horizontal move.
    [(first, first_d), (second, second_d)]
        .into_iter()
        .filter(|(_, dist)| needed(*dist))
        .map(|(a, _)| a)
        .chain([Action::North, Action::East, Action::South, Action::West])
        .find(|a| ok(*a))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::action::ActionSet;
    use crate::perception::{Arena, VehicleSpec};
    use crate::tracker::Tracker;

    fn spec() -> VehicleSpec {
        VehicleSpec {
            step_m: 2.0,
            h_min_m: 5.0,
            h_max_m: 40.0,
            n_levels: 8,
            fov_half_angle_rad: core::f32::consts::PI / 6.0,
            margin_m: 10.0,
            hold_enabled: false,
        }
    }

    fn at(tick: u32, uav: [f32; 3]) -> Perception {
        Perception::new(tick, uav, Arena::square(100.0), spec())
    }

    /// Fly the sweep alone in open sky from `start`, moving as the vehicle
    /// would; returns the positions after each move.
    fn fly(start: [f32; 3], from_tick: u32, ticks: u32) -> Vec<[f32; 3]> {
        let (mut sweep, tracker) = (Sweep::new(), Tracker::new());
        let all = ActionMask::of_set(ActionSet::Paper);
        let mut uav = start;
        let mut path = Vec::new();
        for t in from_tick..from_tick + ticks {
            let a = sweep
                .step(&at(t, uav), &tracker, all)
                .expect("the target is lost");
            let (dx, dy) = a.horizontal();
            let (dx, dy) = (f32::from(dx), f32::from(dy));
            uav[0] += dx * 2.0;
            uav[1] += dy * 2.0;
            uav[2] = (uav[2] + a.level_delta() as f32 * 5.0).clamp(5.0, 40.0);
            path.push(uav);
        }
        path
    }

    /// With a belief's goal the sweep flies there, not along its grid;
    /// without one it is the grid's sweep, move for move.
    #[test]
    fn with_a_search_goal_it_flies_there_instead_of_its_grid() {
        let tracker = Tracker::new();
        let all = ActionMask::of_set(ActionSet::Paper);
        let p = at(SWEEP_AFTER_TICKS, [50.0, 50.0, 40.0]);
        let mut sweep = Sweep::new();
        assert_eq!(
            sweep.step_toward(&p, &tracker, all, Some([80.0, 52.0])),
            Some(Action::East)
        );
        assert_eq!(
            sweep.step_toward(&p, &tracker, all, Some([49.0, 10.0])),
            Some(Action::South)
        );
        let low = at(SWEEP_AFTER_TICKS, [50.0, 50.0, 20.0]);
        assert_eq!(
            sweep.step_toward(&low, &tracker, all, Some([80.0, 50.0])),
            Some(Action::Up),
            "it climbs first, where the footprint is widest"
        );
        let (mut a, mut b) = (Sweep::new(), Sweep::new());
        for t in SWEEP_AFTER_TICKS..SWEEP_AFTER_TICKS + 20 {
            let p = at(t, [30.0, 70.0, 40.0]);
            assert_eq!(
                a.step(&p, &tracker, all),
                b.step_toward(&p, &tracker, all, None)
            );
        }
    }

    #[test]
    fn the_network_decides_until_the_loss_is_long() {
        let mut sweep = Sweep::new();
        let all = ActionMask::of_set(ActionSet::Paper);
        let tracker = Tracker::new();
        assert_eq!(
            sweep.step(
                &at(SWEEP_AFTER_TICKS - 1, [50.0, 50.0, 20.0]),
                &tracker,
                all
            ),
            None
        );
        assert!(!sweep.active());
        assert_eq!(
            sweep.step(&at(SWEEP_AFTER_TICKS, [50.0, 50.0, 20.0]), &tracker, all),
            Some(Action::Up),
            "climbs first"
        );
        assert!(sweep.active());
        // A sighting hands control back at once.
        let mut seen = at(SWEEP_AFTER_TICKS + 1, [50.0, 50.0, 25.0]);
        seen.target_from_uav_m = Some([1.0, 1.0, -25.0]);
        let mut tracker = Tracker::new();
        tracker.update(&seen);
        assert_eq!(sweep.step(&seen, &tracker, all), None);
        assert!(!sweep.active());
    }

    #[test]
    fn it_covers_the_arena_with_its_footprint() {
        // From a corner, lost since the start: within 400 ticks every point of
        // the arena has been under the top-level footprint.
        let path = fly([-8.0, -8.0, 20.0], SWEEP_AFTER_TICKS, 400);
        let half = spec().fov_half_width_m(40.0);
        for gx in 0..=20 {
            for gy in 0..=20 {
                let (x, y) = (gx as f32 * 5.0, gy as f32 * 5.0);
                assert!(
                    path.iter().any(|u| u[2] >= 40.0
                        && libm::fabsf(u[0] - x) <= half
                        && libm::fabsf(u[1] - y) <= half),
                    "({x}, {y}) never seen"
                );
            }
        }
        // It stays inside the arena plus margin.
        assert!(path
            .iter()
            .all(|u| (-10.0..=110.0).contains(&u[0]) && (-10.0..=110.0).contains(&u[1])));
    }

    #[test]
    fn it_goes_round_a_tower_instead_of_stepping_back_and_forth() {
        // A tower taller than the ceiling stands between the vehicle and the
        // waypoint it is flying to; flown with the shield's mask, the sweep
        // must get past it and never revisit a cell twice in a row.
        use crate::perception::Obstacle;
        use crate::shield::safe_actions;
        let (mut sweep, tracker) = (Sweep::new(), Tracker::new());
        let mut uav = [98.0f32, 84.0, 40.0];
        let tower = Obstacle::new(70.0, 85.0, 7.0, 50.0);
        let mut path = Vec::new();
        for t in SWEEP_AFTER_TICKS..SWEEP_AFTER_TICKS + 60 {
            let mut p = at(t, uav);
            p.push_obstacle(tower).unwrap();
            let a = sweep
                .step(&p, &tracker, safe_actions(&p, ActionSet::Paper))
                .expect("a safe move");
            let (dx, dy) = a.horizontal();
            let (dx, dy) = (f32::from(dx), f32::from(dy));
            uav = [uav[0] + dx * 2.0, uav[1] + dy * 2.0, 40.0];
            path.push(uav);
        }
        assert!(
            path.windows(3).all(|w| w[0] != w[2]),
            "back and forth: {path:?}"
        );
        assert!(
            path.iter().any(|u| u[0] < 62.0),
            "never got past the tower: {path:?}"
        );
    }

    #[test]
    fn it_never_picks_a_move_it_is_not_allowed() {
        let (mut sweep, tracker) = (Sweep::new(), Tracker::new());
        let only_south = ActionMask::NONE.with(Action::South);
        for t in 40..80 {
            let a = sweep.step(&at(t, [90.0, 90.0, 40.0]), &tracker, only_south);
            assert_eq!(a, Some(Action::South));
        }
        assert_eq!(
            sweep.step(&at(90, [90.0, 90.0, 40.0]), &tracker, ActionMask::NONE),
            None
        );
    }

    #[test]
    fn it_starts_where_the_target_was_heading() {
        let mut tracker = Tracker::new();
        for t in 0..3u32 {
            let mut p = at(t, [80.0, 80.0, 40.0]);
            p.target_from_uav_m = Some([t as f32, 0.0, -40.0]);
            tracker.update(&p);
        }
        let mut sweep = Sweep::new();
        let all = ActionMask::of_set(ActionSet::Paper);
        // Last seen at (82, 80) moving east at 1 m/tick: the guess is about
        // (114, 80), nearest the waypoint at (83.3, 83.3).
        let a = sweep.step(
            &at(2 + SWEEP_AFTER_TICKS, [20.0, 20.0, 40.0]),
            &tracker,
            all,
        );
        assert_eq!(
            a,
            Some(Action::East),
            "north-east, the x axis first on a tie"
        );
        let w = Grid::of(&at(0, [0.0; 3])).waypoint(sweep.leg.unwrap().index);
        assert!(w[0] > 80.0 && w[1] > 80.0, "{w:?}");
    }
}
