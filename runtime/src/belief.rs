//! Where the target can be: a particle filter on the road map
//! ([`crate::roadmap`]), updated every tick with what the camera saw and
//! what it did not see.
//!
//! The target drives the roads, so each particle is a place on a road, a
//! direction and a speed. Each tick:
//!
//! 1. **Predict.** Each particle drives on at its speed; now and then
//!    ([`BeliefConfig::change_probability`]) it draws a new speed, a stop
//!    with [`BeliefConfig::stop_probability`], else uniform in the speed
//!    range; at a junction it takes a road other than the one it came by,
//!    uniformly, and turns back only at a dead end. This is the world's
//!    target model (`world::target`), with the speed range from the blob's
//!    envelope and the rest from [`BeliefConfig`].
//! 2. **Weigh.** A detection weighs each particle by a Gaussian of its
//!    distance to the detection ([`BeliefConfig::detection_sigma_m`]). No
//!    detection is information too: a particle the camera would have seen
//!    (inside the footprint's inscribed disk, with a line of sight past every
//!    known building, not under a roof) is weighed by
//!    [`BeliefConfig::miss_probability`].
//! 3. **Resample** (systematic, one draw) when the weights have
//!    concentrated: fewer than half the particles carry the mass.
//!
//! When no particle fits what was seen (a detection far from all of them,
//! or every particle in view while nothing was seen), the model was wrong
//! for this target: the particles start again, around the detection or
//! spread over the whole map. Before the first detection they are spread
//! over the map, by road length.
//!
//! `no_std`, no allocator, no clock: the particles live in fixed arrays of
//! [`MAX_PARTICLES`], and the draws come from a seeded generator, so one
//! seed gives the same belief bit for bit on any machine. Worst case per
//! tick: each particle crosses at most [`MAX_JUNCTIONS_PER_TICK`] junctions
//! and is tested against each of [`crate::MAX_OBSTACLES`] buildings.

use base::rng::SplitMix64;

use crate::detector::{Detection, Detections};
use crate::format::Envelope;
use crate::limits::{MAX_DETECTIONS, MAX_PARTICLES};
use crate::observation::BeliefSummary;
use crate::perception::{Obstacle, Perception};
use crate::roadmap::RoadMap;

/// Most junctions one particle crosses in a tick; a road shorter than a
/// tick's drive is rare, and the loop stays bounded.
pub const MAX_JUNCTIONS_PER_TICK: usize = 8;

/// Places [`Belief::search_goal`] weighs, at most.
pub const SEARCH_CANDIDATES: usize = 32;

/// One particle in this many is placed afresh at each detection.
const FRESH_PER_DETECTION: usize = 16;

/// Chance that a resampled copy draws a new speed: copies of one particle
/// would otherwise share its speed until their next change.
const RESAMPLE_SPEED_REDRAW: f32 = 0.25;

/// Most roads near a detection that new particles are placed on.
const MAX_NEAR_ROADS: usize = 32;

/// Most ticks one update predicts over (a gap in the perceptions); a longer
/// gap is flown as this many.
pub const MAX_PREDICT_TICKS: u32 = 8;

/// Buildings are taken this much wider and taller when judging whether the
/// camera would have seen a particle, metres: a particle near a wall or a
/// roof's edge is kept rather than wrongly ruled out.
pub const SIGHT_MARGIN_M: f32 = 0.5;

/// How the filter models the target and the camera.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BeliefConfig {
    /// Particles flown (at most [`MAX_PARTICLES`]).
    pub particles: usize,
    /// Slowest cruising speed, metres per tick.
    pub speed_min_m: f32,
    /// Fastest cruising speed, metres per tick.
    pub speed_max_m: f32,
    /// Chance per tick that a particle draws a new speed.
    pub change_probability: f32,
    /// Chance that a new speed is a stop.
    pub stop_probability: f32,
    /// Standard deviation of a detection's error, metres (sensor noise
    /// and the particles' own spacing).
    pub detection_sigma_m: f32,
    /// Chance the camera misses a target it sees.
    pub miss_probability: f32,
    /// The generator's seed.
    pub seed: u64,
}

impl BeliefConfig {
    /// A target cruising between `speed_min_m` and `speed_max_m` per tick.
    /// That range is what a vehicle knows (the blob's envelope); the rest
    /// are guesses, not any scenario's values (each scenario sets its own
    /// hold ticks and stop probability, docs/scenarios.md, `[target]`): a
    /// new speed one tick in twenty, one new speed in ten a stop, a
    /// detection within 2 m, a miss one time in twenty.
    pub fn for_speeds(speed_min_m: f32, speed_max_m: f32) -> BeliefConfig {
        BeliefConfig {
            particles: MAX_PARTICLES,
            speed_min_m,
            speed_max_m,
            change_probability: 0.05,
            stop_probability: 0.1,
            detection_sigma_m: 2.0,
            miss_probability: 0.05,
            seed: 0,
        }
    }

    /// [`BeliefConfig::for_speeds`] with the target speeds a blob was
    /// trained for (`envelope.target_speed`), or the paper's 0.5-1.5 m per
    /// tick for an envelope that records none; seed 0. The host's
    /// belief-guided sweep and the firmware's both start here, so SITL
    /// flies what `eval --belief-sweep` does, bit for bit.
    pub fn for_envelope(envelope: &Envelope) -> BeliefConfig {
        let [lo, hi] = envelope.target_speed;
        if hi > 0.0 && hi >= lo {
            BeliefConfig::for_speeds(lo, hi)
        } else {
            BeliefConfig::for_speeds(0.5, 1.5)
        }
    }
}

/// What else the camera reports as a car, for [`Belief::associate`].
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Clutter {
    /// Cars that look like the target on the map's roads.
    pub look_alikes: f32,
    /// The detector's false alarms in a frame.
    pub false_alarms_per_frame: f32,
}

impl Clutter {
    /// The expected clutter at a detection on a road, in the units of
    /// [`Belief::associate`]'s masses: its density times a detection's
    /// Gaussian (`2 pi sigma^2` of ground, `sigma` the detection's error).
    /// Look-alikes spread evenly along the map's roads, `sigma` across
    /// them (a density of `n / (L sqrt(2 pi) sigma)` a square metre, `L`
    /// the roads' length); false alarms evenly over the footprint's
    /// square.
    pub fn odds(&self, map: &RoadMap<'_>, p: &Perception, sigma_m: f32) -> f32 {
        let gaussian = 2.0 * core::f32::consts::PI * sigma_m * sigma_m;
        let roads: f32 = (0..map.n_edges()).map(|e| map.edge_length(e)).sum();
        let on_roads = if roads > 0.0 {
            self.look_alikes * gaussian
                / (roads * libm::sqrtf(2.0 * core::f32::consts::PI) * sigma_m.max(1e-3))
        } else {
            0.0
        };
        let fov = p.vehicle.fov_half_width_m(p.uav_m[2]).max(1.0);
        on_roads + self.false_alarms_per_frame * gaussian / (4.0 * fov * fov)
    }
}

/// One hypothesis: a place on a road, heading one way, at a speed.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Particle {
    /// The road.
    pub edge: u16,
    /// Heading from the road's end `b` to `a` (else from `a` to `b`).
    pub reversed: bool,
    /// Distance from the end it left, metres.
    pub along_m: f32,
    /// Speed, metres per tick.
    pub speed_m: f32,
}

/// The belief: particles with weights. It holds no map: each call that
/// needs one takes it, so the map can stay in flash (or, on the host, in
/// whatever owns it) while the belief lives elsewhere.
#[derive(Clone, Debug)]
pub struct Belief {
    cfg: BeliefConfig,
    rng: SplitMix64,
    particles: [Particle; MAX_PARTICLES],
    weights: [f32; MAX_PARTICLES],
    n: usize,
    last_tick: Option<u32>,
    /// A detection has been seen since the last reset.
    anchored: bool,
}

impl Belief {
    /// A belief on `map`, spread over it.
    pub fn new(map: &RoadMap<'_>, cfg: BeliefConfig) -> Belief {
        let mut b = Belief::unplaced(cfg);
        b.reset(map);
        b
    }

    /// Storage for a belief set up by `cfg`, with no particle placed yet:
    /// [`Belief::reset`] places them on a map before anything else is
    /// called. The firmware keeps one from boot, so that a new flight
    /// spreads the particles in place instead of building a second belief
    /// on a flight controller's stack.
    pub fn unplaced(cfg: BeliefConfig) -> Belief {
        Belief {
            cfg,
            rng: SplitMix64::new(cfg.seed),
            particles: [Particle::default(); MAX_PARTICLES],
            weights: [0.0; MAX_PARTICLES],
            n: cfg.particles.clamp(1, MAX_PARTICLES),
            last_tick: None,
            anchored: false,
        }
    }

    /// Forgets everything (a new episode on `map`) and starts the generator
    /// again: the belief [`Belief::new`] gives, made in place.
    pub fn reset(&mut self, map: &RoadMap<'_>) {
        self.rng = SplitMix64::new(self.cfg.seed);
        self.n = self.cfg.particles.clamp(1, MAX_PARTICLES);
        self.last_tick = None;
        self.anchored = false;
        self.spread(map);
    }

    /// The particles.
    pub fn particles(&self) -> &[Particle] {
        &self.particles[..self.n]
    }

    /// Their weights, summing to 1.
    pub fn weights(&self) -> &[f32] {
        &self.weights[..self.n]
    }

    /// Where particle `p` is on the ground, metres.
    pub fn position(&self, map: &RoadMap<'_>, p: &Particle) -> [f32; 2] {
        let [a, b] = self.ends(map, p);
        let (pa, pb) = (map.node(a), map.node(b));
        let len = map.edge_length(usize::from(p.edge));
        let s = if len > 0.0 { p.along_m / len } else { 0.0 };
        [pa[0] + s * (pb[0] - pa[0]), pa[1] + s * (pb[1] - pa[1])]
    }

    /// The weighted mean position, metres.
    pub fn mean(&self, map: &RoadMap<'_>) -> [f32; 2] {
        let mut places = [[0.0; 2]; MAX_PARTICLES];
        weighted_mean(self.places_into(map, &mut places), self.weights())
    }

    /// The weighted root-mean-square distance from the mean, metres.
    pub fn spread_m(&self, map: &RoadMap<'_>) -> f32 {
        let mut places = [[0.0; 2]; MAX_PARTICLES];
        weighted_spread(self.places_into(map, &mut places), self.weights())
    }

    /// The distance from `at` to the nearest particle, metres.
    pub fn nearest_m(&self, map: &RoadMap<'_>, at: [f32; 2]) -> f32 {
        self.particles()
            .iter()
            .map(|p| {
                let q = self.position(map, p);
                libm::hypotf(q[0] - at[0], q[1] - at[1])
            })
            .fold(f32::INFINITY, f32::min)
    }

    /// Where to search for the target from `p`'s position: the place whose
    /// top-level footprint would hold the most probability mass, counting
    /// a place's mass less the farther it is (halved at four footprints
    /// away: the target drives on while the vehicle flies there). The
    /// places tried are [`SEARCH_CANDIDATES`] particles, evenly through
    /// the list. `None` before the first sighting: a belief spread over
    /// the whole map says nothing a search grid does not.
    pub fn search_goal(&self, map: &RoadMap<'_>, p: &Perception) -> Option<[f32; 2]> {
        if !self.anchored {
            return None;
        }
        let mut places = [[0.0; 2]; MAX_PARTICLES];
        self.goal_among(self.places_into(map, &mut places), p)
    }

    /// Every particle's place, written into `out` (the caller's, so that
    /// no copy of its 4 KiB is returned on a flight controller's stack)
    /// once for what reads them all: the first [`Belief::particles`]
    /// slots.
    fn places_into<'o>(
        &self,
        map: &RoadMap<'_>,
        out: &'o mut [[f32; 2]; MAX_PARTICLES],
    ) -> &'o [[f32; 2]] {
        for (place, p) in out.iter_mut().zip(self.particles()) {
            *place = self.position(map, p);
        }
        &out[..self.n]
    }

    /// [`Belief::search_goal`] of an anchored belief whose particles lie
    /// at `places`.
    fn goal_among(&self, places: &[[f32; 2]], p: &Perception) -> Option<[f32; 2]> {
        let radius = p.vehicle.fov_half_width_m(p.vehicle.h_max_m).max(1.0);
        let here = [p.uav_m[0], p.uav_m[1]];
        let every = (self.n / SEARCH_CANDIDATES).max(1);
        let mut best: Option<([f32; 2], f32)> = None;
        for &at in places.iter().step_by(every) {
            let mass: f32 = places
                .iter()
                .zip(self.weights())
                .filter(|(q, _)| (q[0] - at[0]).abs() <= radius && (q[1] - at[1]).abs() <= radius)
                .map(|(_, w)| *w)
                .sum();
            let away = libm::hypotf(at[0] - here[0], at[1] - here[1]);
            let score = mass / (1.0 + away / (4.0 * radius));
            if best.is_none_or(|(_, s)| score > s) {
                best = Some((at, score));
            }
        }
        best.map(|(at, _)| at)
    }

    /// What contract v2 encodes of the belief from `p`'s position
    /// ([`crate::observation`]): the mass inside the footprint (per axis
    /// within its half-width), the search goal and the spread
    /// ([`Belief::search_goal`] and [`Belief::spread_m`], from one pass
    /// over the particles' places).
    pub fn summary(&self, map: &RoadMap<'_>, p: &Perception) -> BeliefSummary {
        let mut all = [[0.0; 2]; MAX_PARTICLES];
        let places = self.places_into(map, &mut all);
        let fov = p.vehicle.fov_half_width_m(p.uav_m[2]);
        let mass_in_view = places
            .iter()
            .zip(self.weights())
            .filter(|(q, _)| (q[0] - p.uav_m[0]).abs() <= fov && (q[1] - p.uav_m[1]).abs() <= fov)
            .map(|(_, w)| *w)
            .sum();
        BeliefSummary {
            mass_in_view,
            goal_m: self.anchored.then(|| self.goal_among(places, p)).flatten(),
            spread_m: weighted_spread(places, self.weights()),
        }
    }

    /// One tick: predict from the last perception's tick to `p`'s, then
    /// weigh by what `p` says the camera saw (module docs).
    pub fn update(&mut self, map: &RoadMap<'_>, p: &Perception) {
        self.advance(map, p.tick);
        match p.target_from_uav_m {
            Some(rel) => self.detected(map, [p.uav_m[0] + rel[0], p.uav_m[1] + rel[1]]),
            None => self.not_seen(map, p),
        }
    }

    /// The prediction half of [`Belief::update`]: drives the particles on
    /// from the last perception's tick to `tick` (at most
    /// [`MAX_PREDICT_TICKS`]), so that [`Belief::associate`] weighs
    /// detections against where the target can be now. An update at
    /// `tick` after this predicts nothing more.
    pub fn advance(&mut self, map: &RoadMap<'_>, tick: u32) {
        let ticks = self
            .last_tick
            .map_or(0, |t| tick.saturating_sub(t).min(MAX_PREDICT_TICKS));
        self.last_tick = Some(tick);
        for _ in 0..ticks {
            self.predict(map);
        }
    }

    /// Whether a detection has placed the particles since the last reset
    /// (or since everywhere they could be was seen empty).
    pub fn anchored(&self) -> bool {
        self.anchored
    }

    /// Which of `places` (detections on the ground, metres) is the target,
    /// by the belief advanced to `p`'s tick ([`Belief::advance`]); `None`
    /// when none of them is likelier the target than another car.
    ///
    /// Each place is weighed by the belief's mass near it: each particle's
    /// weight times a Gaussian of its distance
    /// ([`BeliefConfig::detection_sigma_m`]), 1 on the particle. "None of
    /// them" is weighed by the mass the camera could not have seen from
    /// `p` (outside the footprint's inscribed disk or hidden by a
    /// building, as [`Belief::update`] judges it) plus the mass it could
    /// have, times [`BeliefConfig::miss_probability`]. The likeliest place
    /// wins over "none" when its mass is more than that times the odds of
    /// `clutter` there (probabilistic data association's odds, decided for
    /// the likeliest place; [`Clutter::odds`]).
    ///
    /// Before the first detection (not [`Belief::anchored`]) the belief
    /// says nothing: the place nearest the camera wins, as the target
    /// starts below the vehicle.
    pub fn associate(
        &self,
        map: &RoadMap<'_>,
        p: &Perception,
        places: &[[f32; 2]],
        clutter: &Clutter,
    ) -> Option<usize> {
        let nearest_camera = |a: &[f32; 2]| libm::hypotf(a[0] - p.uav_m[0], a[1] - p.uav_m[1]);
        if !self.anchored {
            return (0..places.len()).min_by(|&a, &b| {
                nearest_camera(&places[a]).total_cmp(&nearest_camera(&places[b]))
            });
        }
        let mut all = [[0.0; 2]; MAX_PARTICLES];
        let here = self.places_into(map, &mut all);
        let s2 = (2.0 * self.cfg.detection_sigma_m * self.cfg.detection_sigma_m).max(1e-6);
        let mass_near = |at: &[f32; 2]| -> f32 {
            here.iter()
                .zip(self.weights())
                .map(|(q, w)| {
                    let d2 = (q[0] - at[0]) * (q[0] - at[0]) + (q[1] - at[1]) * (q[1] - at[1]);
                    w * libm::expf(-d2 / s2)
                })
                .sum()
        };
        let (best, mass) = places
            .iter()
            .enumerate()
            .map(|(i, at)| (i, mass_near(at)))
            .max_by(|a, b| a.1.total_cmp(&b.1))?;
        let radius = p.vehicle.fov_half_width_m(p.uav_m[2]);
        let unseen: f32 = here
            .iter()
            .zip(self.weights())
            .map(|(q, w)| {
                if would_see(p, radius, *q) {
                    w * self.cfg.miss_probability
                } else {
                    *w
                }
            })
            .sum();
        let odds = clutter.odds(map, p, self.cfg.detection_sigma_m);
        (mass > odds * unseen).then_some(best)
    }

    /// One camera frame's cars, `found` (offsets from the camera at
    /// `p.uav_m`): the one [`Belief::associate`] takes for the target,
    /// after [`Belief::advance`] to `p`'s tick. `p.target_from_uav_m`
    /// becomes it (at the camera's depth) or `None`, and the belief is
    /// updated with that: a car turned down as another one is evidence
    /// that the target is not there. The camera's association on the host
    /// (`perception::CameraSensor`) and on the firmware is this call.
    pub fn take(
        &mut self,
        map: &RoadMap<'_>,
        p: &mut Perception,
        found: &Detections,
        clutter: &Clutter,
    ) -> Option<Detection> {
        let places: heapless::Vec<[f32; 2], MAX_DETECTIONS> = found
            .iter()
            .map(|d| [p.uav_m[0] + d.east_m, p.uav_m[1] + d.north_m])
            .collect();
        self.advance(map, p.tick);
        let taken = self
            .associate(map, p, &places, clutter)
            .and_then(|i| found.get(i).copied());
        p.target_from_uav_m = taken.map(|d| [d.east_m, d.north_m, -p.uav_m[2]]);
        self.update(map, p);
        taken
    }

    /// The junctions particle `p` left and drives to.
    fn ends(&self, map: &RoadMap<'_>, p: &Particle) -> [usize; 2] {
        let [a, b] = map.edge(usize::from(p.edge));
        if p.reversed {
            [b, a]
        } else {
            [a, b]
        }
    }

    fn uniform(&mut self) -> f32 {
        self.rng.next_f32()
    }

    fn draw_speed(&mut self) -> f32 {
        if self.uniform() < self.cfg.stop_probability {
            0.0
        } else {
            let (lo, hi) = (self.cfg.speed_min_m, self.cfg.speed_max_m);
            lo + (hi - lo) * self.uniform()
        }
    }

    /// Every particle anywhere on the map, equally weighted: evenly by
    /// road length from one random offset (stratified, one pass over the
    /// roads), each heading either way at a drawn speed.
    fn spread(&mut self, map: &RoadMap<'_>) {
        let total: f32 = (0..map.n_edges()).map(|e| map.edge_length(e)).sum();
        let step = total / self.n as f32;
        let mut at = self.uniform() * step;
        let (mut edge, mut start) = (0, 0.0);
        for i in 0..self.n {
            while edge + 1 < map.n_edges() && at >= start + map.edge_length(edge) {
                start += map.edge_length(edge);
                edge += 1;
            }
            let len = map.edge_length(edge);
            let along = (at - start).clamp(0.0, len);
            let reversed = self.uniform() < 0.5;
            self.particles[i] = Particle {
                edge: edge as u16,
                reversed,
                along_m: if reversed { len - along } else { along },
                speed_m: self.draw_speed(),
            };
            at += step;
        }
        self.equal_weights();
    }

    fn equal_weights(&mut self) {
        let w = 1.0 / self.n as f32;
        self.weights[..self.n].fill(w);
    }

    /// Drives every particle one tick on by the motion model, with no
    /// measurement: what [`Belief::update`] does before it weighs, and what
    /// a planner looking ahead does to a copy.
    pub fn predict(&mut self, map: &RoadMap<'_>) {
        for i in 0..self.n {
            let mut p = self.particles[i];
            if self.uniform() < self.cfg.change_probability {
                p.speed_m = self.draw_speed();
            }
            let mut left = p.speed_m;
            for _ in 0..MAX_JUNCTIONS_PER_TICK {
                let len = map.edge_length(usize::from(p.edge));
                if p.along_m + left < len {
                    p.along_m += left;
                    left = 0.0;
                    break;
                }
                left -= len - p.along_m;
                p = self.turn(map, p);
            }
            if left > 0.0 {
                p.along_m = 0.0;
            }
            self.particles[i] = p;
        }
    }

    /// At the end of its road: a road other than this one, uniformly; back
    /// at a dead end.
    fn turn(&mut self, map: &RoadMap<'_>, p: Particle) -> Particle {
        let [_, at] = self.ends(map, &p);
        let came = usize::from(p.edge);
        let forward = map.roads_at(at).filter(|&(e, _)| e != came).count();
        let (edge, _) = if forward == 0 {
            (came, at)
        } else {
            let pick = (self.uniform() * forward as f32) as usize;
            map.roads_at(at)
                .filter(|&(e, _)| e != came)
                .nth(pick.min(forward - 1))
                .unwrap_or((came, at))
        };
        let [a, _] = map.edge(edge);
        Particle {
            edge: edge as u16,
            reversed: a != at,
            along_m: 0.0,
            speed_m: p.speed_m,
        }
    }

    fn detected(&mut self, map: &RoadMap<'_>, at: [f32; 2]) {
        if !(at[0].is_finite() && at[1].is_finite()) {
            return;
        }
        let s2 = 2.0 * self.cfg.detection_sigma_m * self.cfg.detection_sigma_m;
        let mut total = 0.0;
        for i in 0..self.n {
            let q = self.position(map, &self.particles[i]);
            let d2 = (q[0] - at[0]) * (q[0] - at[0]) + (q[1] - at[1]) * (q[1] - at[1]);
            let w = self.weights[i] * libm::expf(-d2 / s2.max(1e-6));
            self.weights[i] = w;
            total += w;
        }
        // Far from every particle (or the first sighting): start again
        // around the detection.
        if !self.anchored || !carries_mass(total) {
            self.anchored = true;
            self.place_near(map, at, self.n);
            self.equal_weights();
            return;
        }
        self.normalise(total);
        self.resample_if_concentrated();
        // A few fresh ones at the detection, in place of the lightest:
        // a target that changed speed or turned is never left behind by
        // a cloud that has narrowed onto its old course.
        let fresh = (self.n / FRESH_PER_DETECTION).max(1);
        self.place_near(map, at, fresh);
        let w = 1.0 / self.n as f32;
        self.weights[self.n - fresh..self.n].fill(w);
        let total: f32 = self.weights[..self.n].iter().sum();
        self.normalise(total);
    }

    /// The last `count` particles on the roads near `at`: each on a random
    /// road within three detection sigmas (the nearest road if none is),
    /// at the point nearest `at`, heading either way at a drawn speed.
    fn place_near(&mut self, map: &RoadMap<'_>, at: [f32; 2], count: usize) {
        let reach = 3.0 * self.cfg.detection_sigma_m + 1.0;
        // The roads within reach (the first MAX_NEAR_ROADS), and the nearest.
        let mut near: heapless::Vec<(usize, f32), MAX_NEAR_ROADS> = heapless::Vec::new();
        let mut nearest = (0, f32::INFINITY, 0.0);
        for e in 0..map.n_edges() {
            let (d, along) = nearest_on(map, e, at);
            if d <= reach {
                let _ = near.push((e, along));
            }
            if d < nearest.1 {
                nearest = (e, d, along);
            }
        }
        if near.is_empty() {
            let _ = near.push((nearest.0, nearest.2));
        }
        for i in self.n - count.min(self.n)..self.n {
            let pick = ((self.uniform() * near.len() as f32) as usize).min(near.len() - 1);
            let (edge, along) = near[pick];
            let reversed = self.uniform() < 0.5;
            let len = map.edge_length(edge);
            self.particles[i] = Particle {
                edge: edge as u16,
                reversed,
                along_m: if reversed { len - along } else { along },
                speed_m: self.draw_speed(),
            };
        }
    }

    fn not_seen(&mut self, map: &RoadMap<'_>, p: &Perception) {
        let radius = p.vehicle.fov_half_width_m(p.uav_m[2]);
        let mut total = 0.0;
        for i in 0..self.n {
            let q = self.position(map, &self.particles[i]);
            if would_see(p, radius, q) {
                self.weights[i] *= self.cfg.miss_probability;
            }
            total += self.weights[i];
        }
        if !carries_mass(total) {
            // Everywhere it could be was in view: spread again.
            self.anchored = false;
            self.spread(map);
            return;
        }
        self.normalise(total);
        self.resample_if_concentrated();
    }

    fn normalise(&mut self, total: f32) {
        for w in &mut self.weights[..self.n] {
            *w /= total;
        }
    }

    /// Systematic resampling once fewer than half the particles carry the
    /// mass (effective count `1 / sum w^2`).
    fn resample_if_concentrated(&mut self) {
        let sum_sq: f32 = self.weights[..self.n].iter().map(|w| w * w).sum();
        if sum_sq * (self.n as f32) < 2.0 {
            return;
        }
        self.systematic(self.n, true);
    }

    /// Keeps `count` particles (at least one, at most as many as there
    /// are) drawn by weight, equally weighted, each with the speed it had:
    /// the few hypotheses a planner rolls forward with [`Belief::predict`]
    /// to look ahead, on a copy of the belief.
    pub fn thin(&mut self, count: usize) {
        self.systematic(count.clamp(1, self.n), false);
    }

    /// Draws `count` particles by weight with one offset (systematic
    /// resampling), equally weighted; with `redraw`, each copy draws a new
    /// speed with [`RESAMPLE_SPEED_REDRAW`].
    fn systematic(&mut self, count: usize, redraw: bool) {
        let old = self.particles;
        let step = 1.0 / count as f32;
        let mut u = self.uniform() * step;
        let mut cumulative = self.weights[0];
        let mut j = 0;
        for i in 0..count {
            while u > cumulative && j + 1 < self.n {
                j += 1;
                cumulative += self.weights[j];
            }
            self.particles[i] = old[j];
            if redraw && self.uniform() < RESAMPLE_SPEED_REDRAW {
                self.particles[i].speed_m = self.draw_speed();
            }
            u += step;
        }
        self.n = count;
        self.equal_weights();
    }
}

/// Whether weights summing to `total` still say anything: false when
/// they have all but vanished (or are NaN).
fn carries_mass(total: f32) -> bool {
    total > 1e-20
}

/// The distance from `at` to road `edge` and the distance along the road,
/// from its end `a`, of the nearest point.
fn nearest_on(map: &RoadMap<'_>, edge: usize, at: [f32; 2]) -> (f32, f32) {
    let [a, b] = map.edge(edge);
    let (pa, pb) = (map.node(a), map.node(b));
    let d = [pb[0] - pa[0], pb[1] - pa[1]];
    let len2 = d[0] * d[0] + d[1] * d[1];
    let s = if len2 > 0.0 {
        (((at[0] - pa[0]) * d[0] + (at[1] - pa[1]) * d[1]) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let q = [pa[0] + s * d[0], pa[1] + s * d[1]];
    (
        libm::hypotf(at[0] - q[0], at[1] - q[1]),
        s * libm::sqrtf(len2),
    )
}

/// Whether the camera at `p`'s position would see a target at the ground
/// point `q`: inside the footprint's inscribed disk of `radius` (the
/// caller's, worked out once for all the particles), and no known
/// building ([`hides`]) in the way. It and `hides` are inlined by force:
/// once [`Belief::associate`] called them too, the Cortex-M4F's opt-level
/// `s` kept them out of line, a call per particle and building in every
/// update (runtime/mcu/check.sh, `belief_instructions`, 4 % more).
#[inline(always)]
fn would_see(p: &Perception, radius: f32, q: [f32; 2]) -> bool {
    let dx = q[0] - p.uav_m[0];
    let dy = q[1] - p.uav_m[1];
    dx * dx + dy * dy <= radius * radius && p.obstacles.iter().all(|o| !hides(o, p.uav_m, q))
}

/// Whether building `o`, widened by [`SIGHT_MARGIN_M`], hides the ground
/// point `g` from the camera at `uav`: the segment between them passes
/// through it (a point under its roof included). The world's test
/// (`world::geometry::Cylinder::blocks_segment`), in `f32`.
#[inline(always)]
fn hides(o: &Obstacle, uav: [f32; 3], g: [f32; 2]) -> bool {
    if !o.is_finite() {
        return false;
    }
    let (r, h) = (o.radius_m + SIGHT_MARGIN_M, o.height_m + SIGHT_MARGIN_M);
    // The segment from the ground point (z = 0) up to the camera; the part
    // at or below the roof is s in [0, s_top].
    let s_top = if uav[2] > h { h / uav[2] } else { 1.0 };
    let f = [g[0] - o.center_m[0], g[1] - o.center_m[1]];
    let d = [uav[0] - g[0], uav[1] - g[1]];
    let dd = d[0] * d[0] + d[1] * d[1];
    let s = if dd > 0.0 {
        (-(f[0] * d[0] + f[1] * d[1]) / dd).clamp(0.0, s_top)
    } else {
        0.0
    };
    let c = [f[0] + s * d[0], f[1] + s * d[1]];
    c[0] * c[0] + c[1] * c[1] <= r * r
}

/// The mean of `places` weighted by `weights`, metres.
fn weighted_mean(places: &[[f32; 2]], weights: &[f32]) -> [f32; 2] {
    let mut m = [0.0; 2];
    for (q, w) in places.iter().zip(weights) {
        m[0] += w * q[0];
        m[1] += w * q[1];
    }
    m
}

/// The root-mean-square distance of `places` from their mean, weighted by
/// `weights`, metres.
fn weighted_spread(places: &[[f32; 2]], weights: &[f32]) -> f32 {
    let m = weighted_mean(places, weights);
    let mut s = 0.0;
    for (q, w) in places.iter().zip(weights) {
        s += w * ((q[0] - m[0]) * (q[0] - m[0]) + (q[1] - m[1]) * (q[1] - m[1]));
    }
    libm::sqrtf(s)
}

#[cfg(all(test, feature = "std"))]
mod tests {
    use super::*;
    use crate::perception::{Arena, VehicleSpec};
    use crate::roadmap::write_road_map;

    /// A T: a road west to east through a junction at (50, 50), and one
    /// north from it to a dead end.
    fn t_map() -> Vec<u8> {
        let nodes = [[0.0, 50.0], [50.0, 50.0], [100.0, 50.0], [50.0, 100.0]];
        write_road_map(&nodes, &[[0, 1], [1, 2], [1, 3]])
    }

    fn perception(tick: u32, uav: [f32; 3], seen: Option<[f32; 2]>) -> Perception {
        let vehicle = VehicleSpec {
            step_m: 2.0,
            h_min_m: 10.0,
            h_max_m: 50.0,
            n_levels: 5,
            fov_half_angle_rad: 0.5,
            margin_m: 0.0,
            hold_enabled: false,
        };
        let mut p = Perception::new(tick, uav, Arena::square(100.0), vehicle);
        p.target_from_uav_m = seen.map(|s| [s[0] - uav[0], s[1] - uav[1], -uav[2]]);
        p
    }

    #[test]
    fn a_detection_gathers_the_particles_and_what_is_not_seen_is_ruled_out() {
        let bytes = t_map();
        let map = RoadMap::load(&bytes, &Arena::square(100.0)).unwrap();
        let mut b = Belief::new(&map, BeliefConfig::for_speeds(0.5, 1.5));
        // Spread over the 150 m of road before any sighting, with no goal.
        assert!(b.spread_m(&map) > 20.0);
        let before = perception(0, [20.0, 50.0, 30.0], None);
        assert_eq!(b.search_goal(&map, &before), None);
        b.update(&map, &perception(0, [20.0, 50.0, 30.0], Some([20.0, 50.0])));
        let reach = 3.0 * BeliefConfig::for_speeds(0.5, 1.5).detection_sigma_m + 1.0;
        for p in b.particles() {
            let q = b.position(&map, p);
            assert!(libm::hypotf(q[0] - 20.0, q[1] - 50.0) <= reach, "{q:?}");
        }
        // Then 40 ticks unseen, the camera over the west end: the mass
        // leaves what it sees.
        for tick in 1..=40 {
            b.update(&map, &perception(tick, [10.0, 50.0, 30.0], None));
        }
        let in_view: f32 = b
            .particles()
            .iter()
            .zip(b.weights())
            .filter(|(p, _)| b.position(&map, p)[0] < 20.0)
            .map(|(_, w)| w)
            .sum();
        assert!(in_view < 0.05, "{in_view}");
        let total: f32 = b.weights().iter().sum();
        assert!((total - 1.0).abs() < 1e-3);
        // The search goes where the mass went: out of what was seen empty.
        let p = perception(41, [10.0, 50.0, 30.0], None);
        let goal = b
            .search_goal(&map, &p)
            .expect("seen once, so it has a goal");
        assert!(goal[0] >= 20.0, "{goal:?}");
    }

    #[test]
    fn particles_turn_at_junctions_and_come_back_only_from_dead_ends() {
        let bytes = t_map();
        let map = RoadMap::load(&bytes, &Arena::square(100.0)).unwrap();
        let mut b = Belief::new(&map, BeliefConfig::for_speeds(1.0, 1.0));
        // Heading east on road 0 into the junction.
        let east = Particle {
            edge: 0,
            reversed: false,
            along_m: 50.0,
            speed_m: 1.0,
        };
        for _ in 0..20 {
            let p = b.turn(&map, east);
            assert_ne!(p.edge, 0, "no U-turn at a junction: {p:?}");
            assert_eq!(b.ends(&map, &p)[0], 1, "it leaves from the junction");
        }
        // North on road 2 into its dead end: back south.
        let north = Particle {
            edge: 2,
            reversed: false,
            along_m: 50.0,
            speed_m: 1.0,
        };
        let back = b.turn(&map, north);
        assert_eq!((back.edge, b.ends(&map, &back)), (2, [3, 1]));
    }

    #[test]
    fn association_takes_the_car_the_belief_expects_and_none_while_it_hides() {
        let bytes = t_map();
        let map = RoadMap::load(&bytes, &Arena::square(100.0)).unwrap();
        let cfg = BeliefConfig::for_speeds(0.5, 1.5);
        let none = Clutter::default();
        let traffic = Clutter {
            look_alikes: 8.0,
            false_alarms_per_frame: 0.01,
        };
        let camera = [20.0, 50.0, 30.0];
        // Before any sighting: the car nearest the camera.
        let fresh = Belief::new(&map, cfg);
        let cars = [[35.0, 50.0], [22.0, 50.0], [50.0, 60.0]];
        let p = perception(0, camera, None);
        assert_eq!(fresh.associate(&map, &p, &cars, &traffic), Some(1));
        // Seen at (20, 50): a tick on, the car a move away is the target,
        // not one 15 m down the road, and not one off every road.
        let mut b = Belief::new(&map, cfg);
        b.update(&map, &perception(0, camera, Some([20.0, 50.0])));
        b.advance(&map, 1);
        let p = perception(1, camera, None);
        let cars = [[35.0, 50.0], [20.0, 60.0], [21.0, 50.0]];
        assert_eq!(b.associate(&map, &p, &cars, &traffic), Some(2));
        // Under a roof at (20, 50), the target is likelier hidden there
        // than the car 15 m away, with traffic about; with no clutter
        // expected, that car is the best there is.
        let mut roofed = perception(1, camera, None);
        roofed
            .push_obstacle(Obstacle::new(20.0, 50.0, 5.0, 20.0))
            .unwrap();
        let far = [[35.0, 50.0]];
        assert_eq!(b.associate(&map, &roofed, &far, &traffic), None);
        assert_eq!(b.associate(&map, &roofed, &far, &none), Some(0));
        assert_eq!(b.associate(&map, &roofed, &[], &none), None);
    }

    #[test]
    fn advancing_first_changes_nothing_an_update_would_do() {
        let bytes = t_map();
        let map = RoadMap::load(&bytes, &Arena::square(100.0)).unwrap();
        let cfg = BeliefConfig::for_speeds(0.5, 1.5);
        let (mut a, mut b) = (Belief::new(&map, cfg), Belief::new(&map, cfg));
        let camera = [20.0, 50.0, 30.0];
        for tick in 0..30 {
            let seen = (tick % 3 == 0).then_some([20.0 + tick as f32, 50.0]);
            let p = perception(tick * 2, camera, seen);
            a.update(&map, &p);
            b.advance(&map, p.tick);
            b.update(&map, &p);
            assert_eq!((a.particles(), a.weights()), (b.particles(), b.weights()));
        }
    }
}
