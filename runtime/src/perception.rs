//! What the vehicle knows at one tick: the input to the tracker, the encoder
//! and the shield.
//!
//! Everything is `f32` in metres, in a world frame with x east, y north and z
//! altitude up (the simulator's frame; the SITL firmware converts from NED).
//! Values come from sensors and links, so nothing here is trusted: the encoder
//! and the shield accept NaN, infinities and absurd positions without
//! panicking.

use crate::limits::MAX_OBSTACLES;

/// A vertical cylinder standing on the ground: a building, a tower.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Obstacle {
    /// Centre of the footprint, metres (x east, y north).
    pub center_m: [f32; 2],
    /// Footprint radius, metres.
    pub radius_m: f32,
    /// Height of the top above the ground, metres.
    pub height_m: f32,
}

impl Obstacle {
    /// A cylinder at `(x, y)` with radius `r` and height `h`, metres.
    pub const fn new(x: f32, y: f32, r: f32, h: f32) -> Obstacle {
        Obstacle {
            center_m: [x, y],
            radius_m: r,
            height_m: h,
        }
    }

    /// The paper's collision test `C`: horizontal distance `<= r` and `z <= h`.
    ///
    /// False for any non-finite input, so a broken obstacle never masks a move.
    pub fn contains(&self, pos_m: [f32; 3]) -> bool {
        let dx = pos_m[0] - self.center_m[0];
        let dy = pos_m[1] - self.center_m[1];
        dx * dx + dy * dy <= self.radius_m * self.radius_m && pos_m[2] <= self.height_m
    }

    /// Whether `pos_m` is closer than `margin_m` to this cylinder: less than
    /// `r + margin` from its axis and less than `h + margin` high. With a
    /// positive margin it holds wherever [`Obstacle::contains`] does, and in
    /// a skin around it; the shield's static test
    /// (`shield::WALL_CLEARANCE_M`).
    ///
    /// False for any non-finite input, so a broken obstacle never masks a move.
    pub fn within(&self, pos_m: [f32; 3], margin_m: f32) -> bool {
        let dx = pos_m[0] - self.center_m[0];
        let dy = pos_m[1] - self.center_m[1];
        let wall = self.radius_m + margin_m;
        dx * dx + dy * dy < wall * wall && pos_m[2] < self.height_m + margin_m
    }

    /// The cylinder a building over the polygon `vertices` (x east, y
    /// north, metres, at least three) is known by, `height_m` high: the
    /// circle [`base::footprint::enclosing_circle`] gives, its centre on
    /// the fence's grid as every obstacle's is
    /// ([`crate::fence_grid::quantize_m`]). `None` for no vertices.
    pub fn enclosing<I>(vertices: I, height_m: f32) -> Option<Obstacle>
    where
        I: Iterator<Item = [f64; 2]> + Clone,
    {
        let (c, r) = base::footprint::enclosing_circle(vertices, libm::sqrt)?;
        Some(Obstacle::new(
            crate::fence_grid::quantize_m(c[0]),
            crate::fence_grid::quantize_m(c[1]),
            r as f32,
            height_m,
        ))
    }

    /// Horizontal clearance from `xy_m` to the wall, metres (negative
    /// inside): how [`keep_nearest`] ranks obstacles.
    pub fn clearance_m(&self, xy_m: [f32; 2]) -> f32 {
        let dx = xy_m[0] - self.center_m[0];
        let dy = xy_m[1] - self.center_m[1];
        libm::sqrtf(dx * dx + dy * dy) - self.radius_m
    }

    /// Whether every field is a finite number.
    pub fn is_finite(&self) -> bool {
        self.center_m[0].is_finite()
            && self.center_m[1].is_finite()
            && self.radius_m.is_finite()
            && self.height_m.is_finite()
    }
}

/// The obstacles a perception at `xy_m` keeps of `all`: every one, in
/// order, when they fit in [`MAX_OBSTACLES`]; else the nearest by
/// [`Obstacle::clearance_m`], nearest first (NaN as if infinitely far),
/// ties to the lower index. They are the ones the encoder describes and the shield can
/// hit. `eval` (through `tfdqn-perception`) and the firmware both choose
/// with this, so they see the same obstacles on any map.
pub fn keep_nearest(all: &[Obstacle], xy_m: [f32; 2]) -> heapless::Vec<Obstacle, MAX_OBSTACLES> {
    keep_nearest_of(all.len(), |i| all[i], xy_m)
}

/// [`keep_nearest`] of the `n` obstacles `get` gives by index: the
/// firmware's map, with the tick's moving buildings where they are now,
/// without a copy of it.
pub(crate) fn keep_nearest_of(
    n: usize,
    get: impl Fn(usize) -> Obstacle,
    xy_m: [f32; 2],
) -> heapless::Vec<Obstacle, MAX_OBSTACLES> {
    if n <= MAX_OBSTACLES {
        // Cannot fail: they fit.
        return (0..n).map(get).collect();
    }
    // The nearest so far, sorted: an insertion scan, which needs no buffer
    // as long as the obstacles and costs MAX_OBSTACLES comparisons an
    // obstacle at most.
    let mut nearest: heapless::Vec<(f32, usize), MAX_OBSTACLES> = heapless::Vec::new();
    for i in 0..n {
        let c = get(i).clearance_m(xy_m);
        let c = if c.is_nan() { f32::INFINITY } else { c };
        // After every kept one at most as near: the lower index wins a tie.
        let at = nearest
            .iter()
            .position(|&(k, _)| c < k)
            .unwrap_or(nearest.len());
        if at == MAX_OBSTACLES {
            continue;
        }
        if nearest.is_full() {
            nearest.pop();
        }
        // Cannot fail: there is room now, and `at` is at most the length.
        let _ = nearest.insert(at, (c, i));
    }
    nearest.iter().map(|&(_, i)| get(i)).collect()
}

/// The rectangle the vehicle must track in, metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Arena {
    /// South-west corner `(x, y)`, metres.
    pub min_m: [f32; 2],
    /// North-east corner `(x, y)`, metres.
    pub max_m: [f32; 2],
}

impl Arena {
    /// The square `[0, side] x [0, side]` the simulator uses.
    pub const fn square(side_m: f32) -> Arena {
        Arena {
            min_m: [0.0, 0.0],
            max_m: [side_m, side_m],
        }
    }

    /// The longer side, metres: the length every horizontal feature is divided by.
    ///
    /// Falls back to 1 m for a degenerate or non-finite arena, so the encoder
    /// never divides by zero.
    pub fn span_m(&self) -> f32 {
        let span = (self.max_m[0] - self.min_m[0]).max(self.max_m[1] - self.min_m[1]);
        if span.is_finite() && span > 1e-3 {
            span
        } else {
            1.0
        }
    }
}

/// The vehicle's fixed motion and camera rules (from the scenario).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VehicleSpec {
    /// Horizontal distance of one north/south/west/east move, metres.
    pub step_m: f32,
    /// Lowest flight altitude (height level 0), metres.
    pub h_min_m: f32,
    /// Highest flight altitude, metres.
    pub h_max_m: f32,
    /// Number of evenly spaced height levels from `h_min_m` to `h_max_m` (`n_h`).
    pub n_levels: u16,
    /// Camera half-angle `theta`, radians: the footprint half-width is `z tan(theta)`.
    pub fov_half_angle_rad: f32,
    /// How far outside the arena the vehicle may fly, metres.
    pub margin_m: f32,
    /// Whether the `hold` move is available to this vehicle.
    pub hold_enabled: bool,
}

impl VehicleSpec {
    /// Vertical distance between two adjacent height levels (`h_c`), metres.
    ///
    /// Zero when there is only one level (or the spec is broken), which makes
    /// up and down no-ops.
    pub fn level_step_m(&self) -> f32 {
        if self.n_levels < 2 {
            return 0.0;
        }
        let step = (self.h_max_m - self.h_min_m) / f32::from(self.n_levels - 1);
        if step.is_finite() && step > 0.0 {
            step
        } else {
            0.0
        }
    }

    /// The altitude band `h_max - h_min`, metres, or 1 m when it is degenerate.
    pub fn altitude_span_m(&self) -> f32 {
        let span = self.h_max_m - self.h_min_m;
        if span.is_finite() && span > 1e-3 {
            span
        } else {
            1.0
        }
    }

    /// Half the camera footprint width at altitude `alt_m`: `max(z, 0) tan(theta)`.
    pub fn fov_half_width_m(&self, alt_m: f32) -> f32 {
        alt_m.max(0.0) * libm::tanf(self.fov_half_angle_rad)
    }
}

/// The buffer of a [`Perception`] was full; the obstacle that did not fit is handed back.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObstaclesFull(pub Obstacle);

impl core::fmt::Display for ObstaclesFull {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "the perception already holds MAX_OBSTACLES = {MAX_OBSTACLES} obstacles"
        )
    }
}

impl core::error::Error for ObstaclesFull {}

/// What the vehicle knows at one tick.
#[derive(Clone, Debug, PartialEq)]
pub struct Perception {
    /// Ticks since the episode began; comes from the caller, never a clock.
    pub tick: u32,
    /// Own position `(x east, y north, altitude)`, metres.
    pub uav_m: [f32; 3],
    /// The target detection, `target - uav`, metres; `None` when the target is
    /// not seen this tick.
    pub target_from_uav_m: Option<[f32; 3]>,
    /// The known obstacles, at most [`MAX_OBSTACLES`].
    pub obstacles: heapless::Vec<Obstacle, MAX_OBSTACLES>,
    /// The arena bounds.
    pub arena: Arena,
    /// The vehicle's motion and camera rules.
    pub vehicle: VehicleSpec,
}

impl Perception {
    /// A perception with no detection and no obstacles.
    pub fn new(tick: u32, uav_m: [f32; 3], arena: Arena, vehicle: VehicleSpec) -> Perception {
        Perception {
            tick,
            uav_m,
            target_from_uav_m: None,
            obstacles: heapless::Vec::new(),
            arena,
            vehicle,
        }
    }

    /// Adds an obstacle; a full buffer hands it back as an error.
    pub fn push_obstacle(&mut self, obstacle: Obstacle) -> Result<(), ObstaclesFull> {
        self.obstacles.push(obstacle).map_err(ObstaclesFull)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> VehicleSpec {
        VehicleSpec {
            step_m: 1.0,
            h_min_m: 10.0,
            h_max_m: 60.0,
            n_levels: 11,
            fov_half_angle_rad: 0.5,
            margin_m: 0.0,
            hold_enabled: false,
        }
    }

    #[test]
    fn full_obstacle_buffer_is_an_error() {
        let mut p = Perception::new(0, [0.0; 3], Arena::square(100.0), spec());
        for i in 0..MAX_OBSTACLES {
            p.push_obstacle(Obstacle::new(i as f32, 0.0, 1.0, 1.0))
                .unwrap();
        }
        let extra = Obstacle::new(99.0, 0.0, 1.0, 1.0);
        assert_eq!(p.push_obstacle(extra), Err(ObstaclesFull(extra)));
        assert_eq!(p.obstacles.len(), MAX_OBSTACLES);
    }

    #[test]
    fn degenerate_specs_do_not_divide_by_zero() {
        let mut s = spec();
        assert_eq!(s.level_step_m(), 5.0);
        s.n_levels = 1;
        assert_eq!(s.level_step_m(), 0.0);
        s.h_max_m = f32::NAN;
        s.n_levels = 3;
        assert_eq!(s.level_step_m(), 0.0);
        assert_eq!(s.altitude_span_m(), 1.0);
        assert_eq!(Arena::square(f32::INFINITY).span_m(), 1.0);
        assert_eq!(Arena::square(0.0).span_m(), 1.0);
    }

    #[test]
    fn collision_is_closed_and_nan_safe() {
        let c = Obstacle::new(50.0, 50.0, 5.0, 30.0);
        assert!(c.contains([55.0, 50.0, 30.0]));
        assert!(!c.contains([55.01, 50.0, 10.0]));
        assert!(!c.contains([50.0, 50.0, 30.01]));
        assert!(!c.contains([f32::NAN, 50.0, 10.0]));
    }

    #[test]
    fn the_margin_is_a_skin_outside_the_wall_and_roof() {
        let c = Obstacle::new(50.0, 50.0, 5.0, 30.0);
        // On the wall and on the roof: inside the skin.
        assert!(c.within([55.0, 50.0, 10.0], 0.01));
        assert!(c.within([50.0, 50.0, 30.0], 0.01));
        // In the skin, and just past it.
        assert!(c.within([55.009, 50.0, 10.0], 0.01));
        assert!(!c.within([55.011, 50.0, 10.0], 0.01));
        assert!(c.within([50.0, 50.0, 30.009], 0.01));
        assert!(!c.within([50.0, 50.0, 30.011], 0.01));
        assert!(!c.within([f32::NAN, 50.0, 10.0], 0.01));
    }
    #[test]
    fn a_perception_keeps_the_nearest_obstacles_nearest_first() {
        // Obstacle i stands 10 + i metres east of the origin, listed
        // farthest first; a broken one, and one 12 m north (a tie with
        // the one 12 m east, listed before it).
        let mut all: heapless::Vec<Obstacle, 32> = (0..MAX_OBSTACLES + 4)
            .rev()
            .map(|i| Obstacle::new(10.0 + i as f32, 0.0, 1.0, 20.0))
            .collect();
        all.insert(3, Obstacle::new(f32::NAN, 0.0, 1.0, 20.0))
            .unwrap();
        all.insert(5, Obstacle::new(0.0, 12.0, 1.0, 20.0)).unwrap();
        let kept = keep_nearest(&all, [0.0, 0.0]);
        assert_eq!(kept.len(), MAX_OBSTACLES);
        let xs: heapless::Vec<f32, MAX_OBSTACLES> = kept.iter().map(|o| o.center_m[0]).collect();
        assert_eq!(
            &xs[..4],
            &[10.0, 11.0, 0.0, 12.0],
            "the tie to the lower index"
        );
        assert_eq!(xs[MAX_OBSTACLES - 1], 10.0 + (MAX_OBSTACLES - 2) as f32);
        assert!(
            kept.iter().all(Obstacle::is_finite),
            "the broken one is farthest"
        );
        // When they fit, all of them in their order.
        let fit = &all[4..4 + MAX_OBSTACLES];
        assert_eq!(&keep_nearest(fit, [0.0, 0.0])[..], fit);
    }
}
