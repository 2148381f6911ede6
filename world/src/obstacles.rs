//! Buildings: static or slowly moving cylinders, and a seeded layout generator.

use nalgebra::Vector2;

use crate::geometry::Cylinder;
use crate::rng::Rng;

/// A building. A dynamic one slides from `base.center` to `moves_to` and back
/// (the paper's "plausibly dynamic obstacles").
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Obstacle {
    /// The cylinder at tick 0.
    pub base: Cylinder,
    /// The far end of its track, if it moves.
    pub moves_to: Option<Vector2<f64>>,
    /// Its speed along the track, metres per tick.
    pub speed: f64,
}

impl Obstacle {
    /// A building that never moves.
    pub fn fixed(base: Cylinder) -> Obstacle {
        Obstacle {
            base,
            moves_to: None,
            speed: 0.0,
        }
    }

    /// Whether it moves.
    pub fn is_dynamic(&self) -> bool {
        self.moves_to.is_some() && self.speed > 0.0
    }

    /// The cylinder at tick `tick`: a triangle wave along the track, a pure
    /// function of time so that replays and resets need no state.
    pub fn at(&self, tick: u32) -> Cylinder {
        self.at_time(f64::from(tick))
    }

    /// The building `ticks` (not necessarily whole) after the episode began.
    pub fn at_time(&self, ticks: f64) -> Cylinder {
        let Some(end) = self.moves_to else {
            return self.base;
        };
        let track = end - self.base.center;
        let len = track.norm();
        if len < 1e-9 || self.speed <= 0.0 {
            return self.base;
        }
        let travelled = (ticks * self.speed) % (2.0 * len);
        let along = if travelled <= len {
            travelled
        } else {
            2.0 * len - travelled
        };
        Cylinder {
            center: self.base.center + track * (along / len),
            ..self.base
        }
    }
}

/// Constraints for random layouts.
#[derive(Clone, Debug, PartialEq)]
pub struct LayoutSpec {
    /// Number of buildings.
    pub n: usize,
    /// Radius range, metres (the paper: 2.5-10).
    pub radius_m: (f64, f64),
    /// Height range, metres (the paper: 1-50).
    pub height_m: (f64, f64),
    /// No building comes nearer than this to the start point, metres.
    pub keep_out_m: f64,
    /// Minimum gap between two buildings' footprints, metres.
    pub min_gap_m: f64,
    /// Share of buildings that move.
    pub dynamic_fraction: f64,
    /// Speed of the moving ones, metres per tick.
    pub dynamic_speed: f64,
    /// Length of their tracks, metres.
    pub dynamic_track_m: f64,
}

/// Candidate buildings [`random_layout`] draws before it gives up.
pub const LAYOUT_ATTEMPTS: u32 = 10_000;

/// Why a random layout could not be drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LayoutError {
    /// How many buildings were placed before the attempts ran out.
    pub placed: usize,
    /// How many were asked for.
    pub wanted: usize,
    /// The candidates drawn before giving up.
    pub attempts: u32,
}

impl std::fmt::Display for LayoutError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "could place only {} of {} buildings without overlaps in {} attempts",
            self.placed, self.wanted, self.attempts
        )
    }
}

impl std::error::Error for LayoutError {}

/// Draw a layout in `[0, side]^2` that keeps out of `keep_out_m` around
/// `start` and never overlaps (tracks of moving buildings included), in at
/// most [`LAYOUT_ATTEMPTS`] candidates. On success, the candidates it drew.
pub fn random_layout(
    spec: &LayoutSpec,
    side_m: f64,
    start: Vector2<f64>,
    rng: &mut Rng,
    out: &mut Vec<Obstacle>,
) -> Result<u32, LayoutError> {
    random_layout_within(spec, side_m, start, rng, out, LAYOUT_ATTEMPTS)
}

/// [`random_layout`] with at most `budget` candidates. The candidates are
/// the same whatever the budget, so a draw that succeeds within one budget
/// gives the same layout within any larger one.
pub fn random_layout_within(
    spec: &LayoutSpec,
    side_m: f64,
    start: Vector2<f64>,
    rng: &mut Rng,
    out: &mut Vec<Obstacle>,
    budget: u32,
) -> Result<u32, LayoutError> {
    out.clear();
    let mut attempts = 0;
    while out.len() < spec.n {
        if attempts == budget {
            return Err(LayoutError {
                placed: out.len(),
                wanted: spec.n,
                attempts,
            });
        }
        attempts += 1;
        let r = rng.range_f64(spec.radius_m.0, spec.radius_m.1);
        let h = rng.range_f64(spec.height_m.0, spec.height_m.1);
        let c = Vector2::new(rng.range_f64(r, side_m - r), rng.range_f64(r, side_m - r));
        let moves_to = if rng.chance(spec.dynamic_fraction) {
            let angle = rng.range_f64(0.0, core::f64::consts::TAU);
            let end = c + Vector2::new(angle.cos(), angle.sin()) * spec.dynamic_track_m;
            let inside = end.x >= r && end.x <= side_m - r && end.y >= r && end.y <= side_m - r;
            if !inside {
                continue;
            }
            Some(end)
        } else {
            None
        };
        let candidate = Obstacle {
            base: Cylinder {
                center: c,
                radius_m: r,
                height_m: h,
            },
            moves_to,
            speed: if moves_to.is_some() {
                spec.dynamic_speed
            } else {
                0.0
            },
        };
        let clear_of_start = segment_distance(&start, &candidate) > r + spec.keep_out_m;
        let clear_of_others = out
            .iter()
            .all(|o| track_gap(o, &candidate) > o.base.radius_m + r + spec.min_gap_m);
        if clear_of_start && clear_of_others {
            out.push(candidate);
        }
    }
    Ok(attempts)
}

/// The most buildings of `spec` that could ever stand in an arena of side
/// `side_m`, whatever the draw: a necessary condition, not a sufficient one.
///
/// Two buildings' centres stay more than `r_i + r_j + min_gap_m` apart, so
/// disks of radius `rho = radius_min + min_gap_m / 2` around the centres are
/// disjoint, and each lies inside the square of side `side_m + min_gap_m`
/// (a centre keeps its own radius from the edge). Fejes Tóth's bound for
/// congruent disks in a convex polygon of at most six sides gives at most
/// `area / (2 sqrt(3) rho^2)` of them.
pub fn packing_bound(spec: &LayoutSpec, side_m: f64) -> usize {
    let rho = spec.radius_m.0 + 0.5 * spec.min_gap_m;
    let square = side_m + spec.min_gap_m;
    let most = square * square / (2.0 * 3f64.sqrt() * rho * rho);
    // Validation has bounded the radius below and the side above; the
    // float-to-int cast saturates regardless.
    most.floor() as usize
}

/// The track of a (possibly moving) building as a segment.
fn track(o: &Obstacle) -> (Vector2<f64>, Vector2<f64>) {
    (o.base.center, o.moves_to.unwrap_or(o.base.center))
}

fn point_segment(p: &Vector2<f64>, a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    let d = b - a;
    let dd = d.norm_squared();
    let t = if dd < 1e-18 {
        0.0
    } else {
        ((p - a).dot(&d) / dd).clamp(0.0, 1.0)
    };
    (p - (a + d * t)).norm()
}

fn segment_distance(p: &Vector2<f64>, o: &Obstacle) -> f64 {
    let (a, b) = track(o);
    point_segment(p, a, b)
}

/// Smallest distance between the centres' tracks of two buildings (a
/// conservative bound: it ignores that they move in step).
fn track_gap(x: &Obstacle, y: &Obstacle) -> f64 {
    let (a, b) = track(x);
    let (c, d) = track(y);
    // Two 2D segments: if they cross the gap is zero; otherwise the minimum is at an endpoint.
    let cross = |o: Vector2<f64>, p: Vector2<f64>, q: Vector2<f64>| (p - o).perp(&(q - o));
    let intersect = cross(a, b, c) * cross(a, b, d) < 0.0 && cross(c, d, a) * cross(c, d, b) < 0.0;
    if intersect {
        return 0.0;
    }
    point_segment(&a, c, d)
        .min(point_segment(&b, c, d))
        .min(point_segment(&c, a, b))
        .min(point_segment(&d, a, b))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(n: usize) -> LayoutSpec {
        LayoutSpec {
            n,
            radius_m: (2.5, 10.0),
            height_m: (1.0, 50.0),
            keep_out_m: 10.0,
            min_gap_m: 1.0,
            dynamic_fraction: 0.3,
            dynamic_speed: 0.1,
            dynamic_track_m: 10.0,
        }
    }

    #[test]
    fn layouts_meet_their_constraints() {
        let start = Vector2::new(50.0, 50.0);
        for seed in 0..200 {
            let mut rng = Rng::new(seed);
            let mut out = Vec::new();
            random_layout(&spec(7), 100.0, start, &mut rng, &mut out).unwrap();
            assert_eq!(out.len(), 7);
            for (i, o) in out.iter().enumerate() {
                let c = o.base;
                assert!((2.5..10.0).contains(&c.radius_m) && (1.0..50.0).contains(&c.height_m));
                for tick in [0, 37, 100, 250] {
                    let now = o.at(tick);
                    assert!(
                        (now.center - start).norm() > c.radius_m + 10.0 - 1e-9,
                        "keep-out, seed {seed}"
                    );
                    for p in &out[i + 1..] {
                        let q = p.at(tick);
                        let gap = (now.center - q.center).norm() - now.radius_m - q.radius_m;
                        assert!(gap > 0.0, "overlap at tick {tick}, seed {seed}");
                    }
                }
            }
        }
    }

    #[test]
    fn impossible_layout_is_an_error_not_a_hang() {
        let mut sp = spec(200);
        sp.radius_m = (9.0, 10.0);
        let mut out = Vec::new();
        let err = random_layout(
            &sp,
            100.0,
            Vector2::new(50.0, 50.0),
            &mut Rng::new(1),
            &mut out,
        )
        .unwrap_err();
        assert_eq!(err.wanted, 200);
        assert!(err.placed < 200);
    }

    #[test]
    fn no_draw_beats_the_packing_bound() {
        // Tiny buildings without a keep-out: the draw packs as many as it
        // can in the whole budget, and never more than the bound allows.
        let mut sp = spec(64);
        sp.radius_m = (8.0, 8.0);
        sp.keep_out_m = 0.0;
        sp.min_gap_m = 0.0;
        sp.dynamic_fraction = 0.0;
        let bound = packing_bound(&sp, 100.0);
        assert_eq!(bound, 45, "100^2 / (2 sqrt(3) 8^2) = 45.1");
        for seed in 0..20 {
            let mut out = Vec::new();
            let err = random_layout(
                &sp,
                100.0,
                Vector2::new(50.0, 50.0),
                &mut Rng::new(seed),
                &mut out,
            )
            .unwrap_err();
            assert!(err.placed <= bound, "seed {seed}: {} > {bound}", err.placed);
            assert_eq!(err.attempts, LAYOUT_ATTEMPTS);
        }
    }

    #[test]
    fn a_larger_budget_draws_the_same_layout() {
        let start = Vector2::new(50.0, 50.0);
        for seed in 0..50 {
            let (mut a, mut b) = (Vec::new(), Vec::new());
            let used = random_layout(&spec(7), 100.0, start, &mut Rng::new(seed), &mut a).unwrap();
            let again =
                random_layout_within(&spec(7), 100.0, start, &mut Rng::new(seed), &mut b, used)
                    .unwrap();
            assert_eq!((used, &a), (again, &b), "seed {seed}");
            let short = random_layout_within(
                &spec(7),
                100.0,
                start,
                &mut Rng::new(seed),
                &mut b,
                used - 1,
            );
            assert_eq!(short.unwrap_err().attempts, used - 1, "seed {seed}");
        }
    }

    #[test]
    fn dynamic_obstacle_goes_there_and_back() {
        let o = Obstacle {
            base: Cylinder::new(10.0, 10.0, 3.0, 20.0),
            moves_to: Some(Vector2::new(20.0, 10.0)),
            speed: 0.5,
        };
        assert_eq!(o.at(0).center, Vector2::new(10.0, 10.0));
        assert!((o.at(10).center - Vector2::new(15.0, 10.0)).norm() < 1e-12);
        assert!((o.at(20).center - Vector2::new(20.0, 10.0)).norm() < 1e-12);
        assert!((o.at(30).center - Vector2::new(15.0, 10.0)).norm() < 1e-12);
        assert!((o.at(40).center - Vector2::new(10.0, 10.0)).norm() < 1e-12);
    }
}
