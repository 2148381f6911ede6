//! The circle a building's footprint is known by where only cylinders are:
//! one formula for the world, which builds it from the polygon it keeps,
//! and the firmware, which builds it from the polygon's fence items.
//!
//! Observation contract v1, the action shield and collision prevention know
//! buildings as vertical cylinders. A building over a polygon is seen as the
//! smallest circle about its bounding box's centre that holds every vertex:
//! conservative (clear of the circle is clear of the building), loose for
//! long, thin footprints. Both sides compute it in `f64` from the same
//! vertices (the world keeps outlines on the fence's 0.1 mm grid), in this
//! order, with a correctly rounded square root, so that `eval` and SITL see
//! the same cylinder to the last bit.

/// The centre (x east, y north) and radius, metres, of the circle about
/// the bounding box's centre of `vertices` that holds them all, or `None`
/// for no vertices. `sqrt` must be correctly rounded (IEEE 754's, as
/// `f64::sqrt` and `libm::sqrt` are); the radius is widened by one part in
/// 10¹² so that rounding leaves no vertex outside.
pub fn enclosing_circle<I>(vertices: I, sqrt: fn(f64) -> f64) -> Option<([f64; 2], f64)>
where
    I: Iterator<Item = [f64; 2]> + Clone,
{
    let mut points = vertices.clone();
    let first = points.next()?;
    let (mut lo, mut hi) = (first, first);
    for [x, y] in points {
        lo = [lo[0].min(x), lo[1].min(y)];
        hi = [hi[0].max(x), hi[1].max(y)];
    }
    let centre = [(lo[0] + hi[0]) * 0.5, (lo[1] + hi[1]) * 0.5];
    let radius_m = vertices
        .map(|[x, y]| {
            let (dx, dy) = (x - centre[0], y - centre[1]);
            sqrt(dx * dx + dy * dy)
        })
        .fold(0.0, f64::max);
    Some((centre, radius_m * (1.0 + 1e-12)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_circle_holds_every_vertex_about_the_box_centre() {
        // An L: its box is [0, 4] x [0, 3], centre (2, 1.5), farthest
        // vertex a corner 2.5 m away.
        let ell = [
            [0.0, 0.0],
            [4.0, 0.0],
            [4.0, 1.0],
            [1.0, 1.0],
            [1.0, 3.0],
            [0.0, 3.0],
        ];
        let (centre, r) = enclosing_circle(ell.iter().copied(), f64::sqrt).unwrap();
        assert_eq!(centre, [2.0, 1.5]);
        assert!((2.5..2.5 + 1e-9).contains(&r), "{r}");
        assert!(enclosing_circle(core::iter::empty(), f64::sqrt).is_none());
    }
}
