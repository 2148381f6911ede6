//! Memory of the target between detections: where it was last seen, how long
//! ago (`t_nv`), and how fast it was moving.
//!
//! The paper's policy sees only the vehicle's own position; a vehicle that
//! loses the target needs to remember where it went. The tracker is that
//! memory, kept outside the network so that the trainer, the evaluator and
//! the firmware all update it the same way.

use crate::perception::Perception;

/// Weight of the newest velocity sample in the running estimate.
///
/// One half follows a turning target within two detections while halving the
/// jitter of detection noise.
pub const VELOCITY_SMOOTHING: f32 = 0.5;

/// The last detection, in the world frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sighting {
    /// Target ground position `(x, y)`, metres.
    pub pos_m: [f32; 2],
    /// Tick it was seen at.
    pub tick: u32,
}

/// Target memory. Call [`Tracker::update`] once per tick, before [`crate::encode`].
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Tracker {
    last: Option<Sighting>,
    velocity_m_per_tick: Option<[f32; 2]>,
    visible: bool,
}

impl Tracker {
    /// A tracker that has seen nothing.
    pub const fn new() -> Tracker {
        Tracker {
            last: None,
            velocity_m_per_tick: None,
            visible: false,
        }
    }

    /// Forgets everything (start of an episode).
    pub fn reset(&mut self) {
        *self = Tracker::new();
    }

    /// Takes this tick's perception into memory.
    ///
    /// A detection with any non-finite coordinate, or taken from a
    /// non-finite own position, is ignored: it would poison the memory for
    /// the rest of the episode.
    pub fn update(&mut self, p: &Perception) {
        self.visible = false;
        let Some(rel) = p.target_from_uav_m else {
            return;
        };
        let pos_m = [p.uav_m[0] + rel[0], p.uav_m[1] + rel[1]];
        if !(pos_m[0].is_finite() && pos_m[1].is_finite()) {
            return;
        }
        if let Some(last) = self.last {
            if p.tick > last.tick {
                let dt = (p.tick - last.tick) as f32;
                let sample = [
                    (pos_m[0] - last.pos_m[0]) / dt,
                    (pos_m[1] - last.pos_m[1]) / dt,
                ];
                self.velocity_m_per_tick = Some(match self.velocity_m_per_tick {
                    Some(v) => [
                        v[0] + VELOCITY_SMOOTHING * (sample[0] - v[0]),
                        v[1] + VELOCITY_SMOOTHING * (sample[1] - v[1]),
                    ],
                    None => sample,
                });
            }
        }
        self.last = Some(Sighting {
            pos_m,
            tick: p.tick,
        });
        self.visible = true;
    }

    /// The last detection, if the target was ever seen since the last reset.
    pub fn last_seen(&self) -> Option<Sighting> {
        self.last
    }

    /// Whether the last update carried a detection.
    pub fn visible(&self) -> bool {
        self.visible
    }

    /// Ticks since the target was last seen at `now` (`t_nv`, 0 when it is
    /// seen now); `None` when it was never seen.
    pub fn t_nv(&self, now: u32) -> Option<u32> {
        self.last.map(|s| now.saturating_sub(s.tick))
    }

    /// Target velocity estimate, metres per tick; zero until two detections.
    pub fn velocity_m_per_tick(&self) -> [f32; 2] {
        self.velocity_m_per_tick.unwrap_or([0.0, 0.0])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::{Arena, VehicleSpec};

    fn at(tick: u32, uav: [f32; 3], target: Option<[f32; 3]>) -> Perception {
        let spec = VehicleSpec {
            step_m: 1.0,
            h_min_m: 10.0,
            h_max_m: 60.0,
            n_levels: 11,
            fov_half_angle_rad: 0.5,
            margin_m: 0.0,
            hold_enabled: false,
        };
        let mut p = Perception::new(tick, uav, Arena::square(100.0), spec);
        p.target_from_uav_m = target;
        p
    }

    #[test]
    fn staleness_and_velocity() {
        let mut t = Tracker::new();
        t.update(&at(0, [10.0, 10.0, 20.0], None));
        assert_eq!(t.t_nv(0), None);
        assert_eq!(t.velocity_m_per_tick(), [0.0, 0.0]);

        t.update(&at(1, [10.0, 10.0, 20.0], Some([2.0, 0.0, -20.0])));
        assert!(t.visible());
        assert_eq!(t.last_seen().unwrap().pos_m, [12.0, 10.0]);
        assert_eq!(t.t_nv(1), Some(0));
        // One detection gives no velocity yet.
        assert_eq!(t.velocity_m_per_tick(), [0.0, 0.0]);

        // The UAV moved one step east, the target two cells north in two ticks.
        t.update(&at(3, [11.0, 10.0, 20.0], Some([1.0, 2.0, -20.0])));
        assert_eq!(t.velocity_m_per_tick(), [0.0, 1.0]);

        // Second sample (1, 0) per tick is averaged in with weight 1/2.
        t.update(&at(4, [11.0, 10.0, 20.0], Some([2.0, 2.0, -20.0])));
        assert_eq!(t.velocity_m_per_tick(), [0.5, 0.5]);

        t.update(&at(9, [11.0, 10.0, 20.0], None));
        assert!(!t.visible());
        assert_eq!(t.t_nv(9), Some(5));

        t.reset();
        assert_eq!(t, Tracker::new());
    }

    #[test]
    fn non_finite_detections_are_ignored() {
        let mut t = Tracker::new();
        t.update(&at(0, [10.0, 10.0, 20.0], Some([f32::NAN, 0.0, 0.0])));
        assert_eq!(t.last_seen(), None);
        t.update(&at(1, [f32::INFINITY, 10.0, 20.0], Some([1.0, 0.0, 0.0])));
        assert_eq!(t.last_seen(), None);
        assert!(!t.visible());
    }
}
