//! The observation contract: the one definition of what the network sees.
//!
//! [`encode`] turns a [`Perception`] and the [`Tracker`] memory into a
//! fixed-length, egocentric, normalised feature vector. The trainer, the
//! evaluator and the SITL firmware all call this function, so they cannot
//! drift apart; and every blob stores [`OBS_SPEC_ID`], a hash of the feature
//! list below, so a network trained on another contract is refused at load.
//!
//! # Features
//!
//! `span` is [`crate::Arena::span_m`] (the longer arena side), `h_span` is
//! `h_max - h_min`, `fov` is the footprint half-width `z tan(theta)`. "The
//! target" is the detection this tick, else the last sighting moved into the
//! vehicle's current frame, else nothing (zeros). Every feature is finally
//! clamped to `[-FEATURE_LIMIT, FEATURE_LIMIT]`, and a NaN becomes 0, so the
//! vector is always finite whatever the sensors said.
//!
//! | index | name | value |
//! |---|---|---|
//! | 0, 1 | `target_dx`, `target_dy` | (target - uav).xy / span |
//! | 2 | `target_visible` | 1 if detected this tick, else 0 |
//! | 3 | `target_known` | 1 if ever seen since reset, else 0 |
//! | 4 | `staleness` | min(t_nv, T_NV_CAP) / T_NV_CAP; 1 if never seen |
//! | 5, 6 | `target_vx`, `target_vy` | velocity estimate / step_m (UAV speed units) |
//! | 7, 8 | `predicted_dx`, `predicted_dy` | (last seen + v t_nv - uav).xy / span |
//! | 9, 10 | `target_dx_fov`, `target_dy_fov` | (target - uav).xy / fov / FOV_REL_NORM |
//! | 11 | `altitude` | (z - h_min) / h_span |
//! | 12 | `fov_half_width` | fov / span |
//! | 13..=16 | `edge_west`, `edge_east`, `edge_south`, `edge_north` | distance to each arena edge / span (negative outside) |
//! | 17 + 6k .. | obstacle `k` of the `K_NEAREST` nearest by clearance | `present` (1/0), `dx`, `dy` (centre - uav) / span, `radius` / span, `clearance` (horizontal distance to the wall) / span, `top_above` (h - z) / h_span |
//!
//! Missing obstacles (fewer than `K_NEAREST` known) are all zeros, `present`
//! included. Obstacles with a non-finite field are skipped.

use crate::limits::{K_NEAREST, MAX_OBSTACLES};
use crate::perception::{Obstacle, Perception};
use crate::tracker::Tracker;

/// Features per described obstacle.
pub const OBSTACLE_FEATURES: usize = 6;

/// Index of the first obstacle feature.
pub const OBSTACLE_BASE: usize = 17;

/// Length of every observation vector.
pub const OBS_LEN: usize = OBSTACLE_BASE + K_NEAREST * OBSTACLE_FEATURES;

// A network's input layer holds one observation.
const _: () = assert!(OBS_LEN <= crate::limits::MAX_WIDTH);

/// Staleness saturates after this many ticks without a detection.
pub const T_NV_CAP: u32 = 32;

/// Footprint-relative target offsets are divided by this, so four footprints away reads 1.
pub const FOV_REL_NORM: f32 = 4.0;

/// Every feature is clamped to `[-FEATURE_LIMIT, FEATURE_LIMIT]`.
pub const FEATURE_LIMIT: f32 = 2.0;

/// The canonical text of the contract; [`OBS_SPEC_ID`] is its hash.
///
/// Any change to a feature, its order or its normalisation must change this
/// text (and so the id), which makes every older blob fail to load with
/// `SpecMismatch` instead of flying on misread inputs. The constants are
/// spelled out here; a unit test checks the text against them.
pub const OBS_SPEC: &str = "tfdqn-obs-v1;len=41;K_NEAREST=4;T_NV_CAP=32;FOV_REL_NORM=4;FEATURE_LIMIT=2;nan=0;\
0 target_dx (target-uav).x/span;1 target_dy (target-uav).y/span;2 target_visible;3 target_known;\
4 staleness min(t_nv,cap)/cap never=1;5 target_vx v.x/step;6 target_vy v.y/step;\
7 predicted_dx (last+v*t_nv-uav).x/span;8 predicted_dy;9 target_dx_fov rel.x/fov/4;10 target_dy_fov;\
11 altitude (z-h_min)/h_span;12 fov_half_width z*tan(theta)/span;13 edge_west;14 edge_east;15 edge_south;16 edge_north;\
17+6k obstacle by clearance asc ties lower index: present,dx/span,dy/span,radius/span,clearance/span,(h-z)/h_span;\
velocity smoothing 0.5";

/// FNV-1a, 32 bits: small, const, and enough to tell contracts apart.
pub const fn fnv1a32(bytes: &[u8]) -> u32 {
    let mut hash: u32 = 0x811c_9dc5;
    let mut i = 0;
    while i < bytes.len() {
        hash ^= bytes[i] as u32;
        hash = hash.wrapping_mul(0x0100_0193);
        i += 1;
    }
    hash
}

/// Id of this observation contract, stored in every blob.
pub const OBS_SPEC_ID: u32 = fnv1a32(OBS_SPEC.as_bytes());

/// Names of the features, index by index (for logs and `tfdqn inspect`).
pub const FEATURE_NAMES: [&str; OBS_LEN] = [
    "target_dx",
    "target_dy",
    "target_visible",
    "target_known",
    "staleness",
    "target_vx",
    "target_vy",
    "predicted_dx",
    "predicted_dy",
    "target_dx_fov",
    "target_dy_fov",
    "altitude",
    "fov_half_width",
    "edge_west",
    "edge_east",
    "edge_south",
    "edge_north",
    "obs0_present",
    "obs0_dx",
    "obs0_dy",
    "obs0_radius",
    "obs0_clearance",
    "obs0_top_above",
    "obs1_present",
    "obs1_dx",
    "obs1_dy",
    "obs1_radius",
    "obs1_clearance",
    "obs1_top_above",
    "obs2_present",
    "obs2_dx",
    "obs2_dy",
    "obs2_radius",
    "obs2_clearance",
    "obs2_top_above",
    "obs3_present",
    "obs3_dx",
    "obs3_dy",
    "obs3_radius",
    "obs3_clearance",
    "obs3_top_above",
];

/// One observation: [`OBS_LEN`] finite features in `[-FEATURE_LIMIT, FEATURE_LIMIT]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Observation(pub [f32; OBS_LEN]);

impl Observation {
    /// The features as a slice.
    pub fn as_slice(&self) -> &[f32] {
        &self.0
    }
}

/// Clamps a feature into range; NaN reads as 0 and infinities saturate.
fn sanitize(v: f32) -> f32 {
    if v.is_nan() {
        0.0
    } else {
        v.clamp(-FEATURE_LIMIT, FEATURE_LIMIT)
    }
}

/// Divides, reading a non-finite or tiny divisor as "no information" (0).
fn ratio(num: f32, den: f32) -> f32 {
    if den.is_finite() && den.abs() > 1e-6 {
        num / den
    } else {
        0.0
    }
}

/// Encodes what the vehicle knows into the network's input (see the module docs).
///
/// Call [`Tracker::update`] with the same perception first. Never panics and
/// always returns finite features, whatever the perception holds.
pub fn encode(p: &Perception, tracker: &Tracker) -> Observation {
    let mut f = [0.0f32; OBS_LEN];
    let span = p.arena.span_m();
    let h_span = p.vehicle.altitude_span_m();
    let [ux, uy, uz] = p.uav_m;
    let fov = p.vehicle.fov_half_width_m(uz);

    // The target: this tick's detection, else the last sighting moved into
    // the current frame (the vehicle may have moved since).
    let visible = tracker.visible() && p.target_from_uav_m.is_some();
    let seen_rel = match (visible, p.target_from_uav_m, tracker.last_seen()) {
        (true, Some(rel), _) => Some([rel[0], rel[1]]),
        (_, _, Some(s)) => Some([s.pos_m[0] - ux, s.pos_m[1] - uy]),
        _ => None,
    };
    let t_nv = tracker.t_nv(p.tick);
    if let Some([rx, ry]) = seen_rel {
        f[0] = rx / span;
        f[1] = ry / span;
        f[3] = 1.0;
        f[9] = ratio(rx, fov) / FOV_REL_NORM;
        f[10] = ratio(ry, fov) / FOV_REL_NORM;
    }
    f[2] = if visible { 1.0 } else { 0.0 };
    f[4] = match t_nv {
        Some(t) => t.min(T_NV_CAP) as f32 / T_NV_CAP as f32,
        None => 1.0,
    };
    let v = tracker.velocity_m_per_tick();
    f[5] = ratio(v[0], p.vehicle.step_m);
    f[6] = ratio(v[1], p.vehicle.step_m);
    if let (Some(s), Some(t)) = (tracker.last_seen(), t_nv) {
        // Dead reckoning from the last sighting; t_nv is capped so a target
        // lost long ago is not extrapolated across the map.
        let dt = t.min(T_NV_CAP) as f32;
        f[7] = (s.pos_m[0] + v[0] * dt - ux) / span;
        f[8] = (s.pos_m[1] + v[1] * dt - uy) / span;
    }
    f[11] = (uz - p.vehicle.h_min_m) / h_span;
    f[12] = fov / span;
    f[13] = (ux - p.arena.min_m[0]) / span;
    f[14] = (p.arena.max_m[0] - ux) / span;
    f[15] = (uy - p.arena.min_m[1]) / span;
    f[16] = (p.arena.max_m[1] - uy) / span;

    let nearest = nearest_obstacles(p);
    for (k, slot) in nearest.iter().enumerate() {
        let Some((clearance, o)) = slot else {
            continue;
        };
        let base = OBSTACLE_BASE + k * OBSTACLE_FEATURES;
        let feats = [
            1.0,
            (o.center_m[0] - ux) / span,
            (o.center_m[1] - uy) / span,
            o.radius_m / span,
            clearance / span,
            (o.height_m - uz) / h_span,
        ];
        for (dst, src) in f[base..base + OBSTACLE_FEATURES].iter_mut().zip(feats) {
            *dst = src;
        }
    }

    for v in f.iter_mut() {
        *v = sanitize(*v);
    }
    Observation(f)
}

/// The `K_NEAREST` finite obstacles with the smallest horizontal clearance,
/// ascending, ties to the lower index.
fn nearest_obstacles(p: &Perception) -> [Option<(f32, Obstacle)>; K_NEAREST] {
    let mut best: [Option<(f32, Obstacle)>; K_NEAREST] = [None; K_NEAREST];
    let [ux, uy, _] = p.uav_m;
    for o in p.obstacles.iter().take(MAX_OBSTACLES) {
        if !o.is_finite() {
            continue;
        }
        let dx = o.center_m[0] - ux;
        let dy = o.center_m[1] - uy;
        let clearance = libm::sqrtf(dx * dx + dy * dy) - o.radius_m;
        if clearance.is_nan() {
            // The vehicle's own position is not finite: nothing is "near".
            continue;
        }
        // Insertion into a sorted array of K; strict `<` keeps earlier
        // obstacles ahead on ties.
        let mut item = (clearance, *o);
        for slot in best.iter_mut() {
            match slot {
                None => {
                    *slot = Some(item);
                    break;
                }
                Some(cur) if item.0 < cur.0 => core::mem::swap(cur, &mut item),
                Some(_) => {}
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::{Arena, VehicleSpec};

    fn spec() -> VehicleSpec {
        VehicleSpec {
            step_m: 1.0,
            h_min_m: 10.0,
            h_max_m: 60.0,
            n_levels: 11,
            // tan(pi/4) = 1, so the footprint half-width equals the altitude.
            fov_half_angle_rad: core::f32::consts::FRAC_PI_4,
            margin_m: 0.0,
            hold_enabled: false,
        }
    }

    fn check(p: &Perception, tracker: &Tracker, expected: &[(usize, f32)]) {
        let obs = encode(p, tracker);
        for &(idx, want) in expected {
            let got = obs.0[idx];
            assert!(
                (got - want).abs() < 1e-5,
                "feature {idx} ({}) is {got}, expected {want}",
                FEATURE_NAMES[idx]
            );
        }
    }

    #[test]
    fn spec_text_matches_the_constants() {
        assert!(OBS_SPEC.contains(&format!("len={OBS_LEN};")));
        assert!(OBS_SPEC.contains(&format!("K_NEAREST={K_NEAREST};")));
        assert!(OBS_SPEC.contains(&format!("T_NV_CAP={T_NV_CAP};")));
        assert!(OBS_SPEC.contains(&format!("FOV_REL_NORM={FOV_REL_NORM};")));
        assert!(OBS_SPEC.contains(&format!("FEATURE_LIMIT={FEATURE_LIMIT};")));
        assert!(OBS_SPEC.contains(&format!("smoothing {}", crate::tracker::VELOCITY_SMOOTHING)));
        assert_eq!(OBS_LEN, 41);
    }

    #[test]
    fn spec_id_is_pinned() {
        // Changing the contract must be deliberate: update this value, bump
        // the contract text's version, and regenerate the golden blob.
        assert_eq!(fnv1a32(b""), 0x811c_9dc5);
        assert_eq!(fnv1a32(b"a"), 0xe40c_292c);
        assert_eq!(OBS_SPEC_ID, fnv1a32(OBS_SPEC.as_bytes()));
        assert_eq!(OBS_SPEC_ID, 0x1cf8_b0e3, "spec id is {OBS_SPEC_ID:#010x}");
    }

    #[test]
    fn visible_target_and_edges() {
        let mut p = Perception::new(5, [20.0, 30.0, 20.0], Arena::square(100.0), spec());
        p.target_from_uav_m = Some([10.0, -5.0, -20.0]);
        let mut t = Tracker::new();
        t.update(&p);
        check(
            &p,
            &t,
            &[
                (0, 0.1),
                (1, -0.05),
                (2, 1.0),
                (3, 1.0),
                (4, 0.0),
                (5, 0.0),
                (7, 0.1),
                (8, -0.05),
                // 10 m east at a 20 m footprint half-width: 0.5 / 4.
                (9, 0.125),
                (10, -0.0625),
                (11, 0.2),
                (12, 0.2),
                (13, 0.2),
                (14, 0.8),
                (15, 0.3),
                (16, 0.7),
                (17, 0.0),
            ],
        );
    }

    #[test]
    fn lost_target_is_remembered_in_the_current_frame() {
        let mut p = Perception::new(0, [20.0, 30.0, 20.0], Arena::square(100.0), spec());
        p.target_from_uav_m = Some([10.0, 0.0, -20.0]);
        let mut t = Tracker::new();
        t.update(&p);
        p.tick = 1;
        p.target_from_uav_m = Some([11.0, 0.0, -20.0]);
        t.update(&p);
        // Lost for 8 ticks while the vehicle moved 5 m east.
        p.tick = 9;
        p.uav_m = [25.0, 30.0, 20.0];
        p.target_from_uav_m = None;
        t.update(&p);
        check(
            &p,
            &t,
            &[
                (0, 0.06),
                (2, 0.0),
                (3, 1.0),
                (4, 8.0 / 32.0),
                (5, 1.0),
                (6, 0.0),
                // Last seen at x = 31, moving 1 m per tick for 8 ticks: 39 - 25.
                (7, 0.14),
            ],
        );
    }

    #[test]
    fn never_seen_target() {
        let p = Perception::new(3, [50.0, 50.0, 10.0], Arena::square(100.0), spec());
        let mut t = Tracker::new();
        t.update(&p);
        check(
            &p,
            &t,
            &[(0, 0.0), (2, 0.0), (3, 0.0), (4, 1.0), (7, 0.0), (11, 0.0)],
        );
    }

    #[test]
    fn nearest_obstacles_by_clearance() {
        let mut p = Perception::new(0, [50.0, 50.0, 20.0], Arena::square(100.0), spec());
        // Far and small, near and big, a broken one, a middle one.
        p.push_obstacle(Obstacle::new(90.0, 50.0, 2.0, 10.0))
            .unwrap();
        p.push_obstacle(Obstacle::new(50.0, 70.0, 10.0, 40.0))
            .unwrap();
        p.push_obstacle(Obstacle::new(f32::NAN, 0.0, 1.0, 1.0))
            .unwrap();
        p.push_obstacle(Obstacle::new(30.0, 50.0, 5.0, 20.0))
            .unwrap();
        let t = Tracker::new();
        let b0 = OBSTACLE_BASE;
        let b1 = b0 + OBSTACLE_FEATURES;
        let b2 = b1 + OBSTACLE_FEATURES;
        let b3 = b2 + OBSTACLE_FEATURES;
        check(
            &p,
            &t,
            &[
                // Clearance 10: the big one to the north.
                (b0, 1.0),
                (b0 + 1, 0.0),
                (b0 + 2, 0.2),
                (b0 + 3, 0.1),
                (b0 + 4, 0.1),
                (b0 + 5, 0.4),
                // Clearance 15: the one to the west, its top at our altitude.
                (b1 + 1, -0.2),
                (b1 + 4, 0.15),
                (b1 + 5, 0.0),
                // Clearance 38: the far one.
                (b2, 1.0),
                (b2 + 4, 0.38),
                // Only three are finite.
                (b3, 0.0),
                (b3 + 4, 0.0),
            ],
        );
    }

    #[test]
    fn extreme_inputs_stay_finite_and_bounded() {
        let mut p = Perception::new(
            u32::MAX,
            [f32::NAN, f32::INFINITY, -1e30],
            Arena::square(f32::NAN),
            spec(),
        );
        p.target_from_uav_m = Some([f32::INFINITY, f32::NEG_INFINITY, f32::NAN]);
        p.vehicle.fov_half_angle_rad = f32::NAN;
        p.push_obstacle(Obstacle::new(1e38, -1e38, f32::INFINITY, 1.0))
            .unwrap();
        let mut t = Tracker::new();
        t.update(&p);
        let obs = encode(&p, &t);
        assert!(obs
            .0
            .iter()
            .all(|v| v.is_finite() && v.abs() <= FEATURE_LIMIT));
    }
}
