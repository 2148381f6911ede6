//! Cutting a segment at the window's edges (Liang–Barsky).
//!
//! Hand-written: `geo`'s clipping (`BooleanOps::clip`) returns new line
//! strings and loses which end of a cut piece is an OSM node and which is a
//! cut point, and the road graph needs exactly that to keep junctions shared.
//! The algorithm is twenty lines and tested below.

/// The part of segment `p -> q` inside the rectangle `[0, w] x [0, h]`
/// (edges included) as the parameter range `(t0, t1)`, `0 <= t0 <= t1 <= 1`,
/// of `p + t (q - p)`; `None` when the segment misses the rectangle. `t0` is
/// exactly 0 when `p` is inside, `t1` exactly 1 when `q` is.
pub fn clip_segment(p: [f64; 2], q: [f64; 2], [w, h]: [f64; 2]) -> Option<(f64, f64)> {
    let d = [q[0] - p[0], q[1] - p[1]];
    let mut t0 = 0.0f64;
    let mut t1 = 1.0f64;
    // Each edge as (-d·n, distance of p inside the edge): left, right, bottom, top.
    for (pk, qk) in [
        (-d[0], p[0]),
        (d[0], w - p[0]),
        (-d[1], p[1]),
        (d[1], h - p[1]),
    ] {
        if pk == 0.0 {
            // Parallel to this edge: wholly outside it or never crossing it.
            if qk < 0.0 {
                return None;
            }
        } else {
            let t = qk / pk;
            if pk < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
        }
    }
    (t0 <= t1).then_some((t0, t1))
}

/// The point `p + t (q - p)`, clamped into `[0, w] x [0, h]` against
/// rounding (a cut point may land an ulp outside).
pub fn point_at(p: [f64; 2], q: [f64; 2], t: f64, [w, h]: [f64; 2]) -> [f64; 2] {
    [
        (p[0] + t * (q[0] - p[0])).clamp(0.0, w),
        (p[1] + t * (q[1] - p[1])).clamp(0.0, h),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    const SIZE: [f64; 2] = [100.0, 50.0];

    fn check(p: [f64; 2], q: [f64; 2], expected: Option<(f64, f64)>) {
        assert_eq!(clip_segment(p, q, SIZE), expected, "{p:?} -> {q:?}");
    }

    #[test]
    fn keeps_cuts_and_drops_as_it_should() {
        // Inside: untouched, t exactly 0 and 1.
        check([10.0, 10.0], [90.0, 40.0], Some((0.0, 1.0)));
        // Leaving through the right edge at x = 100.
        check([50.0, 10.0], [150.0, 10.0], Some((0.0, 0.5)));
        // Entering through the bottom edge.
        check([20.0, -50.0], [20.0, 50.0], Some((0.5, 1.0)));
        // Through both sides.
        check([-100.0, 25.0], [200.0, 25.0], Some((1.0 / 3.0, 2.0 / 3.0)));
        // Along an edge: kept (edges are inside).
        check([0.0, 0.0], [0.0, 50.0], Some((0.0, 1.0)));
        // Wholly outside, parallel and not.
        check([-10.0, 0.0], [-10.0, 50.0], None);
        check([110.0, 60.0], [200.0, 70.0], None);
        // Missing the corner.
        check([90.0, 70.0], [120.0, 40.0], None);
        // Touching the corner in one point: an empty range the caller drops.
        check([90.0, 60.0], [110.0, 40.0], Some((0.5, 0.5)));
    }

    #[test]
    fn cut_points_lie_on_the_edge() {
        let (p, q) = ([50.0, 10.0], [150.0, 30.0]);
        let (_, t1) = clip_segment(p, q, SIZE).unwrap();
        assert_eq!(point_at(p, q, t1, SIZE), [100.0, 20.0]);
    }
}
