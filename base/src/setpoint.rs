//! The setpoint a move becomes: one formula for the firmware that sends it
//! and the world's multicopter that flies it.
//!
//! A decision at `from` (the vehicle's position estimate, x east, y north,
//! z up, metres) for a move asks for the position one move away
//! ([`Action::target_from`]), which the caller pulls inside its envelope,
//! and for the velocity that covers that offset in one decision period
//! ([`Setpoint::toward`]): PX4's offboard position setpoint with a velocity
//! feed-forward. Without the feed-forward a position controller flies a
//! setpoint one 2 m move ahead at its gain times 2 m (about 1.9 m/s with
//! PX4's `MPC_XY_P`) and never reaches the speed the discrete world flies.
//! Both sides compute in `f32`, in this order, so that SITL and `eval` send
//! the vehicle the same numbers.

use crate::Action;

/// A position setpoint with its velocity feed-forward (world frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Setpoint {
    /// Where to be, metres.
    pub position_m: [f32; 3],
    /// How fast to be moving there, m/s (zero for a hold).
    pub velocity_m_s: [f32; 3],
}

impl Setpoint {
    /// Stay at `at`, stopped.
    pub fn hold(at: [f32; 3]) -> Setpoint {
        Setpoint {
            position_m: at,
            velocity_m_s: [0.0; 3],
        }
    }

    /// Go from `from` to `to` within one decision period of `tick_ms`.
    pub fn toward(from: [f32; 3], to: [f32; 3], tick_ms: u32) -> Setpoint {
        let per_s = 1000.0 / tick_ms.max(1) as f32;
        Setpoint {
            position_m: to,
            velocity_m_s: [
                (to[0] - from[0]) * per_s,
                (to[1] - from[1]) * per_s,
                (to[2] - from[2]) * per_s,
            ],
        }
    }
}

impl Action {
    /// The position this move asks for from `from`: `step_m` along its
    /// horizontal axis, `level_step_m` for a level change (no clamping).
    pub fn target_from(self, from: [f32; 3], step_m: f32, level_step_m: f32) -> [f32; 3] {
        let (dx, dy) = self.horizontal();
        let dz = self.level_delta() as f32 * level_step_m;
        [
            from[0] + f32::from(dx) * step_m,
            from[1] + f32::from(dy) * step_m,
            from[2] + dz,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_move_asks_for_one_step_covered_in_one_tick() {
        let from = [10.0, 20.0, 15.0];
        let to = Action::North.target_from(from, 2.0, 5.0);
        assert_eq!(to, [10.0, 22.0, 15.0]);
        assert_eq!(Action::Up.target_from(from, 2.0, 5.0), [10.0, 20.0, 20.0]);
        let sp = Setpoint::toward(from, to, 100);
        assert_eq!(sp.velocity_m_s, [0.0, 20.0, 0.0]);
        assert_eq!(Setpoint::hold(from).velocity_m_s, [0.0; 3]);
    }
}
