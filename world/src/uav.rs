//! The UAV: its discrete moves and height levels.

use nalgebra::Vector3;

/// One discrete move of the UAV, in the world frame (x east, y north, z up).
///
/// The discriminants are the network's output indices and are part of the
/// policy-blob contract: append new moves, never reorder.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Action {
    /// One horizontal step towards +y.
    North = 0,
    /// One horizontal step towards -y.
    South = 1,
    /// One horizontal step towards -x.
    West = 2,
    /// One horizontal step towards +x.
    East = 3,
    /// One height level up (a no-op at the top level).
    Up = 4,
    /// One height level down (a no-op at the bottom level).
    Down = 5,
    /// Stay in place (optional seventh action, off in the paper presets).
    Hold = 6,
}

impl Action {
    /// All actions in index order.
    pub const ALL: [Action; 7] = [
        Action::North,
        Action::South,
        Action::West,
        Action::East,
        Action::Up,
        Action::Down,
        Action::Hold,
    ];

    /// The paper's six actions.
    pub const PAPER: [Action; 6] = [
        Action::North,
        Action::South,
        Action::West,
        Action::East,
        Action::Up,
        Action::Down,
    ];

    /// The action with network output index `idx`, if there is one.
    pub fn from_index(idx: usize) -> Option<Action> {
        Action::ALL.get(idx).copied()
    }

    /// This action's network output index.
    pub fn index(self) -> usize {
        self as usize
    }

    /// Lower-case name, as used in logs and JSON.
    pub fn name(self) -> &'static str {
        match self {
            Action::North => "north",
            Action::South => "south",
            Action::West => "west",
            Action::East => "east",
            Action::Up => "up",
            Action::Down => "down",
            Action::Hold => "hold",
        }
    }

    /// Horizontal unit direction `(dx, dy)` of the move; zero for vertical moves and hold.
    pub fn horizontal(self) -> (f64, f64) {
        match self {
            Action::North => (0.0, 1.0),
            Action::South => (0.0, -1.0),
            Action::West => (-1.0, 0.0),
            Action::East => (1.0, 0.0),
            Action::Up | Action::Down | Action::Hold => (0.0, 0.0),
        }
    }

    /// Height-level change of the move: +1, -1 or 0.
    pub fn level_delta(self) -> i32 {
        match self {
            Action::Up => 1,
            Action::Down => -1,
            _ => 0,
        }
    }
}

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

    /// The actions this UAV offers, in index order.
    pub fn actions(&self) -> &'static [Action] {
        if self.hold_enabled {
            &Action::ALL
        } else {
            &Action::PAPER
        }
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
    fn action_indices_round_trip() {
        for (idx, a) in Action::ALL.iter().enumerate() {
            assert_eq!(a.index(), idx);
            assert_eq!(Action::from_index(idx), Some(*a));
        }
        assert_eq!(Action::from_index(7), None);
        assert_eq!(spec().n_actions(), 6);
    }
}
