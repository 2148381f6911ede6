//! The observation contracts: the one definition of what the network sees.
//!
//! [`encode`] turns a [`Perception`], the [`Tracker`] memory and the
//! pilot's [`Context`] into a fixed-length, egocentric, normalised feature
//! vector. The trainer, the evaluator and the SITL firmware all call this
//! function, so they cannot drift apart; and every blob stores its
//! contract's id ([`Contract::id`], a hash of the contract's text), so a
//! network trained on a contract this runtime does not know is refused at
//! load.
//!
//! Two contracts are flown. [`Contract::V2`] is [`Contract::V1`] with
//! features appended, so [`encode`] always fills the longer vector
//! ([`OBS_LEN`]) and a network reads the first [`Contract::len`] of them:
//! a v1 blob sees exactly what it was trained on, and the v1 blobs shipped
//! before v2 keep flying while the fleet is retrained (docs/observation.md).
//!
//! # Features
//!
//! `span` is [`crate::Arena::span_m`] (the longer arena side), `h_span` is
//! `h_max - h_min`, `fov` is the footprint half-width `z tan(theta)`, `step`
//! the horizontal move and `level` the height level's step. "The target"
//! is the detection this tick, else the last sighting moved into the
//! vehicle's current frame, else nothing (zeros). Every feature is finally
//! clamped to `[-FEATURE_LIMIT, FEATURE_LIMIT]`, and a NaN becomes 0, so the
//! vector is always finite whatever the sensors said.
//!
//! Contract v1, indices 0 to 40:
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
//! Contract v2 appends, indices 41 to 59: the vehicle's own motion (which a
//! multicopter carries from tick to tick and the hop does not), the
//! road-map belief's summary (the memory of where a lost target can be)
//! and each described obstacle's nearest wall point (which also describes
//! a footprint that is no circle):
//!
//! | index | name | value |
//! |---|---|---|
//! | 41, 42, 43 | `own_vx`, `own_vy`, `own_vz` | position change since the last decision, per tick, xy / step, z / level; 0 at the first |
//! | 44, 45, 46 | `lag_dx`, `lag_dy`, `lag_dz` | (last move's setpoint - uav), xy / step, z / level; 0 at the first |
//! | 47 | `belief_present` | 1 with a road-map belief, else 0 (and 48..=51 are 0) |
//! | 48 | `belief_in_view` | the belief's mass inside the footprint |
//! | 49, 50 | `belief_goal_dx`, `belief_goal_dy` | (search goal - uav).xy / span; 0 before the first sighting |
//! | 51 | `belief_spread` | the belief's RMS distance from its mean / span |
//! | 52 + 2k, 53 + 2k | obstacle `k` (the v1 block's order) | (nearest wall point - uav).xy / span |
//!
//! Missing obstacles (fewer than `K_NEAREST` known) are all zeros, `present`
//! included. Obstacles with a non-finite field are skipped.

use crate::limits::{K_NEAREST, MAX_OBSTACLES};
use crate::perception::{Obstacle, Perception};
use crate::tracker::Tracker;

/// Features per described obstacle in the v1 block.
pub const OBSTACLE_FEATURES: usize = 6;

/// Index of the first obstacle feature.
pub const OBSTACLE_BASE: usize = 17;

/// Length of contract v1's observation.
pub const V1_LEN: usize = OBSTACLE_BASE + K_NEAREST * OBSTACLE_FEATURES;

/// Index of the first own-motion feature (v2).
pub const MOTION_BASE: usize = V1_LEN;

/// Index of the first belief feature (v2).
pub const BELIEF_BASE: usize = MOTION_BASE + 6;

/// Index of the first nearest-wall-point feature (v2).
pub const WALL_POINT_BASE: usize = BELIEF_BASE + 5;

/// Length of contract v2's observation.
pub const V2_LEN: usize = WALL_POINT_BASE + 2 * K_NEAREST;

/// Length of every encoded vector: the longest contract's. A network reads
/// the first [`Contract::len`] features.
pub const OBS_LEN: usize = V2_LEN;

// A network's input layer holds one observation.
const _: () = assert!(OBS_LEN <= crate::limits::MAX_WIDTH);

/// Staleness saturates after this many ticks without a detection.
pub const T_NV_CAP: u32 = 32;

/// Footprint-relative target offsets are divided by this, so four footprints away reads 1.
pub const FOV_REL_NORM: f32 = 4.0;

/// Every feature is clamped to `[-FEATURE_LIMIT, FEATURE_LIMIT]`.
pub const FEATURE_LIMIT: f32 = 2.0;

/// The canonical text of contract v1; [`Contract::id`] is its hash.
///
/// Any change to a feature, its order or its normalisation must change a
/// contract's text (and so its id), which makes every older blob fail to
/// load with `SpecMismatch` instead of flying on misread inputs. The
/// constants are spelled out here; a unit test checks the text against
/// them.
const V1_SPEC: &str = "tfdqn-obs-v1;len=41;K_NEAREST=4;T_NV_CAP=32;FOV_REL_NORM=4;FEATURE_LIMIT=2;nan=0;\
0 target_dx (target-uav).x/span;1 target_dy (target-uav).y/span;2 target_visible;3 target_known;\
4 staleness min(t_nv,cap)/cap never=1;5 target_vx v.x/step;6 target_vy v.y/step;\
7 predicted_dx (last+v*t_nv-uav).x/span;8 predicted_dy;9 target_dx_fov rel.x/fov/4;10 target_dy_fov;\
11 altitude (z-h_min)/h_span;12 fov_half_width z*tan(theta)/span;13 edge_west;14 edge_east;15 edge_south;16 edge_north;\
17+6k obstacle by clearance asc ties lower index: present,dx/span,dy/span,radius/span,clearance/span,(h-z)/h_span;\
velocity smoothing 0.5";

/// The canonical text of contract v2: v1's, then what it appends.
const V2_SPEC: &str = "tfdqn-obs-v2;len=60;v1 features 0-40 as tfdqn-obs-v1 (its id 0x1cf8b0e3);\
41 own_vx (uav-prev_uav).x/ticks/step;42 own_vy;43 own_vz .z/ticks/level;first=0;\
44 lag_dx (last_setpoint-uav).x/step;45 lag_dy;46 lag_dz .z/level;first=0;\
47 belief_present;48 belief_in_view mass |q-uav|<=fov per axis;49 belief_goal_dx (goal-uav).x/span;50 belief_goal_dy;\
51 belief_spread rms/span;none=0;\
52+2k obstacle k of the v1 block: nearest wall point (c+r(u-c)/|u-c|-u).xy/span";

/// The contracts' ids, hashed once at compile time.
const V1_ID: u32 = fnv1a32(V1_SPEC.as_bytes());
const V2_ID: u32 = fnv1a32(V2_SPEC.as_bytes());

/// An observation contract: which features a network reads.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Contract {
    /// The paper's world: the target, the vehicle's place and the obstacles.
    #[default]
    V1,
    /// v1, the vehicle's own motion, the road-map belief and the
    /// obstacles' nearest wall points.
    V2,
}

impl Contract {
    /// Every contract this runtime flies, oldest first.
    pub const ALL: [Contract; 2] = [Contract::V1, Contract::V2];

    /// Its canonical text.
    pub const fn spec(self) -> &'static str {
        match self {
            Contract::V1 => V1_SPEC,
            Contract::V2 => V2_SPEC,
        }
    }

    /// Its id, stored in every blob: the hash of [`Contract::spec`].
    pub const fn id(self) -> u32 {
        match self {
            Contract::V1 => V1_ID,
            Contract::V2 => V2_ID,
        }
    }

    /// How many features a network on it reads (the first of [`OBS_LEN`]).
    #[allow(
        clippy::len_without_is_empty,
        reason = "no contract is empty, so there is no `is_empty` to go with it"
    )]
    pub const fn len(self) -> usize {
        match self {
            Contract::V1 => V1_LEN,
            Contract::V2 => V2_LEN,
        }
    }

    /// Its short name: `v1` or `v2` (what a training config says).
    pub const fn name(self) -> &'static str {
        match self {
            Contract::V1 => "v1",
            Contract::V2 => "v2",
        }
    }

    /// The contract with id `id`, if this runtime knows it.
    pub fn from_id(id: u32) -> Option<Contract> {
        Contract::ALL.into_iter().find(|c| c.id() == id)
    }

    /// The contract whose networks read `len` features, if any.
    pub fn of_len(len: usize) -> Option<Contract> {
        Contract::ALL.into_iter().find(|c| c.len() == len)
    }

    /// The contract named `name` (`v1`, `v2`), if any.
    pub fn from_name(name: &str) -> Option<Contract> {
        Contract::ALL.into_iter().find(|c| c.name() == name)
    }

    /// The names of its features, index by index.
    pub fn feature_names(self) -> &'static [&'static str] {
        &FEATURE_NAMES[..self.len()]
    }
}

impl core::fmt::Display for Contract {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "observation contract {} ({:#010x})",
            self.name(),
            self.id()
        )
    }
}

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

/// Names of the features, index by index (for logs and `tfdqn inspect`);
/// each contract's are the first [`Contract::len`].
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
    "own_vx",
    "own_vy",
    "own_vz",
    "lag_dx",
    "lag_dy",
    "lag_dz",
    "belief_present",
    "belief_in_view",
    "belief_goal_dx",
    "belief_goal_dy",
    "belief_spread",
    "obs0_wall_dx",
    "obs0_wall_dy",
    "obs1_wall_dx",
    "obs1_wall_dy",
    "obs2_wall_dx",
    "obs2_wall_dy",
    "obs3_wall_dx",
    "obs3_wall_dy",
];

/// What a road-map belief says of the target, as v2 encodes it
/// (`crate::belief::Belief::summary`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BeliefSummary {
    /// The probability mass inside the footprint, 0 to 1.
    pub mass_in_view: f32,
    /// Where the belief would search (`Belief::search_goal`), metres;
    /// `None` before the first sighting.
    pub goal_m: Option<[f32; 2]>,
    /// The RMS distance of the mass from its mean, metres.
    pub spread_m: f32,
}

/// What the vehicle knows beyond one perception and its target memory:
/// contract v2's own motion and belief, which the pilot keeps
/// (`crate::Pilot`). `Context::default()` knows nothing, and reads as
/// zeros.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Context {
    /// The position change since the previous decision, metres per tick.
    pub velocity_m_per_tick: Option<[f32; 3]>,
    /// Where the last move asked the vehicle to go, metres.
    pub last_setpoint_m: Option<[f32; 3]>,
    /// The road-map belief, when the vehicle has one.
    pub belief: Option<BeliefSummary>,
}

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

/// Encodes what the vehicle knows into the network's input, every
/// contract's features (see the module docs).
///
/// Call [`Tracker::update`] with the same perception first. Never panics and
/// always returns finite features, whatever the perception holds.
pub fn encode(p: &Perception, tracker: &Tracker, ctx: &Context) -> Observation {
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
        let [wx, wy] = nearest_wall_point(o, [ux, uy]);
        f[WALL_POINT_BASE + 2 * k] = (wx - ux) / span;
        f[WALL_POINT_BASE + 2 * k + 1] = (wy - uy) / span;
    }

    // v2: the vehicle's own motion.
    let step = p.vehicle.step_m;
    let level = p.vehicle.level_step_m();
    let per_axis = |d: [f32; 3]| [ratio(d[0], step), ratio(d[1], step), ratio(d[2], level)];
    if let Some(v) = ctx.velocity_m_per_tick {
        f[MOTION_BASE..MOTION_BASE + 3].copy_from_slice(&per_axis(v));
    }
    if let Some(sp) = ctx.last_setpoint_m {
        let lag = [sp[0] - ux, sp[1] - uy, sp[2] - uz];
        f[MOTION_BASE + 3..MOTION_BASE + 6].copy_from_slice(&per_axis(lag));
    }
    // v2: the road-map belief.
    if let Some(b) = ctx.belief {
        f[BELIEF_BASE] = 1.0;
        f[BELIEF_BASE + 1] = b.mass_in_view;
        if let Some([gx, gy]) = b.goal_m {
            f[BELIEF_BASE + 2] = (gx - ux) / span;
            f[BELIEF_BASE + 3] = (gy - uy) / span;
        }
        f[BELIEF_BASE + 4] = b.spread_m / span;
    }

    for v in f.iter_mut() {
        *v = sanitize(*v);
    }
    Observation(f)
}

/// The point of `o`'s wall nearest to `at` horizontally (its centre for a
/// vehicle exactly over it).
fn nearest_wall_point(o: &Obstacle, at: [f32; 2]) -> [f32; 2] {
    let dx = at[0] - o.center_m[0];
    let dy = at[1] - o.center_m[1];
    let d = libm::sqrtf(dx * dx + dy * dy);
    let s = ratio(o.radius_m, d);
    [o.center_m[0] + dx * s, o.center_m[1] + dy * s]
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
        let obs = encode(p, tracker, &Context::default());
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
        let v1 = Contract::V1.spec();
        assert!(v1.contains(&format!("len={V1_LEN};")));
        assert!(v1.contains(&format!("K_NEAREST={K_NEAREST};")));
        assert!(v1.contains(&format!("T_NV_CAP={T_NV_CAP};")));
        assert!(v1.contains(&format!("FOV_REL_NORM={FOV_REL_NORM};")));
        assert!(v1.contains(&format!("FEATURE_LIMIT={FEATURE_LIMIT};")));
        assert!(v1.contains(&format!("smoothing {}", crate::tracker::VELOCITY_SMOOTHING)));
        assert_eq!(V1_LEN, 41);
        let v2 = Contract::V2.spec();
        assert!(v2.contains(&format!("len={V2_LEN};")));
        assert!(v2.contains(&format!("(its id {:#010x})", Contract::V1.id())));
        assert!(v2.contains(&format!("{MOTION_BASE} own_vx")));
        assert!(v2.contains(&format!("{BELIEF_BASE} belief_present")));
        assert!(v2.contains(&format!("{WALL_POINT_BASE}+2k obstacle")));
        assert_eq!((V2_LEN, OBS_LEN), (60, 60));
        for c in Contract::ALL {
            assert_eq!(Contract::from_id(c.id()), Some(c));
            assert_eq!(Contract::of_len(c.len()), Some(c));
            assert_eq!(Contract::from_name(c.name()), Some(c));
            assert_eq!(c.feature_names().len(), c.len());
        }
    }

    #[test]
    fn spec_ids_are_pinned() {
        // Changing a contract must be deliberate: update its value, bump
        // the contract text's version, and regenerate the golden blob.
        assert_eq!(fnv1a32(b""), 0x811c_9dc5);
        assert_eq!(fnv1a32(b"a"), 0xe40c_292c);
        assert_eq!(
            Contract::V1.id(),
            0x1cf8_b0e3,
            "v1 id is {:#010x}",
            Contract::V1.id()
        );
        let v2 = Contract::V2.id();
        assert_eq!(v2, 0x9892_7cb9, "v2 id is {v2:#010x}");
    }

    #[test]
    fn v2_reads_the_pilots_memory_and_leaves_v1_as_it_was() {
        let mut p = Perception::new(5, [20.0, 30.0, 20.0], Arena::square(100.0), spec());
        p.push_obstacle(Obstacle::new(50.0, 70.0, 10.0, 40.0))
            .unwrap();
        let mut t = Tracker::new();
        t.update(&p);
        let ctx = Context {
            velocity_m_per_tick: Some([1.0, -0.5, 5.0]),
            last_setpoint_m: Some([21.0, 30.0, 25.0]),
            belief: Some(BeliefSummary {
                mass_in_view: 0.25,
                goal_m: Some([40.0, 10.0]),
                spread_m: 8.0,
            }),
        };
        let bare = encode(&p, &t, &Context::default());
        let full = encode(&p, &t, &ctx);
        assert_eq!(
            bare.0[..V1_LEN],
            full.0[..V1_LEN],
            "v1's features ignore the context"
        );
        // The level step is 5 m (11 levels over 10-60 m).
        check(
            &p,
            &t,
            &[
                (MOTION_BASE, 0.0),
                (BELIEF_BASE, 0.0),
                (BELIEF_BASE + 4, 0.0),
            ],
        );
        let want = [
            (MOTION_BASE, 1.0),
            (MOTION_BASE + 1, -0.5),
            (MOTION_BASE + 2, 1.0),
            (MOTION_BASE + 3, 1.0),
            (MOTION_BASE + 4, 0.0),
            (MOTION_BASE + 5, 1.0),
            (BELIEF_BASE, 1.0),
            (BELIEF_BASE + 1, 0.25),
            (BELIEF_BASE + 2, 0.2),
            (BELIEF_BASE + 3, -0.2),
            (BELIEF_BASE + 4, 0.08),
        ];
        for (idx, v) in want {
            assert!(
                (full.0[idx] - v).abs() < 1e-6,
                "{} is {}",
                FEATURE_NAMES[idx],
                full.0[idx]
            );
        }
        // The wall point of the building 50 m off at (30, 40), radius 10:
        // (30, 40) * (1 - 10/50) = (24, 32) from the vehicle.
        assert!((full.0[WALL_POINT_BASE] - 0.24).abs() < 1e-6);
        assert!((full.0[WALL_POINT_BASE + 1] - 0.32).abs() < 1e-6);
        assert_eq!(full.0[WALL_POINT_BASE + 2], 0.0, "no second obstacle");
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
        let obs = encode(&p, &t, &Context::default());
        assert!(obs
            .0
            .iter()
            .all(|v| v.is_finite() && v.abs() <= FEATURE_LIMIT));
    }
}
