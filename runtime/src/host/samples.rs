//! Synthetic observations for calibration, tests and benches: short random
//! episodes in paper-like arenas, encoded by the runtime's own [`encode`].

use crate::observation::{encode, Context, Observation};
use crate::perception::{Arena, Obstacle, Perception, VehicleSpec};
use crate::tracker::Tracker;

use super::SplitMix64;

fn vehicle(rng: &mut SplitMix64, hold: bool) -> VehicleSpec {
    let h_min = rng.range_f32(1.0, 20.0);
    VehicleSpec {
        step_m: rng.range_f32(1.0, 5.0),
        h_min_m: h_min,
        h_max_m: h_min + rng.range_f32(10.0, 50.0),
        n_levels: 5 + rng.below(16) as u16,
        fov_half_angle_rad: rng.range_f32(30.0, 45.0).to_radians(),
        margin_m: rng.range_f32(0.0, 5.0),
        hold_enabled: hold,
    }
}

/// Observations of short random episodes in paper-like arenas: a target on a
/// random walk, a vehicle on a random walk, detections when the target is in
/// the footprint, 2 to 7 buildings. Used for calibration, tests and benches.
pub fn sample_observations(seed: u64, n: usize) -> Vec<Observation> {
    sample_perceptions(seed, n)
        .into_iter()
        .map(|(_, obs)| obs)
        .collect()
}

/// Like [`sample_observations`], also returning each perception.
pub fn sample_perceptions(seed: u64, n: usize) -> Vec<(Perception, Observation)> {
    const EPISODE: usize = 24;
    let mut rng = SplitMix64::new(seed);
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let side = rng.range_f32(100.0, 200.0);
        let hold = rng.next_f32() < 0.5;
        let spec = vehicle(&mut rng, hold);
        let mut uav = [rng.range_f32(0.0, side), rng.range_f32(0.0, side)];
        let mut level = rng.below(usize::from(spec.n_levels));
        let mut target = [rng.range_f32(0.0, side), rng.range_f32(0.0, side)];
        let heading = rng.below(4);
        let mut obstacles = heapless::Vec::new();
        for _ in 0..2 + rng.below(6) {
            let _ = obstacles.push(Obstacle::new(
                rng.range_f32(0.0, side),
                rng.range_f32(0.0, side),
                rng.range_f32(2.5, 10.0),
                rng.range_f32(1.0, 50.0),
            ));
        }
        let mut tracker = Tracker::new();
        let mut prev: Option<[f32; 3]> = None;
        for tick in 0..EPISODE as u32 {
            let alt = spec.h_min_m + spec.level_step_m() * level as f32;
            let rel = [target[0] - uav[0], target[1] - uav[1], -alt];
            let half = spec.fov_half_width_m(alt);
            let seen = rel[0].abs() <= half && rel[1].abs() <= half && rng.next_f32() < 0.9;
            let mut p = Perception::new(tick, [uav[0], uav[1], alt], Arena::square(side), spec);
            p.obstacles = obstacles.clone();
            // Half the episodes start near the target, so detections are common.
            p.target_from_uav_m = seen.then_some(rel);
            tracker.update(&p);
            // Contract v2's own motion, from the last tick's position; no
            // draw of the generator, so v1's features stay as they were.
            let here = p.uav_m;
            let ctx = Context {
                velocity_m_per_tick: prev.map(|q| [0, 1, 2].map(|i| here[i] - q[i])),
                last_setpoint_m: prev.map(|_| here),
                belief: None,
            };
            prev = Some(here);
            let obs = encode(&p, &tracker, &ctx);
            out.push((p, obs));
            if out.len() == n {
                break;
            }
            let d =
                [[0.0, 1.0], [0.0, -1.0], [-1.0, 0.0], [1.0, 0.0]][(heading + rng.below(2)) % 4];
            target = [target[0] + d[0], target[1] + d[1]];
            match rng.below(6) {
                0 => uav[1] += spec.step_m,
                1 => uav[1] -= spec.step_m,
                2 => uav[0] -= spec.step_m,
                3 => uav[0] += spec.step_m,
                4 => level = (level + 1).min(usize::from(spec.n_levels) - 1),
                _ => level = level.saturating_sub(1),
            }
            // Pull the vehicle towards the target now and then, as a tracker would.
            if rng.next_f32() < 0.3 {
                uav = [0.5 * (uav[0] + target[0]), 0.5 * (uav[1] + target[1])];
            }
        }
    }
    out
}

/// The shield's worst case, for benches: episodes of consecutive ticks with
/// [`crate::MAX_OBSTACLES`] buildings taller than the ceiling on a ring 6 to
/// 9 m around the vehicle, half of them moving at 0.3 to 0.5 m per tick, so
/// that every move ends near a moving one and is checked for a way out.
pub fn crowded_perceptions(seed: u64, n: usize) -> Vec<Perception> {
    const EPISODE: u32 = 32;
    let mut rng = SplitMix64::new(seed);
    let spec = VehicleSpec {
        step_m: 2.0,
        h_min_m: 5.0,
        h_max_m: 40.0,
        n_levels: 8,
        fov_half_angle_rad: 30f32.to_radians(),
        margin_m: 0.0,
        hold_enabled: false,
    };
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let ring: Vec<([f32; 2], [f32; 2], f32, f32)> = (0..crate::MAX_OBSTACLES)
            .map(|k| {
                let angle = k as f32 / crate::MAX_OBSTACLES as f32 * core::f32::consts::TAU;
                let dist = rng.range_f32(6.0, 9.0);
                let center = [50.0 + dist * angle.cos(), 50.0 + dist * angle.sin()];
                let v = if k % 2 == 0 {
                    let speed = rng.range_f32(0.3, 0.5);
                    let heading = rng.range_f32(0.0, core::f32::consts::TAU);
                    [speed * heading.cos(), speed * heading.sin()]
                } else {
                    [0.0; 2]
                };
                (
                    center,
                    v,
                    rng.range_f32(1.0, 2.0),
                    rng.range_f32(45.0, 60.0),
                )
            })
            .collect();
        for tick in 0..EPISODE {
            if out.len() == n {
                break;
            }
            let t = tick as f32;
            let mut p = Perception::new(tick, [50.0, 50.0, 20.0], Arena::square(100.0), spec);
            for (c, v, r, h) in &ring {
                // Cannot fail: the ring holds MAX_OBSTACLES.
                let _ = p.push_obstacle(Obstacle::new(c[0] + v[0] * t, c[1] + v[1] * t, *r, *h));
            }
            out.push(p);
        }
    }
    out
}
