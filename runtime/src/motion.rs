//! How the known obstacles move, from one tick to the next.
//!
//! A perception lists the obstacles the vehicle knows now, with no identity
//! that lasts (the SITL fence is renumbered whenever a building moves). Each
//! tick [`ObstacleMotion::update`] matches every obstacle to the nearest one
//! of the previous perception with the same footprint radius and height,
//! within the distance the fastest plausible building covers in the ticks
//! between, and takes the difference as its velocity. An obstacle with no
//! match (seen for the first time, or after a gap of more than
//! [`MAX_GAP_TICKS`]) has no velocity yet and counts as static for that tick.
//!
//! The shield predicts with these velocities (`crate::shield`). No clock is
//! read: the ticks come from the perceptions.

use crate::limits::MAX_OBSTACLES;
use crate::perception::{Obstacle, Perception};

/// Fastest an obstacle is expected to move, metres per tick: the world's
/// bound on moving buildings (`world::scenario::MAX_BUILDING_SPEED`, a
/// quarter of the paper's 2 m move). Estimates are clamped to it, and
/// matches are only sought within it.
pub const MAX_OBSTACLE_SPEED_M: f32 = 0.5;

/// A match may lie this much beyond the speed bound: the SITL fence rounds
/// centres to 0.1 mm, and f32 positions of a 10 km arena carry about 1 mm.
const MATCH_SLACK_M: f32 = 0.01;

/// Footprint radius and height of one obstacle agree to this between ticks.
const SHAPE_TOLERANCE_M: f32 = 0.01;

/// Ticks between two perceptions over which a velocity is still estimated.
pub const MAX_GAP_TICKS: u32 = 4;

/// The obstacles of the previous perception, and each current obstacle's
/// velocity.
#[derive(Clone, Debug)]
pub struct ObstacleMotion {
    previous: heapless::Vec<Obstacle, MAX_OBSTACLES>,
    previous_tick: Option<u32>,
    velocity_m: [[f32; 2]; MAX_OBSTACLES],
}

impl Default for ObstacleMotion {
    fn default() -> Self {
        ObstacleMotion::new()
    }
}

impl ObstacleMotion {
    /// Nothing seen yet.
    pub const fn new() -> ObstacleMotion {
        ObstacleMotion {
            previous: heapless::Vec::new(),
            previous_tick: None,
            velocity_m: [[0.0; 2]; MAX_OBSTACLES],
        }
    }

    /// Forgets everything (a new episode).
    pub fn reset(&mut self) {
        *self = ObstacleMotion::new();
    }

    /// Matches the obstacles of `p` with the previous perception's and
    /// estimates their velocities; then remembers `p`'s.
    pub fn update(&mut self, p: &Perception) {
        let gap = self
            .previous_tick
            .map(|t| p.tick.wrapping_sub(t))
            .filter(|g| (1..=MAX_GAP_TICKS).contains(g));
        self.velocity_m = [[0.0; 2]; MAX_OBSTACLES];
        if let Some(gap) = gap {
            let dt = gap as f32;
            let reach = MAX_OBSTACLE_SPEED_M * dt + MATCH_SLACK_M;
            for (v, o) in self.velocity_m.iter_mut().zip(&p.obstacles) {
                let nearest = self
                    .previous
                    .iter()
                    .filter(|q| same_shape(o, q))
                    .map(|q| {
                        let d = [o.center_m[0] - q.center_m[0], o.center_m[1] - q.center_m[1]];
                        (d, d[0] * d[0] + d[1] * d[1])
                    })
                    .filter(|(_, d2)| *d2 <= reach * reach)
                    .min_by(|a, b| a.1.total_cmp(&b.1));
                if let Some((d, _)) = nearest {
                    *v = clamp_speed([d[0] / dt, d[1] / dt]);
                }
            }
        }
        self.previous.clear();
        for o in &p.obstacles {
            // Cannot fail: both hold MAX_OBSTACLES.
            let _ = self.previous.push(*o);
        }
        self.previous_tick = Some(p.tick);
    }

    /// The velocity of obstacle `i` of the last perception, metres per tick
    /// (zero when it has none yet, or `i` is out of range).
    pub fn velocity(&self, i: usize) -> [f32; 2] {
        self.velocity_m.get(i).copied().unwrap_or([0.0; 2])
    }

    /// Whether obstacle `i` of the last perception is known to move.
    pub fn is_moving(&self, i: usize) -> bool {
        self.velocity(i) != [0.0; 2]
    }
}

fn same_shape(a: &Obstacle, b: &Obstacle) -> bool {
    (a.radius_m - b.radius_m).abs() <= SHAPE_TOLERANCE_M
        && (a.height_m - b.height_m).abs() <= SHAPE_TOLERANCE_M
}

fn clamp_speed(v: [f32; 2]) -> [f32; 2] {
    let speed = libm::sqrtf(v[0] * v[0] + v[1] * v[1]);
    if !speed.is_finite() {
        [0.0; 2]
    } else if speed > MAX_OBSTACLE_SPEED_M {
        let k = MAX_OBSTACLE_SPEED_M / speed;
        [v[0] * k, v[1] * k]
    } else {
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::{Arena, VehicleSpec};

    fn at(tick: u32, obstacles: &[Obstacle]) -> Perception {
        let spec = VehicleSpec {
            step_m: 2.0,
            h_min_m: 5.0,
            h_max_m: 40.0,
            n_levels: 8,
            fov_half_angle_rad: 0.5,
            margin_m: 0.0,
            hold_enabled: false,
        };
        let mut p = Perception::new(tick, [50.0, 50.0, 20.0], Arena::square(100.0), spec);
        for o in obstacles {
            p.push_obstacle(*o).unwrap();
        }
        p
    }

    #[test]
    fn velocities_follow_the_nearest_match_of_the_same_shape() {
        let mut m = ObstacleMotion::new();
        let still = Obstacle::new(10.0, 10.0, 5.0, 30.0);
        let mover = |x: f32| Obstacle::new(x, 60.0, 4.0, 45.0);
        m.update(&at(0, &[still, mover(20.0)]));
        assert_eq!(m.velocity(1), [0.0, 0.0], "nothing to compare with yet");
        // Listed in another order, as a renumbered fence would be.
        m.update(&at(1, &[mover(20.2), still]));
        let v = m.velocity(0);
        assert!((v[0] - 0.2).abs() < 1e-5 && v[1] == 0.0, "{v:?}");
        assert!(!m.is_moving(1));
        // Two ticks apart: the velocity is per tick.
        m.update(&at(3, &[mover(20.6), still]));
        assert!((m.velocity(0)[0] - 0.2).abs() < 1e-5);
    }

    #[test]
    fn jumps_gaps_and_broken_values_give_no_velocity() {
        let mut m = ObstacleMotion::new();
        let o = Obstacle::new(20.0, 20.0, 4.0, 30.0);
        m.update(&at(0, &[o]));
        // Further than the fastest building moves: another building.
        m.update(&at(1, &[Obstacle::new(21.0, 20.0, 4.0, 30.0)]));
        assert!(!m.is_moving(0));
        // A gap longer than MAX_GAP_TICKS.
        m.update(&at(
            1 + MAX_GAP_TICKS + 1,
            &[Obstacle::new(21.1, 20.0, 4.0, 30.0)],
        ));
        assert!(!m.is_moving(0));
        m.update(&at(10, &[Obstacle::new(f32::NAN, 20.0, 4.0, 30.0)]));
        assert!(!m.is_moving(0));
        m.reset();
        m.update(&at(11, &[o]));
        assert!(!m.is_moving(0));
    }
}
