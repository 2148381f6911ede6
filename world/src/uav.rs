//! The UAV: its discrete moves and height levels.

use nalgebra::Vector3;

pub use base::{Action, ActionSet};

/// The UAV's motion rules, from the scenario.
#[derive(Clone, Debug, PartialEq)]
pub struct UavSpec {
    /// Horizontal distance of one north/south/west/east move, metres.
    pub step_m: f64,
    /// Lowest height level, metres.
    pub h_min_m: f64,
    /// Highest height level, metres.
    pub h_max_m: f64,
    /// Number of height levels `n_h` (at least 2), evenly spaced from `h_min_m` to `h_max_m`.
    pub n_levels: u32,
    /// Whether the seventh action, `hold`, is available.
    pub hold_enabled: bool,
    /// How far outside the arena square the UAV may fly, metres.
    pub margin_m: f64,
}

impl UavSpec {
    /// Vertical distance between two adjacent height levels (`h_c`), metres.
    pub fn level_step_m(&self) -> f64 {
        (self.h_max_m - self.h_min_m) / f64::from(self.n_levels - 1)
    }

    /// Altitude of height level `level` (0 is the lowest), metres.
    pub fn altitude_m(&self, level: u32) -> f64 {
        self.h_min_m + self.level_step_m() * f64::from(level.min(self.n_levels - 1))
    }

    /// The nearest height level to `alt_m`.
    pub fn level_of(&self, alt_m: f64) -> u32 {
        let raw = ((alt_m - self.h_min_m) / self.level_step_m()).round();
        raw.clamp(0.0, f64::from(self.n_levels - 1)) as u32
    }

    /// The action set this UAV offers: the paper's six moves, plus `hold`
    /// where it is enabled.
    pub fn action_set(&self) -> ActionSet {
        ActionSet::for_vehicle(self.hold_enabled)
    }

    /// The actions this UAV offers, in index order.
    pub fn actions(&self) -> &'static [Action] {
        self.action_set().actions()
    }

    /// Number of actions this UAV offers.
    pub fn n_actions(&self) -> usize {
        self.actions().len()
    }
}

/// The UAV's state: a horizontal position and a height level.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Uav {
    /// Horizontal position, metres.
    pub x_m: f64,
    /// Horizontal position, metres.
    pub y_m: f64,
    /// Current height level.
    pub level: u32,
}

impl Uav {
    /// Position in the world frame (z is altitude).
    pub fn position(&self, spec: &UavSpec) -> Vector3<f64> {
        Vector3::new(self.x_m, self.y_m, spec.altitude_m(self.level))
    }

    /// The state after `action`, clamped to the arena plus margin (`side_m` is the arena side).
    ///
    /// Up at the top level and down at the bottom are no-ops, as is a
    /// horizontal move that would leave the allowed region.
    pub fn apply(&self, action: Action, spec: &UavSpec, side_m: f64) -> Uav {
        let (dx, dy) = action.horizontal();
        let (dx, dy) = (f64::from(dx), f64::from(dy));
        let lo = -spec.margin_m;
        let hi = side_m + spec.margin_m;
        let nx = self.x_m + dx * spec.step_m;
        let ny = self.y_m + dy * spec.step_m;
        let (x_m, y_m) = if (lo..=hi).contains(&nx) && (lo..=hi).contains(&ny) {
            (nx, ny)
        } else {
            (self.x_m, self.y_m)
        };
        let level = (self.level as i32 + action.level_delta()).clamp(0, spec.n_levels as i32 - 1);
        Uav {
            x_m,
            y_m,
            level: level as u32,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> UavSpec {
        UavSpec {
            step_m: 2.0,
            h_min_m: 5.0,
            h_max_m: 40.0,
            n_levels: 8,
            hold_enabled: false,
            margin_m: 3.0,
        }
    }

    #[test]
    fn levels_are_evenly_spaced() {
        let s = spec();
        assert_eq!(s.level_step_m(), 5.0);
        assert_eq!(s.altitude_m(0), 5.0);
        assert_eq!(s.altitude_m(7), 40.0);
        assert_eq!(s.level_of(21.0), 3);
        assert_eq!(s.level_of(-100.0), 0);
        assert_eq!(s.level_of(1e6), 7);
    }

    #[test]
    fn up_at_the_top_and_down_at_the_bottom_are_no_ops() {
        let s = spec();
        let top = Uav {
            x_m: 10.0,
            y_m: 10.0,
            level: 7,
        };
        assert_eq!(top.apply(Action::Up, &s, 100.0), top);
        let bottom = Uav { level: 0, ..top };
        assert_eq!(bottom.apply(Action::Down, &s, 100.0), bottom);
        assert_eq!(bottom.apply(Action::Up, &s, 100.0).level, 1);
    }

    #[test]
    fn the_uav_leaves_the_arena_only_within_the_margin() {
        let s = spec();
        let mut u = Uav {
            x_m: 1.0,
            y_m: 50.0,
            level: 2,
        };
        // 1 -> -1 -> -3 (the margin), then the move is refused.
        u = u.apply(Action::West, &s, 100.0);
        assert_eq!(u.x_m, -1.0);
        u = u.apply(Action::West, &s, 100.0);
        assert_eq!(u.x_m, -3.0);
        u = u.apply(Action::West, &s, 100.0);
        assert_eq!(u.x_m, -3.0);
        let v = Uav {
            x_m: 50.0,
            y_m: 102.0,
            level: 2,
        }
        .apply(Action::North, &s, 100.0);
        assert_eq!(v.y_m, 102.0, "104 would exceed 100 + 3");
        assert_eq!(
            Uav {
                x_m: 50.0,
                y_m: 50.0,
                level: 2
            }
            .apply(Action::Hold, &s, 100.0)
            .x_m,
            50.0
        );
    }

    #[test]
    fn the_action_set_follows_hold() {
        assert_eq!(spec().n_actions(), 6);
        let with_hold = UavSpec {
            hold_enabled: true,
            ..spec()
        };
        assert_eq!(with_hold.action_set(), ActionSet::WithHold);
        assert_eq!(with_hold.actions().last(), Some(&Action::Hold));
    }
}
