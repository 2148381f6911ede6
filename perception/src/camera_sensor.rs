//! The camera as the target's sensor: `world::camera` draws the frame at
//! the vehicle's true pose, the runtime's int8 detector
//! ([`runtime::detector`]) finds the cars in it, and a gated nearest-car
//! track picks which of them is the target. It takes the place of the
//! scenario's `[sensor]` through [`world::TargetSensor`], so every policy
//! flies on what the detector found: its misses, its false alarms and the
//! look-alike cars it cannot tell from the target (`[camera] traffic`).
//!
//! Association ([`runtime::detector::associate`]): the detection nearest
//! where the track predicts the target (its last place plus its velocity
//! times the ticks since), within a gate that grows by the target's top
//! speed each tick unseen; with no track (the episode's start, or
//! [`TRACK_TIMEOUT_TICKS`] unseen) the car nearest the vehicle. An episode
//! starts over the target, so the first frame's nearest car is it.

use nalgebra::{Vector2, Vector3};
use runtime::detector::{associate, Detections, Detector};
use world::camera::{Camera, Frame};
use world::{TargetSensor, World};

/// Ticks unseen after which the track is dropped and the nearest car taken.
pub const TRACK_TIMEOUT_TICKS: u32 = 60;

/// The gate around the prediction when the target was seen last tick,
/// metres: a cell of the heat map and the detection's error, with room.
pub const GATE_BASE_M: f64 = 4.0;

#[derive(Clone, Copy, Debug)]
struct Track {
    /// Where the target was last found, world frame, metres.
    at: Vector2<f64>,
    /// When.
    tick: u32,
    /// Its velocity, metres a tick.
    velocity: Vector2<f64>,
}

/// The camera and the detector as a [`TargetSensor`].
#[derive(Clone, Debug)]
pub struct CameraSensor {
    detector: Detector<'static>,
    traffic: Option<u32>,
    camera: Option<Camera>,
    frame: Frame,
    scratch: Vec<i8>,
    found: Detections,
    last_tick: u32,
    track: Option<Track>,
}

impl CameraSensor {
    /// The sensor of `detector`, with `traffic` look-alike cars on the
    /// roads (`None`: the scenario's `[camera] traffic`).
    pub fn new(detector: Detector<'static>, traffic: Option<u32>) -> CameraSensor {
        CameraSensor {
            scratch: vec![0; detector.scratch_len()],
            detector,
            traffic,
            camera: None,
            frame: Frame::default(),
            found: Detections::new(),
            last_tick: 0,
            track: None,
        }
    }
}

impl TargetSensor for CameraSensor {
    fn reset(&mut self, world: &World, seed: u64) {
        let mut spec = world.scenario().camera;
        if let Some(n) = self.traffic {
            spec.traffic = n;
        }
        self.camera = Some(Camera::new(spec, world, seed));
        self.last_tick = world.tick();
        self.track = None;
    }

    fn sense(&mut self, world: &World) -> Option<Vector3<f64>> {
        let camera = self.camera.as_mut()?;
        // The traffic drives once a tick (the world asks once a tick).
        while self.last_tick < world.tick() {
            camera.step(world);
            self.last_tick += 1;
        }
        camera.render(world, &mut self.frame);
        let eye = world.uav_position();
        let footprint_m = 2.0 * world.scenario().fov.half_width_m(eye.z);
        let side = self.frame.side;
        self.detector
            .detect(
                &self.frame.pixels,
                side,
                footprint_m as f32,
                &mut self.scratch,
                &mut self.found,
            )
            .ok()?;
        let tick = world.tick();
        let track = self
            .track
            .filter(|t| tick.saturating_sub(t.tick) <= TRACK_TIMEOUT_TICKS);
        let (expected, gate) = match track {
            Some(t) => {
                let age = f64::from(tick.saturating_sub(t.tick));
                let predicted = t.at + t.velocity * age - eye.xy();
                let reach = world.scenario().target.speed_max * age;
                (
                    [predicted.x as f32, predicted.y as f32],
                    GATE_BASE_M + reach,
                )
            }
            // No track: the car nearest the vehicle, wherever it is.
            None => ([0.0, 0.0], f64::INFINITY),
        };
        let d = associate(&self.found, Some(expected), gate as f32)?;
        let at = eye.xy() + Vector2::new(f64::from(d.east_m), f64::from(d.north_m));
        let velocity = match track {
            Some(t) if tick > t.tick => {
                let seen = (at - t.at) / f64::from(tick - t.tick);
                // Smoothed: one detection's error is a fraction of a move.
                (t.velocity + seen) / 2.0
            }
            _ => Vector2::zeros(),
        };
        self.track = Some(Track { at, tick, velocity });
        Some(Vector3::new(
            f64::from(d.east_m),
            f64::from(d.north_m),
            -eye.z,
        ))
    }

    fn clone_box(&self) -> Box<dyn TargetSensor> {
        Box::new(self.clone())
    }
}
