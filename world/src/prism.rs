//! Buildings over polygons: vertical prisms from the ground to a roof, the
//! shape real cities (OpenStreetMap footprints) have, and a uniform grid
//! that finds the few near a point or a line of sight.
//!
//! A [`Prism`] stands still (a real building does not move; moving
//! buildings stay [`Cylinder`]s). Its tests are the cylinder's, exactly,
//! for the other shape: [`Prism::contains`] is the collision test `C`
//! (closed: the walls and the roof count), [`Prism::blocks`] the occlusion
//! test `I` (the segment meets the solid). For a building that stands
//! still, a straight path is swept through it exactly when the segment
//! meets it, so [`Prism::blocks`] is also the swept collision test.
//!
//! [`Prisms`] holds a scenario's prisms with a [`grid`](Prisms) of square
//! cells: each prism is listed in every cell its bounding box touches, so a
//! query visits the cells the point or the segment crosses and tests only
//! the prisms listed there. The answers are those of testing every prism
//! (a property test checks it); only the cost changes.
//!
//! Outlines lie on a 0.1 mm grid ([`OUTLINE_UNITS_PER_M`]): [`Prism::new`]
//! rounds each vertex to it. It is the grid a vehicle's fence carries
//! local coordinates on, so a fence describes the world's buildings
//! exactly and the firmware builds the same [`Prism::enclosing_cylinder`]
//! from them as the world (`base::footprint`).

use nalgebra::{Vector2, Vector3};

use crate::geometry::{Cylinder, Sight};

/// Most vertices a prism's outline may have: the largest footprints of a
/// real city have a few hundred.
pub const MAX_PRISM_VERTICES: usize = 2048;

/// Why an outline is not a building.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum PrismError {
    /// Fewer than three vertices (after dropping repeated ones).
    TooFewVertices {
        /// How many distinct vertices it has.
        found: usize,
    },
    /// More vertices than [`MAX_PRISM_VERTICES`].
    TooManyVertices {
        /// How many it has.
        found: usize,
    },
    /// A coordinate or the height is NaN or infinite.
    NotFinite,
    /// The height is not positive.
    BadHeight {
        /// The height, metres.
        height_m: f64,
    },
    /// The outline encloses (almost) no area: its vertices are collinear.
    NoArea,
    /// Two edges that do not share a vertex cross or touch.
    SelfIntersecting {
        /// One of the two edges (from vertex `first` to the next).
        first: usize,
        /// The other.
        second: usize,
    },
}

impl std::fmt::Display for PrismError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PrismError::TooFewVertices { found } => {
                write!(
                    f,
                    "an outline needs at least 3 distinct vertices, this one has {found}"
                )
            }
            PrismError::TooManyVertices { found } => write!(
                f,
                "an outline may have at most {MAX_PRISM_VERTICES} vertices, this one has {found}"
            ),
            PrismError::NotFinite => write!(f, "a vertex or the height is not a finite number"),
            PrismError::BadHeight { height_m } => {
                write!(f, "the height {height_m} m is not positive")
            }
            PrismError::NoArea => write!(f, "the outline encloses no area (collinear vertices)"),
            PrismError::SelfIntersecting { first, second } => write!(
                f,
                "the outline crosses itself (edges from vertices {first} and {second})"
            ),
        }
    }
}

impl std::error::Error for PrismError {}

/// The outline grid: vertices are whole multiples of 1 / this, metres (the
/// fence's fixed point, `runtime::fence_grid::FENCE_UNITS_PER_M`, which a
/// test in `tfdqn-perception` holds it to).
pub const OUTLINE_UNITS_PER_M: f64 = 1e4;

/// A coordinate, metres, on the outline grid.
pub fn on_outline_grid(m: f64) -> f64 {
    (m * OUTLINE_UNITS_PER_M).round() / OUTLINE_UNITS_PER_M
}

/// `v.floor()` for finite `v` (saturating past 2⁶³, which the grid's
/// clamps make no different), inlined: the baseline x86-64 target has no
/// SSE4.1 rounding instruction, so `f64::floor` is a library call, and a
/// line of sight takes several.
#[inline]
fn floor(v: f64) -> f64 {
    let t = v as i64 as f64;
    if t > v {
        t - 1.0
    } else {
        t
    }
}

/// Smallest area an outline may enclose, square metres.
pub const MIN_PRISM_AREA_M2: f64 = 0.01;

/// A building over a simple polygon, from the ground to `height_m`.
#[derive(Clone, Debug, PartialEq)]
pub struct Prism {
    /// The outline, counter-clockwise, without a repeated closing vertex.
    outline: Vec<Vector2<f64>>,
    height_m: f64,
    /// The outline's bounding box.
    lo: Vector2<f64>,
    hi: Vector2<f64>,
}

impl Prism {
    /// A prism over `outline` (either orientation; a repeated closing vertex
    /// and repeated consecutive vertices are dropped), its vertices rounded
    /// to the outline grid, checked: finite, at least three vertices, some
    /// area, no edge crossing another.
    pub fn new(outline: &[[f64; 2]], height_m: f64) -> Result<Prism, PrismError> {
        if outline.len() > MAX_PRISM_VERTICES + 1 {
            return Err(PrismError::TooManyVertices {
                found: outline.len(),
            });
        }
        if !height_m.is_finite() || outline.iter().flatten().any(|v| !v.is_finite()) {
            return Err(PrismError::NotFinite);
        }
        if height_m <= 0.0 {
            return Err(PrismError::BadHeight { height_m });
        }
        let mut pts: Vec<Vector2<f64>> = Vec::with_capacity(outline.len());
        for &[x, y] in outline {
            let p = Vector2::new(on_outline_grid(x), on_outline_grid(y));
            if !(p.x.is_finite() && p.y.is_finite()) {
                // Past 10^304 m, the grid's scaling overflows.
                return Err(PrismError::NotFinite);
            }
            if pts.last() != Some(&p) {
                pts.push(p);
            }
        }
        while pts.len() > 1 && pts.first() == pts.last() {
            pts.pop();
        }
        if pts.len() < 3 {
            return Err(PrismError::TooFewVertices { found: pts.len() });
        }
        if pts.len() > MAX_PRISM_VERTICES {
            return Err(PrismError::TooManyVertices { found: pts.len() });
        }
        if let Some((first, second)) = first_crossing(&pts) {
            return Err(PrismError::SelfIntersecting { first, second });
        }
        let area = signed_area(&pts);
        if area.abs() < MIN_PRISM_AREA_M2 {
            return Err(PrismError::NoArea);
        }
        if area < 0.0 {
            pts.reverse();
        }
        let mut lo = pts[0];
        let mut hi = pts[0];
        for p in &pts {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        Ok(Prism {
            outline: pts,
            height_m,
            lo,
            hi,
        })
    }

    /// The outline, counter-clockwise.
    pub fn outline(&self) -> &[Vector2<f64>] {
        &self.outline
    }

    /// Height of the roof above the ground, metres.
    pub fn height_m(&self) -> f64 {
        self.height_m
    }

    /// The outline's bounding box, `(south-west, north-east)` corners.
    pub fn bounds(&self) -> (Vector2<f64>, Vector2<f64>) {
        (self.lo, self.hi)
    }

    /// The area of the footprint, square metres.
    pub fn area_m2(&self) -> f64 {
        signed_area(&self.outline)
    }

    /// The smallest cylinder about the bounding box's centre that holds the
    /// prism: how a polygon is seen through observation contract v1, the
    /// shield and collision prevention, which know only cylinders. It is
    /// conservative (a vehicle clear of it is clear of the building) and
    /// loose for long, thin footprints.
    pub fn enclosing_cylinder(&self) -> Cylinder {
        let vertices = self.outline.iter().map(|v| [v.x, v.y]);
        // Cannot fail: an outline has at least three vertices.
        let (center, radius_m) =
            base::footprint::enclosing_circle(vertices, f64::sqrt).unwrap_or(([0.0; 2], 0.0));
        Cylinder {
            center: Vector2::from(center),
            radius_m,
            height_m: self.height_m,
        }
    }

    /// Horizontal distance from `p` to the closed footprint, metres (0 inside).
    pub fn distance_m(&self, p: Vector2<f64>) -> f64 {
        if self.covers(p) {
            return 0.0;
        }
        let n = self.outline.len();
        (0..n)
            .map(|i| point_segment_m(p, self.outline[i], self.outline[(i + 1) % n]))
            .fold(f64::INFINITY, f64::min)
    }

    /// Whether `p` is within `clearance_m` of the solid: of its walls
    /// horizontally, at most that far above its roof.
    pub fn within(&self, p: &Vector3<f64>, clearance_m: f64) -> bool {
        let c = clearance_m;
        p.z <= self.height_m + c
            && p.x >= self.lo.x - c
            && p.x <= self.hi.x + c
            && p.y >= self.lo.y - c
            && p.y <= self.hi.y + c
            && self.distance_m(p.xy()) <= c
    }

    /// The collision test `C`: `p` at or below the roof and in the closed
    /// footprint.
    pub fn contains(&self, p: &Vector3<f64>) -> bool {
        p.z <= self.height_m && self.covers(p.xy())
    }

    /// Whether the closed footprint holds the ground point `p`: on an edge
    /// counts, as on the cylinder's rim.
    pub fn covers(&self, p: Vector2<f64>) -> bool {
        if p.x < self.lo.x || p.x > self.hi.x || p.y < self.lo.y || p.y > self.hi.y {
            return false;
        }
        // Crossing number, with points on an edge counted inside.
        let mut inside = false;
        let n = self.outline.len();
        for i in 0..n {
            let (a, b) = (self.outline[i], self.outline[(i + 1) % n]);
            if on_segment(p, a, b) {
                return true;
            }
            if (a.y > p.y) != (b.y > p.y) {
                let x = a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x);
                if p.x < x {
                    inside = !inside;
                }
            }
        }
        inside
    }

    /// Whether the closed segment of `sight` meets the solid prism: the
    /// occlusion test `I`, and for a building that stands still the swept
    /// collision test of a straight path.
    ///
    /// The segment is clipped to the slab `0 <= z <= h` as for a cylinder;
    /// the clipped part, seen from above, meets the footprint when one of
    /// its ends is inside or it crosses an edge.
    #[inline]
    pub fn blocks(&self, sight: &Sight) -> bool {
        // Beside the footprint's box seen from above: no division needed.
        let (lo, hi) = sight.bounds();
        let beside = hi.x < self.lo.x || lo.x > self.hi.x || hi.y < self.lo.y || lo.y > self.hi.y;
        !beside && self.blocks_near(sight)
    }

    /// The rest of [`Prism::blocks`], out of line.
    #[inline(never)]
    fn blocks_near(&self, sight: &Sight) -> bool {
        let Some((t0, t1)) = sight.slab(self.height_m, 0.0) else {
            return false;
        };
        let (a, d) = (sight.from(), sight.to() - sight.from());
        let p = a.xy() + d.xy() * t0;
        let q = a.xy() + d.xy() * t1;
        if p.x.max(q.x) < self.lo.x
            || p.x.min(q.x) > self.hi.x
            || p.y.max(q.y) < self.lo.y
            || p.y.min(q.y) > self.hi.y
        {
            return false;
        }
        // The outline wholly on one side of the segment's line: no point
        // of the segment is in the footprint.
        let side = |v: &Vector2<f64>| orient(p, q, *v);
        let (mut above, mut below) = (false, false);
        for v in &self.outline {
            let o = side(v);
            above |= o >= 0.0;
            below |= o <= 0.0;
        }
        if !(above && below) {
            return false;
        }
        // Only an edge whose ends are not strictly on one side can meet it;
        // without a meeting, both ends of the segment are inside or both
        // outside.
        let n = self.outline.len();
        let meets = (0..n).any(|i| {
            let (a, b) = (self.outline[i], self.outline[(i + 1) % n]);
            let (sa, sb) = (side(&a), side(&b));
            let apart = (sa > 0.0 && sb > 0.0) || (sa < 0.0 && sb < 0.0);
            !apart && segments_meet(p, q, a, b)
        });
        meets || self.covers(p)
    }
}

/// Twice the signed area's half: positive for a counter-clockwise outline.
fn signed_area(pts: &[Vector2<f64>]) -> f64 {
    let n = pts.len();
    let twice: f64 = (0..n).map(|i| pts[i].perp(&pts[(i + 1) % n])).sum();
    0.5 * twice
}

/// Distance from `p` to the closed segment `a -> b`.
fn point_segment_m(p: Vector2<f64>, a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    let d = b - a;
    let dd = d.norm_squared();
    let t = if dd > 0.0 {
        ((p - a).dot(&d) / dd).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + d * t)).norm()
}

/// The orientation of `c` from the line `a -> b`: the sign of the cross product.
fn orient(a: Vector2<f64>, b: Vector2<f64>, c: Vector2<f64>) -> f64 {
    (b - a).perp(&(c - a))
}

/// Whether `p` lies on the closed segment `a -> b`.
fn on_segment(p: Vector2<f64>, a: Vector2<f64>, b: Vector2<f64>) -> bool {
    orient(a, b, p) == 0.0
        && p.x >= a.x.min(b.x)
        && p.x <= a.x.max(b.x)
        && p.y >= a.y.min(b.y)
        && p.y <= a.y.max(b.y)
}

/// Whether the closed segments `p -> q` and `a -> b` share a point.
fn segments_meet(p: Vector2<f64>, q: Vector2<f64>, a: Vector2<f64>, b: Vector2<f64>) -> bool {
    let (d1, d2) = (orient(a, b, p), orient(a, b, q));
    let (d3, d4) = (orient(p, q, a), orient(p, q, b));
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    on_segment(p, a, b) || on_segment(q, a, b) || on_segment(a, p, q) || on_segment(b, p, q)
}

/// The first pair of edges that do not share a vertex and meet, if any: the
/// outline is then not simple. Quadratic in the vertices, which
/// [`MAX_PRISM_VERTICES`] bounds (a footprint has tens; a sweep line would
/// be faster only for outlines no building has).
fn first_crossing(pts: &[Vector2<f64>]) -> Option<(usize, usize)> {
    let n = pts.len();
    for i in 0..n {
        let (a, b) = (pts[i], pts[(i + 1) % n]);
        for j in i + 1..n {
            // Adjacent edges share a vertex; so do the last and the first.
            if j == i + 1 || (i == 0 && j == n - 1) {
                continue;
            }
            if segments_meet(a, b, pts[j], pts[(j + 1) % n]) {
                return Some((i, j));
            }
        }
    }
    // Adjacent edges folding back onto each other (a spike) need no test of
    // their own: the edge after the spike starts on the edge before it, and
    // the two are not adjacent once there are four vertices (with three,
    // the outline has no area).
    None
}

/// Side of a grid cell, metres: about a city block's building, so that a
/// cell lists a few.
pub const GRID_CELL_M: f64 = 16.0;

/// Most prisms whose tests a query of [`Prisms`] remembers, so that a
/// building listed in several cells is tested once: a bitset of 128 bytes
/// on the stack, cleared each query (a larger one cost more to clear than
/// it saved). A city window holds a few hundred buildings; past this each
/// is tested in every cell that lists it, the same answers a little slower.
pub const MAX_PRISMS_REMEMBERED: usize = 1024;

/// Up to this many buildings a line of sight tests each one's box in turn
/// rather than walking the grid: cheaper for a window's hundred.
const LINEAR_SCAN_MAX: usize = 128;

/// Most cells a grid may have; a larger city gets larger cells.
const MAX_GRID_CELLS: usize = 1 << 16;

/// A scenario's prisms and the grid that finds them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Prisms {
    prisms: Vec<Prism>,
    /// The grid's south-west corner, metres.
    origin: Vector2<f64>,
    cell_m: f64,
    cols: usize,
    rows: usize,
    /// For each cell (row-major), the prisms whose bounding box touches it.
    cells: Vec<Vec<u32>>,
    /// The tallest roof, metres: a segment above it meets nothing.
    top_m: f64,
    /// Each prism's [`Prism::enclosing_cylinder`], computed once: the map
    /// as the shield and collision prevention know it, every tick.
    enclosing: Vec<Cylinder>,
}

impl Prisms {
    /// The prisms and their grid.
    pub fn new(prisms: Vec<Prism>) -> Prisms {
        if prisms.is_empty() {
            return Prisms::default();
        }
        let (mut lo, mut hi) = prisms[0].bounds();
        for p in &prisms {
            lo = lo.inf(&p.lo);
            hi = hi.sup(&p.hi);
        }
        let extent = hi - lo;
        let mut cell_m = GRID_CELL_M;
        let dims = |cell: f64| {
            (
                (extent.x / cell).floor() as usize + 1,
                (extent.y / cell).floor() as usize + 1,
            )
        };
        while {
            let (c, r) = dims(cell_m);
            c.saturating_mul(r) > MAX_GRID_CELLS
        } {
            cell_m *= 2.0;
        }
        let (cols, rows) = dims(cell_m);
        let mut grid = Prisms {
            prisms: Vec::new(),
            origin: lo,
            cell_m,
            cols,
            rows,
            cells: vec![Vec::new(); cols * rows],
            top_m: prisms.iter().map(Prism::height_m).fold(0.0, f64::max),
            enclosing: Vec::new(),
        };
        for (idx, p) in prisms.iter().enumerate() {
            let (c0, r0) = grid.cell_of(p.lo);
            let (c1, r1) = grid.cell_of(p.hi);
            for r in r0..=r1 {
                for c in c0..=c1 {
                    grid.cells[r * cols + c].push(idx as u32);
                }
            }
        }
        grid.enclosing = prisms.iter().map(Prism::enclosing_cylinder).collect();
        grid.prisms = prisms;
        grid
    }

    /// Each prism's [`Prism::enclosing_cylinder`], in order.
    pub fn enclosing(&self) -> &[Cylinder] {
        &self.enclosing
    }

    /// The prisms, in the order given.
    pub fn as_slice(&self) -> &[Prism] {
        &self.prisms
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.prisms.is_empty()
    }

    /// How many there are.
    pub fn len(&self) -> usize {
        self.prisms.len()
    }

    /// The cell holding `p`, clamped to the grid.
    fn cell_of(&self, p: Vector2<f64>) -> (usize, usize) {
        // `as` truncates, which for the non-negative is the floor.
        let f = |v: f64, n: usize| ((v / self.cell_m).max(0.0) as usize).min(n - 1);
        let rel = p - self.origin;
        (f(rel.x, self.cols), f(rel.y, self.rows))
    }

    /// The prisms listed in the cell of `p`; none when `p` is off the grid.
    fn near(&self, p: Vector2<f64>) -> &[u32] {
        let rel = p - self.origin;
        let (w, h) = (
            self.cols as f64 * self.cell_m,
            self.rows as f64 * self.cell_m,
        );
        if self.prisms.is_empty() || !(rel.x >= 0.0 && rel.y >= 0.0 && rel.x < w && rel.y < h) {
            return &[];
        }
        let (c, r) = self.cell_of(p);
        &self.cells[r * self.cols + c]
    }

    // The four queries below are inlined down to the emptiness test: a
    // scenario without polygons (every paper arena) asks them every tick,
    // and paid a call for nothing each time.

    /// Whether a prism [`Prism::contains`] `p`.
    #[inline]
    pub fn contains(&self, p: &Vector3<f64>) -> bool {
        !self.prisms.is_empty() && self.contains_any(p)
    }

    fn contains_any(&self, p: &Vector3<f64>) -> bool {
        p.z <= self.top_m
            && self
                .near(p.xy())
                .iter()
                .any(|&i| self.prisms[i as usize].contains(p))
    }

    /// Whether `p` is [`Prism::within`] `clearance_m` of a prism.
    #[inline]
    pub fn within(&self, p: &Vector3<f64>, clearance_m: f64) -> bool {
        !self.prisms.is_empty() && self.within_any(p, clearance_m)
    }

    fn within_any(&self, p: &Vector3<f64>, clearance_m: f64) -> bool {
        if p.z > self.top_m + clearance_m {
            return false;
        }
        let c = Vector2::new(clearance_m, clearance_m);
        let (c0, r0) = self.cell_of(p.xy() - c);
        let (c1, r1) = self.cell_of(p.xy() + c);
        (r0..=r1).any(|r| {
            (c0..=c1).any(|col| {
                self.cells[r * self.cols + col]
                    .iter()
                    .any(|&i| self.prisms[i as usize].within(p, clearance_m))
            })
        })
    }

    /// Whether a prism's footprint [`Prism::covers`] the ground point `p`.
    #[inline]
    pub fn covers(&self, p: Vector2<f64>) -> bool {
        !self.prisms.is_empty() && self.covers_any(p)
    }

    fn covers_any(&self, p: Vector2<f64>) -> bool {
        self.near(p)
            .iter()
            .any(|&i| self.prisms[i as usize].covers(p))
    }

    /// Whether a prism [`Prism::blocks`] the segment of `sight`.
    ///
    /// The part of the segment at or below the tallest roof is walked
    /// column by column of the grid; in each column, the cells between the
    /// lowest and highest y the segment reaches there (widened by a
    /// micrometre against rounding) are visited, and their prisms tested.
    #[inline]
    pub fn blocks(&self, sight: &Sight) -> bool {
        !self.prisms.is_empty() && self.blocks_any(sight)
    }

    fn blocks_any(&self, sight: &Sight) -> bool {
        if self.prisms.len() <= LINEAR_SCAN_MAX {
            return self.prisms.iter().any(|pr| pr.blocks(sight));
        }
        // Clip to 0 <= z <= top, as each prism clips to its own roof;
        // widened a little, since the cells only choose which to test.
        let Some((t0, t1)) = sight.slab(self.top_m, 1e-9) else {
            return false;
        };
        let (a, d) = (sight.from(), sight.to() - sight.from());
        let p = a.xy() + d.xy() * t0 - self.origin;
        let q = a.xy() + d.xy() * t1 - self.origin;
        if !(p.x.is_finite() && p.y.is_finite() && q.x.is_finite() && q.y.is_finite()) {
            // Not a segment a vehicle flies; test every prism.
            return self.prisms.iter().any(|pr| pr.blocks(sight));
        }
        let (p, q) = if p.x <= q.x { (p, q) } else { (q, p) };
        let eps = 1e-6;
        let cell = self.cell_m;
        let col_of = |x: f64| floor(x / cell);
        let (c_lo, c_hi) = (col_of(p.x - eps), col_of(q.x + eps));
        let (c_lo, c_hi) = (c_lo.max(0.0), c_hi.min(self.cols as f64 - 1.0));
        if c_lo > c_hi {
            return false;
        }
        // Which buildings this query tested, one bit each: a building listed
        // in several cells is tested once. On the stack, and only the words
        // the scenario's buildings need are cleared.
        let mut bits = [0u64; MAX_PRISMS_REMEMBERED / 64];
        let words = self.prisms.len().div_ceil(64);
        let mut tested = bits.get_mut(..words);
        // Nearly vertical seen from above: one column, the whole y range.
        let steep = q.x - p.x < 1e-6;
        let y_at = |x: f64| p.y + (q.y - p.y) * ((x - p.x) / (q.x - p.x)).clamp(0.0, 1.0);
        for c in c_lo as usize..=c_hi as usize {
            let (ya, yb) = if steep {
                (p.y, q.y)
            } else {
                let x0 = (c as f64 * cell).max(p.x);
                let x1 = ((c + 1) as f64 * cell).min(q.x);
                (y_at(x0), y_at(x1))
            };
            let (y0, y1) = (ya.min(yb) - eps, ya.max(yb) + eps);
            let (r_lo, r_hi) = (
                floor(y0 / cell).max(0.0),
                floor(y1 / cell).min(self.rows as f64 - 1.0),
            );
            if r_lo > r_hi {
                continue;
            }
            for r in r_lo as usize..=r_hi as usize {
                for &i in &self.cells[r * self.cols + c] {
                    // A building spans several cells: test it once.
                    if let Some(tested) = tested.as_deref_mut() {
                        let (word, bit) = (i as usize / 64, 1u64 << (i % 64));
                        if tested[word] & bit != 0 {
                            continue;
                        }
                        tested[word] |= bit;
                    }
                    if self.prisms[i as usize].blocks(sight) {
                        return true;
                    }
                }
            }
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
        Vector3::new(x, y, z)
    }

    /// An L-shaped building: a 20 x 20 m square with its north-east
    /// quarter missing, 30 m tall.
    fn ell() -> Prism {
        Prism::new(
            &[
                [0.0, 0.0],
                [20.0, 0.0],
                [20.0, 10.0],
                [10.0, 10.0],
                [10.0, 20.0],
                [0.0, 20.0],
            ],
            30.0,
        )
        .unwrap()
    }

    #[test]
    fn outlines_are_checked() {
        let check = |outline: &[[f64; 2]], h: f64, expected: Result<usize, PrismError>| {
            assert_eq!(
                Prism::new(outline, h).map(|p| p.outline().len()),
                expected,
                "{outline:?}"
            );
        };
        let square = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        check(&square, 5.0, Ok(4));
        // Closed (OpenStreetMap repeats the first node), clockwise, doubled vertices.
        check(
            &[
                [0.0, 0.0],
                [0.0, 1.0],
                [0.0, 1.0],
                [1.0, 1.0],
                [1.0, 0.0],
                [0.0, 0.0],
            ],
            5.0,
            Ok(4),
        );
        check(
            &square[..2],
            5.0,
            Err(PrismError::TooFewVertices { found: 2 }),
        );
        check(
            &[[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]],
            5.0,
            Err(PrismError::NoArea),
        );
        // A bow tie.
        check(
            &[[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]],
            5.0,
            Err(PrismError::SelfIntersecting {
                first: 0,
                second: 2,
            }),
        );
        check(&square, 0.0, Err(PrismError::BadHeight { height_m: 0.0 }));
        check(&square, f64::NAN, Err(PrismError::NotFinite));
        check(
            &[[0.0, 0.0], [f64::INFINITY, 0.0], [1.0, 1.0]],
            5.0,
            Err(PrismError::NotFinite),
        );
        let many: Vec<[f64; 2]> = (0..=MAX_PRISM_VERTICES + 1)
            .map(|i| {
                let a = i as f64 / (MAX_PRISM_VERTICES + 2) as f64 * std::f64::consts::TAU;
                [a.cos(), a.sin()]
            })
            .collect();
        check(
            &many,
            5.0,
            Err(PrismError::TooManyVertices { found: many.len() }),
        );
        // A spike folding back along an edge.
        check(
            &[[0.0, 0.0], [2.0, 0.0], [1.0, 0.0], [1.0, 1.0]],
            5.0,
            Err(PrismError::SelfIntersecting {
                first: 0,
                second: 2,
            }),
        );
    }

    #[test]
    fn clockwise_outlines_turn_counter_clockwise() {
        let p = Prism::new(&[[0.0, 0.0], [0.0, 4.0], [3.0, 4.0], [3.0, 0.0]], 5.0).unwrap();
        assert_eq!(p.area_m2(), 12.0);
        assert_eq!(ell().area_m2(), 300.0);
    }

    #[test]
    fn collision_in_a_concave_footprint() {
        let b = ell();
        assert!(b.contains(&v(5.0, 5.0, 10.0)));
        assert!(b.contains(&v(15.0, 5.0, 30.0)), "under the roof's edge");
        assert!(!b.contains(&v(15.0, 15.0, 10.0)), "in the missing quarter");
        assert!(!b.contains(&v(5.0, 5.0, 30.01)), "above the roof");
        assert!(b.contains(&v(10.0, 15.0, 1.0)), "on the inner wall");
        assert!(b.contains(&v(20.0, 0.0, 1.0)), "on a corner");
        assert!(!b.contains(&v(20.0001, 5.0, 1.0)), "just outside");
    }

    #[test]
    fn occlusion_hand_computed_cases() {
        let b = ell();
        let check = |from: Vector3<f64>, to: Vector3<f64>, expected: bool| {
            for (a, c) in [(from, to), (to, from)] {
                assert_eq!(b.blocks(&Sight::new(&a, &c)), expected, "{a:?} -> {c:?}");
            }
        };
        // Through the missing quarter, diagonally, from a corner to the far
        // corner outside: the line y = x + 0 from (11, 11) to (30, 30) stays clear.
        check(v(11.0, 11.0, 5.0), v(30.0, 30.0, 0.0), false);
        // Across the middle of the south wing, low: blocked.
        check(v(-5.0, 5.0, 5.0), v(25.0, 5.0, 5.0), true);
        // Across the same wing above the roof: clear.
        check(v(-5.0, 5.0, 31.0), v(25.0, 5.0, 31.0), false);
        // From 60 m at x = -10 down to the ground at x = 30 (z = 45 - 1.5 x),
        // across y = 5: it is 45 m at the west wall and 15 m at the east
        // wall (x = 20), below the 30 m roof there: blocked.
        check(v(-10.0, 5.0, 60.0), v(30.0, 5.0, 0.0), true);
        // The same across y = 15, where the building ends at x = 10
        // (z = 30 there, grazing the roof's edge): blocked, closed test.
        check(v(-10.0, 15.0, 60.0), v(30.0, 15.0, 0.0), true);
        // From 80 m: z = 80 - 2 (x + 10), 60 m at x = 0 and 40 m at x = 10:
        // over the roof.
        check(v(-10.0, 15.0, 80.0), v(30.0, 15.0, 0.0), false);
        // Straight down onto the roof, and beside the building.
        check(v(5.0, 5.0, 50.0), v(5.0, 5.0, 0.0), true);
        check(v(15.0, 15.0, 50.0), v(15.0, 15.0, 0.0), false);
        // A target inside the footprint (its road under the roof).
        check(v(50.0, 50.0, 40.0), v(5.0, 5.0, 0.0), true);
        // Along the outside of the inner wall, touching it: closed, blocked.
        check(v(10.0, 25.0, 5.0), v(10.0, 12.0, 5.0), true);
        check(v(10.5, 25.0, 5.0), v(10.5, 12.0, 5.0), false);
    }

    #[test]
    fn a_square_prism_agrees_with_its_tests_on_random_segments() {
        // Against an independent reference: a square is the box
        // 0 <= x, y <= 10, 0 <= z <= 20, and a segment meets a box when the
        // slab intervals of its parameter overlap.
        let b = Prism::new(&[[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]], 20.0).unwrap();
        let slab = |a: f64, d: f64, lo: f64, hi: f64| -> (f64, f64) {
            if d.abs() < 1e-12 {
                if a >= lo && a <= hi {
                    (f64::NEG_INFINITY, f64::INFINITY)
                } else {
                    (f64::INFINITY, f64::NEG_INFINITY)
                }
            } else {
                let (t0, t1) = ((lo - a) / d, (hi - a) / d);
                (t0.min(t1), t0.max(t1))
            }
        };
        let mut rng = Rng::new(7);
        let mut hits = 0;
        for _ in 0..20_000 {
            let mut r = || rng.range_f64(-20.0, 30.0);
            let a = v(r(), r(), r().abs());
            let c = v(r(), r(), r().abs());
            let d = c - a;
            let (mut lo, mut hi) = (0.0f64, 1.0f64);
            for (s, (l, h)) in [(0, (0.0, 10.0)), (1, (0.0, 10.0)), (2, (0.0, 20.0))] {
                let (t0, t1) = slab(a[s], d[s], l, h);
                lo = lo.max(t0);
                hi = hi.min(t1);
            }
            let expected = lo <= hi;
            hits += usize::from(expected);
            assert_eq!(b.blocks(&Sight::new(&a, &c)), expected, "{a:?} -> {c:?}");
        }
        assert!(hits > 2_000, "the draw tests both answers ({hits} hits)");
    }

    #[test]
    fn the_enclosing_cylinder_holds_the_prism() {
        let b = ell();
        let c = b.enclosing_cylinder();
        for p in b.outline() {
            assert!(c.contains(&v(p.x, p.y, 30.0)), "{p:?}");
        }
        assert_eq!(c.center, Vector2::new(10.0, 10.0));
        assert!((c.radius_m - 200f64.sqrt()).abs() < 1e-9);
    }

    #[test]
    fn the_grid_answers_as_testing_every_prism() {
        // A random city of rectangles and triangles; random points and
        // segments, some long, some vertical, some above every roof.
        let mut rng = Rng::new(11);
        let mut prisms = Vec::new();
        for _ in 0..150 {
            let (x, y) = (rng.range_f64(0.0, 400.0), rng.range_f64(0.0, 400.0));
            let (w, h) = (rng.range_f64(2.0, 40.0), rng.range_f64(2.0, 40.0));
            let outline = if rng.chance(0.5) {
                vec![[x, y], [x + w, y], [x + w, y + h], [x, y + h]]
            } else {
                vec![[x, y], [x + w, y], [x, y + h]]
            };
            prisms.push(Prism::new(&outline, rng.range_f64(3.0, 40.0)).unwrap());
        }
        let all = Prisms::new(prisms.clone());
        assert!(all.cells.len() > 100, "a grid, not one cell");
        let (mut blocked, mut inside) = (0, 0);
        for k in 0..20_000 {
            let a = v(
                rng.range_f64(-50.0, 450.0),
                rng.range_f64(-50.0, 450.0),
                rng.range_f64(0.0, 60.0),
            );
            let b = match k % 4 {
                0 => v(a.x, a.y, 0.0),
                1 => v(
                    a.x + rng.range_f64(-20.0, 20.0),
                    a.y + rng.range_f64(-20.0, 20.0),
                    0.0,
                ),
                _ => v(
                    rng.range_f64(-50.0, 450.0),
                    rng.range_f64(-50.0, 450.0),
                    0.0,
                ),
            };
            let sight = Sight::new(&a, &b);
            let expected = prisms.iter().any(|p| p.blocks(&sight));
            blocked += usize::from(expected);
            assert_eq!(all.blocks(&sight), expected, "{a:?} -> {b:?}");
            let expected = prisms.iter().any(|p| p.contains(&a));
            inside += usize::from(expected);
            assert_eq!(all.contains(&a), expected, "{a:?}");
        }
        assert!(
            blocked > 1_000 && inside > 100,
            "{blocked} blocked, {inside} inside"
        );
    }
}
