//! Cylinders, line-of-sight occlusion and collision (the paper's `I` and `C`, done exactly).

use nalgebra::{Vector2, Vector3};

/// A vertical cylinder standing on the ground: a building, a tower, an overpass.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cylinder {
    /// Centre of the footprint, metres.
    pub center: Vector2<f64>,
    /// Footprint radius, metres.
    pub radius_m: f64,
    /// Height of the top above the ground, metres.
    pub height_m: f64,
}

impl Cylinder {
    /// A cylinder at `(x, y)` with radius `r` and height `h`.
    pub fn new(x: f64, y: f64, r: f64, h: f64) -> Cylinder {
        Cylinder {
            center: Vector2::new(x, y),
            radius_m: r,
            height_m: h,
        }
    }

    /// The paper's collision test `C`: horizontal distance `<= r` and `z <= h`.
    pub fn contains(&self, p: &Vector3<f64>) -> bool {
        // Height first: a vehicle above the roof needs no distance.
        p.z <= self.height_m
            && (p.xy() - self.center).norm_squared() <= self.radius_m * self.radius_m
    }

    /// Whether a point moving from `from` to `to` over one tick, while this
    /// cylinder slides from its place to `moved_to` (its centre's next
    /// position), is ever inside it: the collision test `C` along the whole
    /// relative path, not only at its ends.
    ///
    /// Both motions are straight and uniform over the tick, so the point's
    /// horizontal offset from the centre is linear in the tick fraction `s`
    /// and its squared norm a quadratic: the fractions inside the footprint
    /// are one interval, found in closed form, and so are those at or below
    /// the top; the test is whether the two meet.
    pub fn swept_hit(
        &self,
        moved_to: Vector2<f64>,
        from: &Vector3<f64>,
        to: &Vector3<f64>,
    ) -> bool {
        // Offset from the centre: a + s d, s in [0, 1].
        let a = from.xy() - self.center;
        let d = (to.xy() - moved_to) - a;
        let r2 = self.radius_m * self.radius_m;
        let (qa, qb, qc) = (d.norm_squared(), 2.0 * a.dot(&d), a.norm_squared() - r2);
        let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
        if qa < 1e-18 {
            if qc > 0.0 {
                return false;
            }
        } else {
            let disc = qb * qb - 4.0 * qa * qc;
            if disc < 0.0 {
                return false;
            }
            let root = disc.sqrt();
            lo = lo.max((-qb - root) / (2.0 * qa));
            hi = hi.min((-qb + root) / (2.0 * qa));
            if lo > hi {
                return false;
            }
        }
        // Heights at or below the top: z0 + s dz <= h.
        let dz = to.z - from.z;
        if dz.abs() < 1e-12 {
            return from.z <= self.height_m;
        }
        let s_top = (self.height_m - from.z) / dz;
        if dz > 0.0 {
            lo <= s_top
        } else {
            hi >= s_top
        }
    }

    /// Whether the closed segment `a -> b` meets the solid cylinder
    /// `{ |xy - c| <= r, 0 <= z <= h }`.
    ///
    /// This is the exact replacement for the paper's printed occlusion test
    /// `I`. The segment is clipped to the slab `0 <= z <= h`, and the clipped
    /// part is tested against the disk: the squared horizontal distance from
    /// the centre is a quadratic in the segment parameter, so its minimum over
    /// an interval is found in closed form.
    pub fn blocks_segment(&self, a: &Vector3<f64>, b: &Vector3<f64>) -> bool {
        self.blocks(&Sight::new(a, b))
    }

    /// [`Cylinder::blocks_segment`] for a segment prepared once for many
    /// buildings. Inlined, so that the shortcut for the buildings beside the
    /// line costs no call; the full test is out of line.
    #[inline]
    pub fn blocks(&self, sight: &Sight) -> bool {
        !self.beside(sight) && self.blocks_near(sight)
    }

    /// The full test of [`Cylinder::blocks`].
    #[inline(never)]
    fn blocks_near(&self, sight: &Sight) -> bool {
        let Some((t0, t1)) = sight.slab(self.height_m, 0.0) else {
            return false;
        };
        let (a, d) = (&sight.a, sight.b - sight.a);
        // Minimise |a.xy + t d.xy - c|^2 over [t0, t1].
        let f = a.xy() - self.center;
        let g = d.xy();
        let gg = g.norm_squared();
        let t_star = if gg < 1e-24 {
            t0
        } else {
            (-f.dot(&g) / gg).clamp(t0, t1)
        };
        (f + g * t_star).norm_squared() <= self.radius_m * self.radius_m
    }
}

impl Cylinder {
    /// The margin the shortcuts below keep: a millionth of a metre and a
    /// billionth of the radius, far above the rounding of the exact tests
    /// (about 1e-12 m for coordinates of a few kilometres), so that a
    /// shortcut never changes an answer.
    fn reach_m(&self) -> f64 {
        self.radius_m * (1.0 + 1e-9) + 1e-6
    }

    /// Whether the ground segment `a -> b` may pass through the footprint:
    /// false when every point of it is farther from the centre than the
    /// radius plus [`Cylinder::reach_m`]'s margin, so that no point computed
    /// on it is ever [`Cylinder::contains`]ed.
    pub(crate) fn may_cover_segment(&self, a: Vector2<f64>, b: Vector2<f64>) -> bool {
        let d = b - a;
        let dd = d.norm_squared();
        let t = if dd > 0.0 {
            ((self.center - a).dot(&d) / dd).clamp(0.0, 1.0)
        } else {
            0.0
        };
        // A NaN distance leaves the road covered: the full test decides.
        let far = (self.center - (a + d * t))
            .norm()
            .partial_cmp(&self.reach_m());
        far != Some(std::cmp::Ordering::Greater)
    }

    /// Whether the footprint lies wholly beside the sight line seen from
    /// above: its centre is farther than the radius, plus
    /// [`Cylinder::reach_m`]'s margin, from the segment's bounding box along
    /// x or y, or from the line through the segment. Then no point of the
    /// segment is within the radius, and [`Cylinder::blocks`] says so in a
    /// few multiplications instead of its full test, which clips to the roof
    /// with two divisions: most buildings are nowhere near a line of sight.
    /// The margin keeps the answer the full test's; with a NaN coordinate
    /// both answer false.
    #[inline]
    fn beside(&self, sight: &Sight) -> bool {
        let reach = self.reach_m();
        let c = self.center;
        if c.x < sight.lo.x - reach
            || c.x > sight.hi.x + reach
            || c.y < sight.lo.y - reach
            || c.y > sight.hi.y + reach
        {
            return true;
        }
        // Distance from the centre to the line: |(c - a) x g| / |g|.
        let (a, g) = (sight.a.xy(), sight.g);
        let cross = (c.x - a.x) * g.y - (c.y - a.y) * g.x;
        cross * cross > reach * reach * sight.gg
    }
}

/// A segment (a line of sight, a tick's path) prepared once for the tests
/// of many buildings against it: its horizontal bounding box and direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sight {
    a: Vector3<f64>,
    b: Vector3<f64>,
    lo: Vector2<f64>,
    hi: Vector2<f64>,
    g: Vector2<f64>,
    gg: f64,
}

impl Sight {
    /// The segment's horizontal bounding box, `(south-west, north-east)`.
    pub fn bounds(&self) -> (Vector2<f64>, Vector2<f64>) {
        (self.lo, self.hi)
    }

    /// The part `[t0, t1]` of the segment (as fractions of it) in the slab
    /// `0 <= z <= top_m`, each end widened by `widen`, or `None` when it
    /// misses the slab: the clip every building's occlusion test starts
    /// with. `t0` and `t1` are never NaN (`max` and `min` drop a NaN).
    pub fn slab(&self, top_m: f64, widen: f64) -> Option<(f64, f64)> {
        let (a, d) = (&self.a, self.b - self.a);
        if d.z.abs() < 1e-12 {
            return (a.z >= 0.0 && a.z <= top_m).then_some((0.0, 1.0));
        }
        let ta = (0.0 - a.z) / d.z;
        let tb = (top_m - a.z) / d.z;
        let (lo, hi) = if ta < tb { (ta, tb) } else { (tb, ta) };
        let (t0, t1) = (0.0_f64.max(lo - widen), 1.0_f64.min(hi + widen));
        (t0 <= t1).then_some((t0, t1))
    }

    /// Where the segment starts.
    pub fn from(&self) -> Vector3<f64> {
        self.a
    }

    /// Where the segment ends.
    pub fn to(&self) -> Vector3<f64> {
        self.b
    }

    /// The segment `a -> b`.
    pub fn new(a: &Vector3<f64>, b: &Vector3<f64>) -> Sight {
        let g = b.xy() - a.xy();
        Sight {
            a: *a,
            b: *b,
            lo: Vector2::new(a.x.min(b.x), a.y.min(b.y)),
            hi: Vector2::new(a.x.max(b.x), a.y.max(b.y)),
            g,
            gg: g.x * g.x + g.y * g.y,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
        Vector3::new(x, y, z)
    }

    #[test]
    fn a_building_passing_through_between_ticks_is_a_hit() {
        // A 1 m building crossing the UAV's path within one tick: both ends
        // of the tick are clear, the middle is not.
        let c = Cylinder::new(48.0, 50.0, 1.0, 30.0);
        let (from, to) = (v(50.0, 50.0, 20.0), v(50.0, 50.0, 20.0));
        assert!(!c.contains(&from));
        let moved = Vector2::new(52.0, 50.0);
        assert!(!Cylinder { center: moved, ..c }.contains(&to));
        assert!(c.swept_hit(moved, &from, &to));
        // Above the roof it passes below.
        assert!(!c.swept_hit(moved, &v(50.0, 50.0, 31.0), &v(50.0, 50.0, 31.0)));
        // Climbing out: below the roof only at the start, when the building
        // is still 2 m away.
        assert!(!c.swept_hit(moved, &v(50.0, 50.0, 29.0), &v(50.0, 50.0, 40.0)));
        // Descending into its path after it has gone by.
        assert!(!c.swept_hit(
            Vector2::new(48.5, 50.0),
            &v(50.0, 50.0, 40.0),
            &v(50.0, 50.0, 20.0)
        ));
        // Standing still, a static building is the end test.
        let s = Cylinder::new(50.0, 50.5, 1.0, 30.0);
        assert_eq!(s.swept_hit(s.center, &from, &to), s.contains(&to));
    }

    fn check_block(c: Cylinder, a: Vector3<f64>, b: Vector3<f64>, expected: bool) {
        assert_eq!(c.blocks_segment(&a, &b), expected, "{c:?} {a:?} -> {b:?}");
        assert_eq!(c.blocks_segment(&b, &a), expected, "reversed {c:?}");
    }

    #[test]
    fn occlusion_hand_computed_cases() {
        let c = Cylinder::new(10.0, 0.0, 2.0, 20.0);
        // Straight through the middle at low height.
        check_block(c, v(0.0, 0.0, 5.0), v(20.0, 0.0, 0.0), true);
        // Passes 3 m to the side of a 2 m cylinder: clear.
        check_block(c, v(0.0, 3.0, 5.0), v(20.0, 3.0, 0.0), false);
        // Grazes at exactly the radius: counts as blocked (closed test).
        check_block(c, v(0.0, 2.0, 5.0), v(20.0, 2.0, 5.0), true);
        // Over the top: from 60 m at x=0 to the ground at x=20 the line is at
        // z = 60 - 3x, so 24 m where it leaves the footprint (x=12), above the 20 m top.
        check_block(c, v(0.0, 0.0, 60.0), v(20.0, 0.0, 0.0), false);
        // From 50 m it is z = 50 - 2.5x: exactly 20 m at x=12, grazing the rim: blocked.
        check_block(c, v(0.0, 0.0, 50.0), v(20.0, 0.0, 0.0), true);
        // From 30 m: z at x=8 (entering the footprint) is 18 < 20: blocked.
        check_block(c, v(0.0, 0.0, 30.0), v(20.0, 0.0, 0.0), true);
        // Entirely beside the cylinder in xy.
        check_block(c, v(0.0, 10.0, 5.0), v(5.0, 10.0, 0.0), false);
        // Stops short of the cylinder.
        check_block(c, v(0.0, 0.0, 5.0), v(7.9, 0.0, 0.0), false);
        // Target under an overpass: segment starts inside the footprint at the ground.
        check_block(c, v(10.0, 0.0, 0.0), v(30.0, 0.0, 60.0), true);
        // Vertical segment straight down onto the roof from above is blocked.
        check_block(c, v(10.0, 0.0, 30.0), v(10.0, 0.0, 0.0), true);
        // Vertical segment beside the footprint is not.
        check_block(c, v(13.0, 0.0, 30.0), v(13.0, 0.0, 0.0), false);
    }

    #[test]
    fn occlusion_at_exact_top_height() {
        // A horizontal segment exactly at the top passes through the closed solid.
        let c = Cylinder::new(0.0, 0.0, 1.0, 10.0);
        check_block(c, v(-5.0, 0.0, 10.0), v(5.0, 0.0, 10.0), true);
        check_block(c, v(-5.0, 0.0, 10.001), v(5.0, 0.0, 10.001), false);
    }

    #[test]
    fn collision_boundaries() {
        let c = Cylinder::new(50.0, 50.0, 5.0, 30.0);
        assert!(
            c.contains(&v(55.0, 50.0, 30.0)),
            "on the rim at the top height"
        );
        assert!(
            !c.contains(&v(55.01, 50.0, 10.0)),
            "just outside the radius"
        );
        assert!(!c.contains(&v(50.0, 50.0, 30.01)), "just above the top");
        assert!(c.contains(&v(53.0, 54.0, 0.0)), "distance 5 exactly");
    }
}
