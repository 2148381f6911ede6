//! The camera as the target's sensor: `world::camera` draws the frame at
//! the vehicle's true pose, the runtime's int8 detector
//! ([`runtime::detector`]) finds the cars in it, and the road-map belief
//! picks which of them is the target. It takes the place of the
//! scenario's `[sensor]` through [`world::TargetSensor`], so every policy
//! flies on what the detector found: its misses, its false alarms and the
//! look-alike cars it cannot tell from the target (`[camera] traffic`).
//!
//! Association ([`runtime::belief::Belief::associate`]): the sensor keeps
//! its own belief of the target on the episode's road map, advanced each
//! tick, and takes the detection where the belief holds the most mass,
//! unless the target is likelier somewhere the camera cannot see than in
//! that detection, with [`CLUTTER_PER_FOOTPRINT`] other cars expected in
//! a footprint. The belief is then updated with the detection taken (or
//! with none), so that a car rejected as another is evidence that the
//! target is not there. An episode starts over the target, so the first
//! frame's car nearest the vehicle is it.
//!
//! Roads the runtime's map cannot hold ([`runtime::roadmap::RoadMap::load`]
//! refuses them) fall back to a gated nearest-car track
//! ([`runtime::detector::associate`]): the detection nearest where the
//! track predicts the target, within a gate that grows by the target's top
//! speed each tick unseen.
//!
//! The belief's settings are [`association`]'s, the frame is judged from
//! what the vehicle knows (its position estimate and the buildings near
//! it, [`perceive`]), and the association is [`Belief::take`]: the
//! firmware does exactly this with the frames the vehicle's camera sends
//! it over MAVLink (`tfdqn sitl run --sensor camera`). The policy keeps
//! its own belief ([`crate::EpisodeBelief`]), fed by what this sensor
//! reports, as the firmware keeps the flashed road map's.

use nalgebra::{Vector2, Vector3};
use runtime::belief::{Belief, BeliefConfig, Clutter};
use runtime::detector::{associate, Detection, Detections, Detector};
use runtime::roadmap::RoadMap;
use runtime::{Arena, Perception};
use world::camera::{Camera, Frame};
use world::{Scenario, TargetSensor, World};

use crate::{perceive, road_map_of};

/// The detector's false alarms a frame that the association expects
/// ([`Clutter`]); the look-alikes it expects are the scenario's traffic.
pub const FALSE_ALARMS_PER_FRAME: f32 = 0.01;

/// The chance the belief gives the detector of missing a car in view: its
/// misses come in runs (a car at the footprint's edge, a high altitude),
/// so a few frames without it must not rule the target out.
pub const MISS_PROBABILITY: f32 = 0.5;

/// Ticks unseen after which the fallback track is dropped and the nearest
/// car taken.
pub const TRACK_TIMEOUT_TICKS: u32 = 60;

/// The gate around the prediction when the target was seen last tick,
/// metres: a cell of the heat map and the detection's error, with room.
pub const GATE_BASE_M: f64 = 4.0;

/// The association's belief settings and clutter for `scenario` with
/// `look_alikes` cars that look like the target: the scenario's target
/// speeds, [`BeliefConfig::for_speeds`]' guesses but for
/// [`MISS_PROBABILITY`], seed 0 (a flight controller knows no episode
/// seed), and [`FALSE_ALARMS_PER_FRAME`]. `eval --sensor camera` and the
/// firmware SITL flashes for `sitl run --sensor camera` both take these.
pub fn association(scenario: &Scenario, look_alikes: u32) -> (BeliefConfig, Clutter) {
    let t = &scenario.target;
    let mut cfg = BeliefConfig::for_speeds(t.speed_min as f32, t.speed_max as f32);
    cfg.miss_probability = MISS_PROBABILITY;
    let clutter = Clutter {
        look_alikes: look_alikes as f32,
        false_alarms_per_frame: FALSE_ALARMS_PER_FRAME,
    };
    (cfg, clutter)
}

#[derive(Clone, Copy, Debug)]
struct Track {
    /// Where the target was last found, world frame, metres.
    at: Vector2<f64>,
    /// When.
    tick: u32,
    /// Its velocity, metres a tick.
    velocity: Vector2<f64>,
}

/// The episode's road map and the belief on it.
#[derive(Clone, Debug)]
struct RoadBelief {
    map: Vec<u8>,
    arena: Arena,
    belief: Belief,
    clutter: Clutter,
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
    /// `None` for roads the runtime's map cannot hold: then `track`.
    belief: Option<RoadBelief>,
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
            belief: None,
            track: None,
        }
    }

    /// Which of the detections is the target, by the belief (module docs),
    /// which then takes what was decided ([`Belief::take`], as the
    /// firmware does with the frames it receives).
    fn by_belief(b: &mut RoadBelief, p: &mut Perception, found: &Detections) -> Option<Detection> {
        let map = RoadMap::load(&b.map, &b.arena).ok()?;
        b.belief.take(&map, p, found, &b.clutter)
    }

    /// Which of the detections is the target, by the gated track (module
    /// docs), which then moves to it.
    fn by_track(&mut self, world: &World) -> Option<Detection> {
        let eye = world.uav_position();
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
        Some(d)
    }
}

impl TargetSensor for CameraSensor {
    fn reset(&mut self, world: &World, seed: u64) {
        let scenario = world.scenario();
        let mut spec = scenario.camera;
        if let Some(n) = self.traffic {
            spec.traffic = n;
        }
        self.camera = Some(Camera::new(spec, world, seed));
        self.last_tick = world.tick();
        self.track = None;
        // A family draws its roads per episode: the map is the episode's.
        let map = road_map_of(&scenario.roads);
        let arena = Arena::square(scenario.side_m as f32);
        let (cfg, clutter) = association(scenario, spec.traffic);
        let belief = RoadMap::load(&map, &arena)
            .ok()
            .map(|m| Belief::new(&m, cfg));
        self.belief = belief.map(|belief| RoadBelief {
            map,
            arena,
            belief,
            clutter,
        });
    }

    fn sense(&mut self, world: &World) -> Option<Vector3<f64>> {
        let camera = self.camera.as_mut()?;
        // The traffic drives once a tick (the world asks once a tick).
        while self.last_tick < world.tick() {
            camera.step(world);
            self.last_tick += 1;
        }
        camera.render(world, &mut self.frame);
        // What the vehicle knows: its position estimate, the altitude the
        // detector projects with, the buildings near it (the firmware's
        // perception of the same tick).
        let mut p = perceive(&world.sense());
        let footprint_m = 2.0 * p.vehicle.fov_half_width_m(p.uav_m[2]);
        let side = self.frame.side;
        self.detector
            .detect(
                &self.frame.pixels,
                side,
                footprint_m,
                &mut self.scratch,
                &mut self.found,
            )
            .ok()?;
        let d = match self.belief.as_mut() {
            Some(b) => CameraSensor::by_belief(b, &mut p, &self.found)?,
            None => self.by_track(world)?,
        };
        Some(Vector3::new(
            f64::from(d.east_m),
            f64::from(d.north_m),
            -f64::from(p.uav_m[2]),
        ))
    }

    fn clone_box(&self) -> Box<dyn TargetSensor> {
        Box::new(self.clone())
    }
}
