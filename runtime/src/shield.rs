//! The action shield: masks moves that would hit a known obstacle, leave the
//! arena margin or leave the altitude band, so the best remaining one is flown.
//!
//! The network is trained to avoid these moves but is not proven to; the
//! shield is the cheap guarantee. It works on the same perception as the
//! encoder and judges the position after the move with the paper's
//! collision test `C` (horizontal distance `<= r` and `z <= h`), widened by
//! [`WALL_CLEARANCE_M`]: a move must end that far outside the wall or above
//! the roof, so that the perception's rounding (the fence's grid, `f32`)
//! can never let a move the shield passed end inside a wall in the world.
//!
//! [`assess`] also sees how obstacles move ([`ObstacleMotion`]). A static
//! obstacle is judged as above, at the end of the move. A moving one is
//! judged along the whole tick: the vehicle's straight path against the
//! obstacle sliding at its estimated velocity must keep [`CLEARANCE_M`] from
//! its wall or its roof. And since a move commits the vehicle to the cell it
//! ends in, a move next to a moving obstacle is only safe if some move from
//! there keeps that clearance over the tick after. When no move is safe, the
//! one with the largest predicted clearance is flown ([`Verdict::least_bad`]).
//!
//! Worst case: [`assess`] judges each of the 7 moves against each of
//! [`MAX_OBSTACLES`] obstacles, and, for a move ending near a moving one,
//! each of 7 next moves again: `7 * 16 * (1 + 7)` obstacle tests, each a few
//! multiplications and at most one square root; no loop depends on data.

use crate::action::{Action, ActionMask, ActionSet};
use crate::limits::MAX_OBSTACLES;
use crate::motion::{ObstacleMotion, MAX_OBSTACLE_SPEED_M};
use crate::perception::{Obstacle, Perception};

pub use base::WALL_CLEARANCE_M;

/// Clearance the shield keeps from a moving obstacle's predicted wall and
/// roof, metres. It covers what the velocity estimate misses: a building at
/// the end of its track turns back, so for one tick the prediction is off by
/// up to twice its speed (`2 * MAX_OBSTACLE_SPEED_M`); plus the static
/// margin, which a building standing still at its turn needs as any wall.
pub const CLEARANCE_M: f32 = 2.0 * MAX_OBSTACLE_SPEED_M + WALL_CLEARANCE_M;

// The static margin must cover the fence's rounding of a centre (half a
// grid step) many times over; the rest of it is for `f32`.
const _: () =
    assert!((WALL_CLEARANCE_M as f64) >= 100.0 * 0.5 / crate::fence_grid::FENCE_UNITS_PER_M);

const N_ACTIONS: usize = Action::ALL.len();

/// Slack on the altitude band, as a fraction of one level step, so float
/// rounding in level altitudes never masks a legal move.
const LEVEL_SLACK: f32 = 1e-3;

/// Why a move is unsafe (the first reason found).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Hazard {
    /// The position after the move is inside a known obstacle or within
    /// [`WALL_CLEARANCE_M`] of its wall and roof.
    Collision,
    /// The move leaves the arena plus its margin.
    OutOfArena,
    /// The move leaves the altitude band (up at the top, down at the bottom).
    OutOfAltitude,
    /// The move comes within [`CLEARANCE_M`] of a moving obstacle over the
    /// tick, or leaves the vehicle next to one with no such move after.
    MovingObstacle,
}

/// Position after `action`, metres (no clamping: the shield wants to know
/// where the move would go).
pub fn next_position(p: &Perception, action: Action) -> [f32; 3] {
    position_after(p, p.uav_m, action)
}

/// Position after `action` from `from`, metres.
fn position_after(p: &Perception, from: [f32; 3], action: Action) -> [f32; 3] {
    let (dx, dy) = action.horizontal();
    let (dx, dy) = (f32::from(dx), f32::from(dy));
    let step = p.vehicle.step_m;
    [
        from[0] + dx * step,
        from[1] + dy * step,
        from[2] + action.level_delta() as f32 * p.vehicle.level_step_m(),
    ]
}

/// Why `action` is unsafe under `p` if obstacles stood still, or `None`
/// when it is safe. [`assess`] is the shield with their motion.
///
/// A perception with non-finite numbers makes every comparison false, which
/// reads as "outside the arena": the shield then masks every horizontal move
/// and the caller falls back to the network's choice.
pub fn hazard(p: &Perception, action: Action) -> Option<Hazard> {
    let next = next_position(p, action);
    if let Some(h) = envelope_hazard(p, action, next) {
        return Some(h);
    }
    if p.obstacles.iter().any(|o| o.within(next, WALL_CLEARANCE_M)) {
        return Some(Hazard::Collision);
    }
    None
}

/// The arena and altitude checks of a move ending at `next`.
fn envelope_hazard(p: &Perception, action: Action, next: [f32; 3]) -> Option<Hazard> {
    let margin = p.vehicle.margin_m;
    let inside = |v: f32, lo: f32, hi: f32| v >= lo - margin && v <= hi + margin;
    if !(inside(next[0], p.arena.min_m[0], p.arena.max_m[0])
        && inside(next[1], p.arena.min_m[1], p.arena.max_m[1]))
    {
        return Some(Hazard::OutOfArena);
    }
    if action.level_delta() != 0 {
        let slack = LEVEL_SLACK * p.vehicle.level_step_m();
        let ok = p.vehicle.level_step_m() > 0.0
            && next[2] >= p.vehicle.h_min_m - slack
            && next[2] <= p.vehicle.h_max_m + slack;
        if !ok {
            return Some(Hazard::OutOfAltitude);
        }
    }
    None
}

/// The vehicle's offset from an obstacle's centre at the closest moment of
/// a tick in which the vehicle flies straight from `from` to `to` and the
/// obstacle's centre moves from `center` by `v`.
fn closest_offset(center: [f32; 2], v: [f32; 2], from: [f32; 3], to: [f32; 3]) -> [f32; 2] {
    // The offset is a + s d over the tick, s in [0, 1].
    let a = [from[0] - center[0], from[1] - center[1]];
    let d = [
        to[0] - v[0] - center[0] - a[0],
        to[1] - v[1] - center[1] - a[1],
    ];
    let dd = d[0] * d[0] + d[1] * d[1];
    let s = if dd > 0.0 {
        (-(a[0] * d[0] + a[1] * d[1]) / dd).clamp(0.0, 1.0)
    } else {
        0.0
    };
    [a[0] + s * d[0], a[1] + s * d[1]]
}

/// Whether that tick keeps `margin` from the obstacle's wall, or keeps the
/// vehicle `margin` above its roof throughout. No square root: this is the
/// shield's inner loop. False for non-finite input (callers skip broken
/// obstacles first).
fn swept_clear(
    o: &Obstacle,
    center: [f32; 2],
    v: [f32; 2],
    from: [f32; 3],
    to: [f32; 3],
    margin: f32,
) -> bool {
    if from[2].min(to[2]) - o.height_m >= margin {
        return true;
    }
    let c = closest_offset(center, v, from, to);
    let wall = o.radius_m + margin;
    c[0] * c[0] + c[1] * c[1] >= wall * wall
}

/// The least clearance of that tick: the gap to the wall at the closest
/// moment, or the height above the roof if the vehicle stays above it,
/// whichever is larger. Negative inside. Only for choosing the least bad
/// move, when no move is safe.
fn swept_clearance(
    o: &Obstacle,
    center: [f32; 2],
    v: [f32; 2],
    from: [f32; 3],
    to: [f32; 3],
) -> f32 {
    let c = closest_offset(center, v, from, to);
    let wall = libm::sqrtf(c[0] * c[0] + c[1] * c[1]) - o.radius_m;
    let roof = from[2].min(to[2]) - o.height_m;
    wall.max(roof)
}

/// A moving obstacle as the shield sees it this tick.
#[derive(Clone, Copy)]
struct Mover {
    obstacle: Obstacle,
    velocity: [f32; 2],
}

/// The obstacles that can matter this tick and the next, split once per
/// [`assess`]: static ones (tested at the end of a move), and moving ones
/// (along it), broken and distant ones left out.
struct Scene {
    statics: heapless::Vec<Obstacle, MAX_OBSTACLES>,
    movers: heapless::Vec<Mover, MAX_OBSTACLES>,
}

impl Scene {
    fn new(p: &Perception, motion: &ObstacleMotion) -> Scene {
        // Two moves of the vehicle, three ticks of an obstacle and the
        // clearance: anything further cannot touch this tick's or the
        // next's moves. A vertical move adds no horizontal reach.
        let reach = 2.0 * p.vehicle.step_m.abs() + 3.0 * MAX_OBSTACLE_SPEED_M + CLEARANCE_M;
        let mut scene = Scene {
            statics: heapless::Vec::new(),
            movers: heapless::Vec::new(),
        };
        for (i, o) in p.obstacles.iter().enumerate() {
            if !o.is_finite() {
                continue;
            }
            let d = [p.uav_m[0] - o.center_m[0], p.uav_m[1] - o.center_m[1]];
            let near = o.radius_m + reach;
            // A non-finite vehicle position compares false and keeps them all.
            if d[0] * d[0] + d[1] * d[1] > near * near {
                continue;
            }
            // Cannot fail: each holds MAX_OBSTACLES and `p` no more.
            if motion.is_moving(i) {
                let _ = scene.movers.push(Mover {
                    obstacle: *o,
                    velocity: motion.velocity(i),
                });
            } else {
                let _ = scene.statics.push(*o);
            }
        }
        scene
    }

    /// Whether the move `from -> to` made `ahead` ticks from now keeps
    /// `margin` from every moving obstacle (their centres advanced by
    /// `ahead` ticks).
    fn moving_clear(&self, from: [f32; 3], to: [f32; 3], ahead: f32, margin: f32) -> bool {
        self.movers.iter().all(|m| {
            let o = &m.obstacle;
            let v = m.velocity;
            let center = [o.center_m[0] + v[0] * ahead, o.center_m[1] + v[1] * ahead];
            swept_clear(o, center, v, from, to, margin)
        })
    }

    /// The least clearance from any obstacle of the move `from -> to` now:
    /// along the tick for moving ones, at its end for static ones;
    /// `f32::INFINITY` with none.
    fn least_clearance(&self, from: [f32; 3], to: [f32; 3]) -> f32 {
        let moving = self
            .movers
            .iter()
            .map(|m| swept_clearance(&m.obstacle, m.obstacle.center_m, m.velocity, from, to));
        let fixed = self
            .statics
            .iter()
            .map(|o| swept_clearance(o, o.center_m, [0.0; 2], to, to));
        moving.chain(fixed).fold(f32::INFINITY, f32::min)
    }

    /// Why the move `action` from `from`, `ahead` ticks from now, is unsafe.
    fn move_hazard(
        &self,
        p: &Perception,
        from: [f32; 3],
        action: Action,
        ahead: f32,
    ) -> Option<Hazard> {
        let to = position_after(p, from, action);
        if let Some(h) = envelope_hazard(p, action, to) {
            return Some(h);
        }
        if self.statics.iter().any(|o| o.within(to, WALL_CLEARANCE_M)) {
            return Some(Hazard::Collision);
        }
        if !self.moving_clear(from, to, ahead, CLEARANCE_M) {
            return Some(Hazard::MovingObstacle);
        }
        None
    }
}

/// The shield's judgement of every move of one tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Verdict {
    /// Why each move is unsafe, by [`Action::index`]; `None` for a safe move
    /// and for moves that were not candidates.
    pub hazards: [Option<Hazard>; N_ACTIONS],
    /// The moves with no hazard.
    pub safe: ActionMask,
    /// When no candidate is safe: the one that stays in the arena and the
    /// altitude band with the largest predicted clearance from every
    /// obstacle; `None` when none stays in them.
    pub least_bad: Option<Action>,
}

/// Judges each move of `candidates` under `p` and the obstacles' `motion`
/// (see the module docs).
pub fn assess(p: &Perception, motion: &ObstacleMotion, candidates: ActionMask) -> Verdict {
    let mut hazards = [None; N_ACTIONS];
    let mut safe = ActionMask::NONE;
    let scene = Scene::new(p, motion);
    // A move ending this close to a moving obstacle's next position may be
    // a trap: one tick of the vehicle and two of the obstacle away.
    let reach = CLEARANCE_M + p.vehicle.step_m.abs() + 2.0 * MAX_OBSTACLE_SPEED_M;
    let moves = || {
        Action::ALL
            .iter()
            .copied()
            .filter(|a| candidates.contains(a.index()))
    };
    for action in moves() {
        let to = next_position(p, action);
        let mut h = scene.move_hazard(p, p.uav_m, action, 0.0);
        if h.is_none() && !scene.moving_clear(to, to, 1.0, reach) {
            let escape = moves().any(|b| scene.move_hazard(p, to, b, 1.0).is_none());
            if !escape {
                h = Some(Hazard::MovingObstacle);
            }
        }
        hazards[action.index()] = h;
        if h.is_none() {
            safe = safe.with(action);
        }
    }
    // No safe move: the one inside the arena and the band with the largest
    // clearance from every obstacle; none when every move leaves them (or
    // the perception is broken), and the caller lets the network choose.
    let least_bad = safe.is_empty().then(|| {
        let mut best: (Option<Action>, f32) = (None, f32::NEG_INFINITY);
        for action in moves() {
            if matches!(
                hazards[action.index()],
                Some(Hazard::Collision | Hazard::MovingObstacle)
            ) {
                let gap = scene.least_clearance(p.uav_m, next_position(p, action));
                if best.0.is_none() || gap > best.1 {
                    best = (Some(action), gap);
                }
            }
        }
        best.0
    });
    Verdict {
        hazards,
        safe,
        least_bad: least_bad.flatten(),
    }
}

/// The actions of `set` that are safe under `p`.
pub fn safe_actions(p: &Perception, set: ActionSet) -> ActionMask {
    let mut mask = ActionMask::NONE;
    for &action in set.actions() {
        if hazard(p, action).is_none() {
            mask = mask.with(action);
        }
    }
    mask
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::perception::{Arena, Obstacle, VehicleSpec};

    fn perception(uav: [f32; 3]) -> Perception {
        let spec = VehicleSpec {
            step_m: 5.0,
            h_min_m: 10.0,
            h_max_m: 60.0,
            n_levels: 11,
            fov_half_angle_rad: 0.5,
            margin_m: 0.0,
            hold_enabled: true,
        };
        Perception::new(0, uav, Arena::square(100.0), spec)
    }

    fn check(p: &Perception, expected: [Option<Hazard>; 7]) {
        for (action, want) in Action::ALL.iter().zip(expected) {
            assert_eq!(hazard(p, *action), want, "{action:?}");
        }
    }

    #[test]
    fn open_sky_is_safe() {
        let p = perception([50.0, 50.0, 30.0]);
        check(&p, [None; 7]);
        assert_eq!(
            safe_actions(&p, ActionSet::Paper),
            ActionMask::of_set(ActionSet::Paper)
        );
    }

    #[test]
    fn corner_at_the_top_level() {
        let p = perception([0.0, 100.0, 60.0]);
        let out = Some(Hazard::OutOfArena);
        check(
            &p,
            [
                out,
                None,
                out,
                None,
                Some(Hazard::OutOfAltitude),
                None,
                None,
            ],
        );
    }

    #[test]
    fn obstacles_and_the_ground_level() {
        let mut p = perception([50.0, 50.0, 10.0]);
        // A 20 m building 5 m east: east collides, and at the bottom level down is out.
        p.push_obstacle(Obstacle::new(57.0, 50.0, 3.0, 20.0))
            .unwrap();
        check(
            &p,
            [
                None,
                None,
                None,
                Some(Hazard::Collision),
                None,
                Some(Hazard::OutOfAltitude),
                None,
            ],
        );
        // Above its roof, east is clear.
        p.uav_m[2] = 25.0;
        assert_eq!(hazard(&p, Action::East), None);
        // The margin lets the vehicle go 5 m outside.
        let mut q = perception([100.0, 50.0, 30.0]);
        assert_eq!(hazard(&q, Action::East), Some(Hazard::OutOfArena));
        q.vehicle.margin_m = 5.0;
        assert_eq!(hazard(&q, Action::East), None);
    }

    #[test]
    fn non_finite_perception_masks_instead_of_panicking() {
        let p = perception([f32::NAN, 50.0, 30.0]);
        assert_eq!(hazard(&p, Action::North), Some(Hazard::OutOfArena));
        assert_eq!(safe_actions(&p, ActionSet::WithHold), ActionMask::NONE);
    }

    /// A perception of the paper's vehicle (2 m moves, 8 levels 5-40 m) at
    /// `uav` on `tick`, with `obstacles`.
    pub(crate) fn paper_at(tick: u32, uav: [f32; 3], obstacles: &[Obstacle]) -> Perception {
        let spec = VehicleSpec {
            step_m: 2.0,
            h_min_m: 5.0,
            h_max_m: 40.0,
            n_levels: 8,
            fov_half_angle_rad: 0.5,
            margin_m: 0.0,
            hold_enabled: false,
        };
        let mut p = Perception::new(tick, uav, Arena::square(100.0), spec);
        for o in obstacles {
            p.push_obstacle(*o).unwrap();
        }
        p
    }

    #[test]
    fn with_still_obstacles_assess_is_the_static_shield() {
        // Every sample perception twice, so that velocities are estimated
        // (as zero): the verdict must be hazard() move for move.
        #[cfg(feature = "std")]
        for (p, _) in crate::host::sample_perceptions(3, 300) {
            let mut m = ObstacleMotion::new();
            m.update(&p);
            let mut q = p.clone();
            q.tick = p.tick.wrapping_add(1);
            m.update(&q);
            let v = assess(&q, &m, ActionMask::of_set(ActionSet::WithHold));
            for &a in &Action::ALL {
                assert_eq!(v.hazards[a.index()], hazard(&q, a), "{a:?}");
            }
        }
    }

    #[test]
    fn a_building_moving_into_the_landing_cell_masks_the_move() {
        // A 50 m building whose wall is 1.4 m east of where `east` lands,
        // moving west at 0.5 m per tick: the endpoint test sees a clear
        // cell, the swept one sees the wall arrive within the clearance.
        let b = |x: f32| Obstacle::new(x, 50.0, 3.0, 50.0);
        let uav = [50.0, 50.0, 20.0];
        let mut m = ObstacleMotion::new();
        m.update(&paper_at(0, uav, &[b(56.9)]));
        let p = paper_at(1, uav, &[b(56.4)]);
        m.update(&p);
        assert_eq!(
            hazard(&p, Action::East),
            None,
            "the static shield lets it through"
        );
        let v = assess(&p, &m, ActionMask::of_set(ActionSet::Paper));
        assert_eq!(
            v.hazards[Action::East.index()],
            Some(Hazard::MovingObstacle)
        );
        assert_eq!(v.hazards[Action::West.index()], None, "moving away is fine");
        assert!(v.safe.contains(Action::West.index()) && v.least_bad.is_none());
    }

    #[test]
    fn a_move_into_a_dead_end_before_a_moving_building_is_a_trap() {
        // `north` lands in a pocket at the 40 m ceiling: thin static towers
        // west, east and north of it, a low roof just under it (so `down`
        // hits it), and a building coming up from the south at the speed
        // bound, which will be too close to go back a tick later. The move
        // itself keeps the clearance; what follows it cannot.
        let uav = [50.0, 50.0, 40.0];
        let pocket = [
            Obstacle::new(47.5, 52.0, 1.0, 60.0),
            Obstacle::new(52.5, 52.0, 1.0, 60.0),
            Obstacle::new(50.0, 54.5, 1.0, 60.0),
            Obstacle::new(50.0, 52.0, 0.5, 37.0),
        ];
        let with_mover = |y: f32| {
            let mut all = pocket.to_vec();
            all.push(Obstacle::new(50.0, y, 2.0, 60.0));
            all
        };
        let mut m = ObstacleMotion::new();
        m.update(&paper_at(0, uav, &with_mover(45.8)));
        let p = paper_at(1, uav, &with_mover(46.3));
        m.update(&p);
        let v = assess(&p, &m, ActionMask::of_set(ActionSet::Paper));
        assert_eq!(hazard(&p, Action::North), None, "the landing cell is clear");
        assert_eq!(
            v.hazards[Action::North.index()],
            Some(Hazard::MovingObstacle),
            "{v:?}"
        );
        // Without the mover the pocket has a way out (back south).
        let mut still = ObstacleMotion::new();
        let q = paper_at(1, uav, &pocket);
        still.update(&paper_at(0, uav, &pocket));
        still.update(&q);
        assert_eq!(
            assess(&q, &still, ActionMask::of_set(ActionSet::Paper)).hazards[Action::North.index()],
            None
        );
    }

    #[test]
    fn with_no_safe_move_the_least_bad_is_the_clearest() {
        // Boxed in at the top level: static walls west, east and south, a
        // building closing from the north. Every horizontal move is blocked,
        // up leaves the band; `down` is the least bad, being inside nothing.
        let obstacles = [
            Obstacle::new(47.0, 50.0, 1.5, 60.0),
            Obstacle::new(53.0, 50.0, 1.5, 60.0),
            Obstacle::new(50.0, 47.0, 1.5, 60.0),
            Obstacle::new(50.0, 53.0, 1.5, 60.0),
        ];
        let uav = [50.0, 50.0, 40.0];
        let mut m = ObstacleMotion::new();
        m.update(&paper_at(0, uav, &obstacles));
        let mut moved = obstacles;
        moved[3] = Obstacle::new(50.0, 52.6, 1.5, 60.0);
        let p = paper_at(1, uav, &moved);
        m.update(&p);
        let v = assess(&p, &m, ActionMask::of_set(ActionSet::Paper));
        assert!(v.safe.is_empty(), "{v:?}");
        assert_eq!(v.least_bad, Some(Action::Down), "{v:?}");
    }
}
