//! The downward camera's picture: what a detector on the vehicle would see.
//!
//! [`Camera::render`] draws the camera's view at the UAV's true pose as an
//! `N x N` grayscale frame ([`CameraSpec::pixels`], 96 by default), by
//! casting one ray a pixel from the camera through the ground footprint
//! `[-d_FOV/2, d_FOV/2]^2` (the paper's square footprint at this altitude;
//! a disk footprint's camera still takes a square picture). A ray stops at
//! the first thing it meets, so occlusion follows the world's rule
//! (line of sight against cylinders and prisms): a car behind a tower or
//! under a roof is not in the picture.
//!
//! What the picture holds:
//! - the ground, with a texture fixed in the world frame (as real ground
//!   is: the same patch looks the same from one frame to the next);
//! - the roads, a band either side of each road edge;
//! - roofs, brighter the taller the building, each with its own tone, and
//!   walls, dark;
//! - the target as a car seen from above (a body with a darker window band
//!   across its middle, along its heading), and, with
//!   [`CameraSpec::traffic`], look-alike cars driving the same roads, so
//!   that a detector has to tell them apart by where they are, not by how
//!   they look.
//!
//! Each episode draws its own [`Look`] (colours, lighting, noise, blur) from
//! the episode seed, and each frame its own noise from the seed and the
//! tick, so a frame is the same bit for bit on every run. The camera never
//! changes the episode: it draws from its own seed streams, and its traffic
//! is invisible to everything but the picture.

use nalgebra::{Vector2, Vector3};

use crate::env::World;
use crate::geometry::Cylinder;
use crate::prism::Prism;
use crate::rng::{derive_seed, Rng};
use crate::roads::RoadGraph;
use crate::target::Target;

/// Most look-alike cars a scenario may drive beside the target.
pub const MAX_TRAFFIC: u32 = 32;

/// The frame sizes a camera may have, pixels a side.
pub const PIXELS_RANGE: std::ops::RangeInclusive<u32> = 16..=256;

/// A car's length and width, metres (a mid-size saloon).
pub const CAR_SIZE_M: [f64; 2] = [4.5, 1.8];

/// Half a road's width, metres: two lanes.
pub const ROAD_HALF_WIDTH_M: f64 = 3.5;

/// Seed streams of the camera, beside the world's (`rng::stream`).
const LOOK_STREAM: u64 = 0xCA_0001;
const TRAFFIC_STREAM: u64 = 0xCA_0002;
const NOISE_STREAM: u64 = 0xCA_0003;

/// A scenario's camera (`[camera]` in its TOML: docs/scenarios.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CameraSpec {
    /// Pixels a side of the square frame.
    pub pixels: u32,
    /// Look-alike cars driving the roads beside the target.
    pub traffic: u32,
}

impl Default for CameraSpec {
    /// 96 x 96, no traffic: a car fills about 9 x 4 pixels from the
    /// paper's top level (40 m up, a 46 m footprint at 30 degrees).
    fn default() -> CameraSpec {
        CameraSpec {
            pixels: 96,
            traffic: 0,
        }
    }
}

/// How one episode's pictures look: drawn per episode, for a detector
/// trained on many looks to meet the world's in any of them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Look {
    /// The ground's mean level, 0-255.
    pub ground: f64,
    /// The ground texture's amplitude.
    pub texture: f64,
    /// The roads' level.
    pub road: f64,
    /// A roof's level at ground height, and its rise a metre of height.
    pub roof: f64,
    /// Rise of a roof's level for each metre of the building's height.
    pub roof_per_m: f64,
    /// The walls' level.
    pub wall: f64,
    /// The cars' body level (bright or dark cars, drawn per episode).
    pub car: f64,
    /// The window band's level.
    pub window: f64,
    /// The light: every level is multiplied by it.
    pub gain: f64,
    /// Standard deviation of each pixel's sensor noise.
    pub noise: f64,
    /// Whether the optics blur (a 3 x 3 box).
    pub blur: bool,
}

impl Look {
    /// One episode's look.
    pub fn draw(rng: &mut Rng) -> Look {
        let bright_car = rng.chance(0.5);
        Look {
            ground: rng.range_f64(70.0, 130.0),
            texture: rng.range_f64(4.0, 24.0),
            road: rng.range_f64(30.0, 70.0),
            roof: rng.range_f64(100.0, 160.0),
            roof_per_m: rng.range_f64(0.3, 1.2),
            wall: rng.range_f64(15.0, 45.0),
            car: if bright_car {
                rng.range_f64(170.0, 250.0)
            } else {
                rng.range_f64(5.0, 25.0)
            },
            window: rng.range_f64(60.0, 100.0),
            gain: rng.range_f64(0.7, 1.3),
            noise: rng.range_f64(0.0, 8.0),
            blur: rng.chance(0.5),
        }
    }
}

/// What a pixel's ray met first.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Hit {
    Ground(Vector2<f64>),
    Roof { height_m: f64, building: usize },
    Wall,
}

/// One picture, row 0 the northern edge, column 0 the western.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Frame {
    /// Pixels a side.
    pub side: usize,
    /// Grayscale levels, row by row.
    pub pixels: Vec<u8>,
    /// Pixels that show the target's car.
    pub target_pixels: u32,
    /// Where the target's car shows, pixel coordinates `[row, column]` of
    /// its visible pixels' centroid (`None` when none shows).
    pub target_centroid: Option<[f64; 2]>,
    /// Pixels that show a look-alike car.
    pub traffic_pixels: u32,
    /// Every car that shows, the target's first if it does: what a
    /// detector of cars should find (labels for training and judging one).
    pub cars: Vec<CarInView>,
}

/// A car that shows in a frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CarInView {
    /// The centroid of its visible pixels, `[row, column]` pixel indices.
    pub centroid: [f64; 2],
    /// Its visible pixels.
    pub pixels: u32,
    /// Whether it is the target (else one of the traffic).
    pub target: bool,
}

/// A car on the roads: the target or one of the traffic.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Car {
    center: Vector2<f64>,
    heading: Vector2<f64>,
}

impl Car {
    /// Where on the car a ground point is (`None` off it): along its
    /// length, from -1 at the rear to 1 at the front.
    fn along(&self, p: &Vector2<f64>) -> Option<f64> {
        let d = p - self.center;
        let along = d.dot(&self.heading);
        let across = d.x * -self.heading.y + d.y * self.heading.x;
        let [len, width] = CAR_SIZE_M;
        (along.abs() <= len / 2.0 && across.abs() <= width / 2.0).then_some(along / (len / 2.0))
    }

    fn on(roads: &RoadGraph, t: &Target) -> Car {
        Car {
            center: t.position(roads),
            heading: t.heading(roads),
        }
    }
}

/// The camera of one episode: its look and its traffic.
#[derive(Clone, Debug)]
pub struct Camera {
    spec: CameraSpec,
    look: Look,
    seed: u64,
    traffic: Vec<Target>,
    traffic_rng: Rng,
}

impl Camera {
    /// The camera `spec` describes, for the episode the world is in now
    /// (call [`Camera::reset`] with each new episode's seed).
    pub fn new(spec: CameraSpec, world: &World, seed: u64) -> Camera {
        let mut c = Camera {
            spec,
            look: Look::draw(&mut Rng::new(0)),
            seed,
            traffic: Vec::new(),
            traffic_rng: Rng::new(0),
        };
        c.reset(world, seed);
        c
    }

    /// A new episode, `seed` the world's: a new look, the traffic at
    /// junctions drawn from the seed.
    pub fn reset(&mut self, world: &World, seed: u64) {
        self.seed = seed;
        self.look = Look::draw(&mut Rng::new(derive_seed(seed, LOOK_STREAM)));
        self.traffic_rng = Rng::new(derive_seed(seed, TRAFFIC_STREAM));
        let s = world.scenario();
        let n_nodes = s.roads.nodes().len() as u64;
        self.traffic.clear();
        for _ in 0..self.spec.traffic {
            let start = self.traffic_rng.below(n_nodes) as usize;
            let car = Target::new(&s.roads, start, &s.target, &mut self.traffic_rng);
            self.traffic.push(car);
        }
    }

    /// The traffic drives one tick (call once per world step).
    pub fn step(&mut self, world: &World) {
        let s = world.scenario();
        for car in &mut self.traffic {
            car.step(&s.roads, &s.target, &mut self.traffic_rng);
        }
    }

    /// This episode's look.
    pub fn look(&self) -> &Look {
        &self.look
    }

    /// Pictures from now on look like `look` (a detector's trainer draws
    /// one for each frame; an episode's camera keeps the one it drew).
    pub fn set_look(&mut self, look: Look) {
        self.look = look;
    }

    /// The camera's spec.
    pub fn spec(&self) -> CameraSpec {
        self.spec
    }

    /// The picture at the UAV's true pose now, into `frame`.
    pub fn render(&self, world: &World, frame: &mut Frame) {
        self.render_from(world, world.uav_position(), frame);
    }

    /// The picture a camera at `eye` would take now (the world as it is
    /// at this tick), into `frame`: how a detector's trainer sees the
    /// episode's cars from poses the flying policy did not take.
    pub fn render_from(&self, world: &World, eye: Vector3<f64>, frame: &mut Frame) {
        let s = world.scenario();
        let n = self.spec.pixels as usize;
        let half = s.fov.half_width_m(eye.z);
        let target = Car::on(&s.roads, world.target());
        let traffic: Vec<Car> = self.traffic.iter().map(|t| Car::on(&s.roads, t)).collect();
        let look = &self.look;
        let mut noise = Rng::new(derive_seed(
            self.seed ^ NOISE_STREAM,
            u64::from(world.tick()),
        ));
        let mut levels = vec![0.0f64; n * n];
        let (mut count, mut sum) = (0u32, [0.0f64; 2]);
        let mut traffic_sums = vec![(0u32, [0.0f64; 2]); traffic.len()];
        let pitch = 2.0 * half / n as f64;
        for r in 0..n {
            for c in 0..n {
                let g = Vector2::new(
                    eye.x - half + (c as f64 + 0.5) * pitch,
                    eye.y + half - (r as f64 + 0.5) * pitch,
                );
                let level = match first_hit(&eye, &g, world.obstacles(), s.prisms.as_slice()) {
                    Hit::Wall => look.wall,
                    Hit::Roof { height_m, building } => {
                        look.roof + look.roof_per_m * height_m + tone(building)
                    }
                    Hit::Ground(p) => {
                        if let Some(a) = target.along(&p) {
                            count += 1;
                            sum[0] += r as f64;
                            sum[1] += c as f64;
                            car_level(look, a)
                        } else if let Some((i, a)) = traffic
                            .iter()
                            .enumerate()
                            .find_map(|(i, t)| t.along(&p).map(|a| (i, a)))
                        {
                            let (n, s) = &mut traffic_sums[i];
                            *n += 1;
                            s[0] += r as f64;
                            s[1] += c as f64;
                            car_level(look, a)
                        } else if s.roads.distance_to_road(&p) <= ROAD_HALF_WIDTH_M {
                            look.road + 0.3 * texture(&p, look.texture)
                        } else {
                            look.ground + texture(&p, look.texture)
                        }
                    }
                };
                levels[r * n + c] = level * look.gain;
            }
        }
        if look.blur {
            levels = box_blur(&levels, n);
        }
        frame.side = n;
        frame.pixels.clear();
        frame.pixels.extend(
            levels
                .iter()
                .map(|&v| (v + look.noise * noise.normal()).round().clamp(0.0, 255.0) as u8),
        );
        frame.target_pixels = count;
        frame.target_centroid =
            (count > 0).then(|| [sum[0] / f64::from(count), sum[1] / f64::from(count)]);
        frame.cars.clear();
        let centroid = |n: u32, s: [f64; 2]| [s[0] / f64::from(n), s[1] / f64::from(n)];
        if count > 0 {
            frame.cars.push(CarInView {
                centroid: centroid(count, sum),
                pixels: count,
                target: true,
            });
        }
        frame.traffic_pixels = 0;
        for &(n, s) in traffic_sums.iter().filter(|(n, _)| *n > 0) {
            frame.traffic_pixels += n;
            frame.cars.push(CarInView {
                centroid: centroid(n, s),
                pixels: n,
                target: false,
            });
        }
    }
}

/// A car's level at `along` (-1 rear to 1 front): its body, with the
/// window band over the middle fifth and the rear screen behind it.
fn car_level(look: &Look, along: f64) -> f64 {
    if (-0.15..0.25).contains(&along) || (-0.6..-0.45).contains(&along) {
        look.window
    } else {
        look.car
    }
}

/// A building's own tone, -12 to 12, from its index.
fn tone(building: usize) -> f64 {
    let h = crate::rng::splitmix64(&mut (building as u64 ^ 0x70E5));
    (h % 25) as f64 - 12.0
}

/// The ground texture at `p`: value noise on a 2 m and a 0.5 m lattice,
/// fixed in the world frame, amplitude `amp`.
fn texture(p: &Vector2<f64>, amp: f64) -> f64 {
    let cell = |x: f64, y: f64, size: f64| {
        let (i, j) = ((x / size).floor() as i64, (y / size).floor() as i64);
        let mut k = (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (j as u64);
        (crate::rng::splitmix64(&mut k) % 1024) as f64 / 1023.0 * 2.0 - 1.0
    };
    amp * (0.7 * cell(p.x, p.y, 2.0) + 0.3 * cell(p.x, p.y, 0.5))
}

/// A 3 x 3 box blur, the edges averaged over the pixels they have.
fn box_blur(levels: &[f64], n: usize) -> Vec<f64> {
    let mut out = vec![0.0; n * n];
    for r in 0..n {
        for c in 0..n {
            let (mut total, mut k) = (0.0, 0.0);
            for rr in r.saturating_sub(1)..(r + 2).min(n) {
                for cc in c.saturating_sub(1)..(c + 2).min(n) {
                    total += levels[rr * n + cc];
                    k += 1.0;
                }
            }
            out[r * n + c] = total / k;
        }
    }
    out
}

/// What the ray from `eye` to the ground point `g` meets first.
fn first_hit(
    eye: &Vector3<f64>,
    g: &Vector2<f64>,
    cylinders: &[Cylinder],
    prisms: &[Prism],
) -> Hit {
    let d = Vector3::new(g.x - eye.x, g.y - eye.y, -eye.z);
    let (lo, hi) = (eye.xy().inf(g), eye.xy().sup(g));
    let mut best = (1.0, Hit::Ground(*g));
    for (i, c) in cylinders.iter().enumerate() {
        if c.center.x + c.radius_m < lo.x
            || c.center.x - c.radius_m > hi.x
            || c.center.y + c.radius_m < lo.y
            || c.center.y - c.radius_m > hi.y
        {
            continue;
        }
        if let Some(hit) = cylinder_hit(eye, &d, c, i) {
            if hit.0 < best.0 {
                best = hit;
            }
        }
    }
    for (i, p) in prisms.iter().enumerate() {
        let (plo, phi) = p.bounds();
        if phi.x < lo.x || plo.x > hi.x || phi.y < lo.y || plo.y > hi.y {
            continue;
        }
        if let Some(hit) = prism_hit(eye, &d, p, cylinders.len() + i) {
            if hit.0 < best.0 {
                best = hit;
            }
        }
    }
    best.1
}

/// Where along the ray (`eye + t d`, `t` in `[0, 1]`) it crosses the
/// height `h` (`None` above the eye).
fn roof_t(eye: &Vector3<f64>, h: f64) -> Option<f64> {
    (h >= 0.0 && h < eye.z).then(|| 1.0 - h / eye.z)
}

fn cylinder_hit(
    eye: &Vector3<f64>,
    d: &Vector3<f64>,
    c: &Cylinder,
    i: usize,
) -> Option<(f64, Hit)> {
    let h = c.height_m;
    let roof = roof_t(eye, h).and_then(|t| {
        let p = eye.xy() + d.xy() * t;
        ((p - c.center).norm_squared() <= c.radius_m * c.radius_m).then_some((
            t,
            Hit::Roof {
                height_m: h,
                building: i,
            },
        ))
    });
    // The wall: where the ray's ground track enters the circle, if it is
    // below the roof there.
    let o = eye.xy() - c.center;
    let a = d.xy().norm_squared();
    let b = 2.0 * d.xy().dot(&o);
    let k = o.norm_squared() - c.radius_m * c.radius_m;
    let wall = if k > 0.0 && a > 0.0 {
        let disc = b * b - 4.0 * a * k;
        (disc >= 0.0)
            .then(|| (-b - disc.sqrt()) / (2.0 * a))
            .filter(|&t| (0.0..=1.0).contains(&t) && eye.z * (1.0 - t) <= h)
            .map(|t| (t, Hit::Wall))
    } else {
        None
    };
    nearest(roof, wall)
}

fn prism_hit(eye: &Vector3<f64>, d: &Vector3<f64>, p: &Prism, i: usize) -> Option<(f64, Hit)> {
    let h = p.height_m();
    let roof = roof_t(eye, h).and_then(|t| {
        p.covers(eye.xy() + d.xy() * t).then_some((
            t,
            Hit::Roof {
                height_m: h,
                building: i,
            },
        ))
    });
    // The wall: the first outline edge the ground track crosses below the roof.
    let o = eye.xy();
    let ring = p.outline();
    let mut wall: Option<(f64, Hit)> = None;
    for (k, a) in ring.iter().enumerate() {
        let b = ring[(k + 1) % ring.len()];
        let e = b - a;
        let denom = d.x * e.y - d.y * e.x;
        if denom == 0.0 {
            continue;
        }
        let w = a - o;
        let t = (w.x * e.y - w.y * e.x) / denom;
        let u = (w.x * d.y - w.y * d.x) / denom;
        if (0.0..=1.0).contains(&t)
            && (0.0..=1.0).contains(&u)
            && eye.z * (1.0 - t) <= h
            && wall.is_none_or(|(best, _)| t < best)
        {
            wall = Some((t, Hit::Wall));
        }
    }
    nearest(roof, wall)
}

fn nearest(a: Option<(f64, Hit)>, b: Option<(f64, Hit)>) -> Option<(f64, Hit)> {
    match (a, b) {
        (Some(x), Some(y)) => Some(if x.0 <= y.0 { x } else { y }),
        (x, None) => x,
        (None, y) => y,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Scenario;

    fn world(name: &str, seed: u64) -> World {
        let mut w = World::new(Scenario::load(name).unwrap());
        w.reset(seed);
        w
    }

    #[test]
    fn a_frame_is_the_same_bit_for_bit_from_the_same_seed() {
        let spec = CameraSpec {
            traffic: 4,
            ..CameraSpec::default()
        };
        let frames = |seed| {
            let mut w = world("paper-n5", seed);
            let mut cam = Camera::new(spec, &w, seed);
            let mut frames = Vec::new();
            for _ in 0..5 {
                w.step(crate::Action::North);
                cam.step(&w);
                let mut f = Frame::default();
                cam.render(&w, &mut f);
                frames.push(f);
            }
            frames
        };
        let a = frames(3);
        assert_eq!(a, frames(3));
        assert_ne!(a, frames(4));
        assert!(a.iter().all(|f| f.pixels.len() == 96 * 96));
    }

    /// Every car that shows is listed once, the target first, with its
    /// share of the pixels; from a pose over another place the list holds
    /// the cars there.
    #[test]
    fn a_frame_lists_the_cars_it_shows() {
        let spec = CameraSpec {
            traffic: 12,
            ..CameraSpec::default()
        };
        let mut w = world("city-family", 5);
        let mut cam = Camera::new(spec, &w, 5);
        let mut f = Frame::default();
        let (mut traffic_seen, mut target_seen, mut over) = (0, 0, 0);
        for _ in 0..120 {
            w.step(crate::Action::Hold);
            cam.step(&w);
            cam.render(&w, &mut f);
            let targets: Vec<_> = f.cars.iter().filter(|c| c.target).collect();
            assert_eq!(targets.len(), usize::from(f.target_pixels > 0));
            if let (Some(t), Some(c)) = (targets.first(), f.target_centroid) {
                assert!(f.cars[0].target);
                assert_eq!((t.pixels, t.centroid), (f.target_pixels, c));
            }
            let traffic: u32 = f.cars.iter().filter(|c| !c.target).map(|c| c.pixels).sum();
            assert_eq!(traffic, f.traffic_pixels);
            traffic_seen += f.cars.iter().filter(|c| !c.target).count();
            target_seen += targets.len();
            // From straight over the target, it shows at the centre
            // (when nothing hides most of it).
            let pitch = 2.0 * w.scenario().fov.half_width_m(30.0) / f.side as f64;
            let whole = CAR_SIZE_M[0] * CAR_SIZE_M[1] / (pitch * pitch);
            let t = w.target_position();
            cam.render_from(&w, Vector3::new(t.x, t.y, 30.0), &mut f);
            if let Some(car) = f
                .cars
                .iter()
                .find(|c| c.target && f64::from(c.pixels) >= 0.7 * whole)
            {
                let centre = f.side as f64 / 2.0 - 0.5;
                assert!(
                    (car.centroid[0] - centre).abs() < 3.0
                        && (car.centroid[1] - centre).abs() < 3.0
                );
                over += 1;
            }
        }
        assert!(
            traffic_seen > 0 && target_seen > 0 && over > 60,
            "{traffic_seen} {target_seen} {over}"
        );
    }

    #[test]
    fn the_target_shows_where_the_world_sees_it_at_a_car_s_size() {
        // Greedy keeps the target in view; on every tick the world scores
        // visible, the car is in the picture, where the target is, and as
        // large as its area at this altitude (when all of it is in frame).
        use crate::policy::{Greedy, Policy};
        let mut w = world("paper-n3", 0);
        let mut cam = Camera::new(CameraSpec::default(), &w, 0);
        let mut greedy = Greedy::new();
        let (mut checked, mut whole, mut f) = (0, 0, Frame::default());
        while !w.done() {
            let a = greedy.act(&w.sense());
            let out = w.step(a);
            cam.step(&w);
            if !out.visible {
                continue;
            }
            cam.render(&w, &mut f);
            let (eye, tp) = (w.uav_position(), w.target_position());
            let half = w.scenario().fov.half_width_m(eye.z);
            let pixel_m = 2.0 * half / f.side as f64;
            let row = ((eye.y + half) - tp.y) / pixel_m;
            let col = (tp.x - (eye.x - half)) / pixel_m;
            let inside = (tp.x - eye.x).abs() < half - 3.0 && (tp.y - eye.y).abs() < half - 3.0;
            if !inside {
                continue;
            }
            // A wall may hide part of the car (the world judges its
            // centre): at least a third of it shows, never more than all,
            // and what shows is within half a car's length of its centre.
            let area = CAR_SIZE_M[0] * CAR_SIZE_M[1] / (pixel_m * pixel_m);
            let got = f64::from(f.target_pixels);
            assert!(
                got > area / 3.0 && got < 1.2 * area + 2.0,
                "tick {}: {got} pixels, a car covers {area:.1}",
                w.tick()
            );
            let [r, c] = f.target_centroid.unwrap();
            let reach = CAR_SIZE_M[0] / 2.0 / pixel_m + 1.0;
            assert!(
                (r + 0.5 - row).hypot(c + 0.5 - col) < reach,
                "tick {}: centroid {r:.1},{c:.1}, the target at {row:.1},{col:.1}",
                w.tick()
            );
            whole += usize::from((got - area).abs() < 0.2 * area + 2.0);
            checked += 1;
        }
        assert!(checked > 100, "{checked} visible ticks checked");
        // Most of the time nothing hides any of it.
        assert!(
            whole * 2 > checked,
            "{whole} of {checked} showed the whole car"
        );
    }

    #[test]
    fn a_ray_stops_at_the_roof_or_the_wall_it_meets_first() {
        let eye = Vector3::new(0.0, 0.0, 50.0);
        let tower = [Cylinder::new(20.0, 0.0, 5.0, 30.0)];
        // Straight down beside the tower: the ground.
        assert_eq!(
            first_hit(&eye, &Vector2::new(0.0, 0.0), &tower, &[]),
            Hit::Ground(Vector2::new(0.0, 0.0))
        );
        // Toward the tower's foot: its near wall (the ray is below the
        // roof when it reaches x = 15).
        assert_eq!(
            first_hit(&eye, &Vector2::new(20.0, 0.0), &tower, &[]),
            Hit::Wall
        );
        // Beyond it, steeply enough to clear the near wall: the roof.
        let over = Vector2::new(35.0, 0.0);
        // At x = 15 the ray from (0, 50) to (35, 0) is at 28.6 m: below the
        // 30 m roof, so the wall again; from higher up, the roof.
        assert_eq!(first_hit(&eye, &over, &tower, &[]), Hit::Wall);
        let high = Vector3::new(0.0, 0.0, 200.0);
        assert!(matches!(
            first_hit(&high, &Vector2::new(22.0, 0.0), &tower, &[]),
            Hit::Roof { building: 0, .. }
        ));
        // The same against a square prism where the cylinder stood.
        let square = Prism::new(
            &[[15.0, -5.0], [25.0, -5.0], [25.0, 5.0], [15.0, 5.0]],
            30.0,
        )
        .unwrap();
        assert_eq!(
            first_hit(
                &eye,
                &Vector2::new(20.0, 0.0),
                &[],
                std::slice::from_ref(&square)
            ),
            Hit::Wall
        );
        assert!(matches!(
            first_hit(
                &high,
                &Vector2::new(22.0, 0.0),
                &[],
                std::slice::from_ref(&square)
            ),
            Hit::Roof { building: 0, .. }
        ));
    }
}
