//! The action shield: masks moves that would hit a known obstacle, leave the
//! arena margin or leave the altitude band, so the best remaining one is flown.
//!
//! The network is trained to avoid these moves but is not proven to; the
//! shield is the cheap guarantee. It works on the same perception as the
//! encoder and judges the position after the move with the paper's
//! collision test `C` (horizontal distance `<= r` and `z <= h`).

use crate::action::{Action, ActionMask, ActionSet};
use crate::perception::Perception;

/// Slack on the altitude band, as a fraction of one level step, so float
/// rounding in level altitudes never masks a legal move.
const LEVEL_SLACK: f32 = 1e-3;

/// Why a move is unsafe (the first reason found).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Hazard {
    /// The position after the move is inside a known obstacle.
    Collision,
    /// The move leaves the arena plus its margin.
    OutOfArena,
    /// The move leaves the altitude band (up at the top, down at the bottom).
    OutOfAltitude,
}

/// Position after `action`, metres (no clamping: the shield wants to know
/// where the move would go).
pub fn next_position(p: &Perception, action: Action) -> [f32; 3] {
    let (dx, dy) = action.horizontal();
    let (dx, dy) = (f32::from(dx), f32::from(dy));
    let step = p.vehicle.step_m;
    [
        p.uav_m[0] + dx * step,
        p.uav_m[1] + dy * step,
        p.uav_m[2] + action.level_delta() as f32 * p.vehicle.level_step_m(),
    ]
}

/// Why `action` is unsafe under `p`, or `None` when it is safe.
///
/// A perception with non-finite numbers makes every comparison false, which
/// reads as "outside the arena": the shield then masks every horizontal move
/// and the caller falls back to the network's choice.
pub fn hazard(p: &Perception, action: Action) -> Option<Hazard> {
    let next = next_position(p, action);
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
    if p.obstacles.iter().any(|o| o.contains(next)) {
        return Some(Hazard::Collision);
    }
    None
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
mod tests {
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
}
