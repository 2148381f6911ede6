//! The cells the UAV can be in: a horizontal grid, made with the same
//! additions as the UAV's own moves, times its height levels; and
//! [`Stamped`], the per-cell buffer the planner's passes share.

use nalgebra::Vector3;

use crate::uav::Action;

/// Tolerance when picking candidate cells; every candidate is then judged
/// exactly.
pub(super) const SLACK_M: f64 = 1e-6;

/// The positions one axis of the UAV can reach from `start`, ascending, made
/// with the same additions and range test as [`crate::uav::Uav::apply`].
pub(super) fn axis(start: f64, step: f64, lo: f64, hi: f64) -> (Vec<f64>, usize) {
    let mut below = Vec::new();
    let mut x = start;
    while (lo..=hi).contains(&(x - step)) {
        x -= step;
        below.push(x);
    }
    below.reverse();
    let origin = below.len();
    let mut xs = below;
    xs.push(start);
    let mut x = start;
    while (lo..=hi).contains(&(x + step)) {
        x += step;
        xs.push(x);
    }
    (xs, origin)
}

/// Indices `i` with `xs[i]` in `[a, b]`, `xs` ascending.
pub(super) fn span(xs: &[f64], a: f64, b: f64) -> std::ops::Range<usize> {
    xs.partition_point(|&x| x < a - SLACK_M)..xs.partition_point(|&x| x <= b + SLACK_M)
}

/// The cells the UAV could be in: a horizontal grid times the height levels.
pub(super) struct Grid {
    pub(super) xs: Vec<f64>,
    pub(super) ys: Vec<f64>,
    pub(super) alts: Vec<f64>,
}

impl Grid {
    pub(super) fn cells(&self) -> usize {
        self.xs.len() * self.ys.len() * self.alts.len()
    }

    pub(super) fn index(&self, ix: usize, iy: usize, level: usize) -> usize {
        (level * self.ys.len() + iy) * self.xs.len() + ix
    }

    /// The cell at grid index `i`, on a grid `nx` by `ny` cells a level.
    pub(super) fn cell(&self, i: usize, nx: usize, ny: usize) -> Cell {
        (i % nx, i / nx % ny, i / (nx * ny))
    }

    pub(super) fn position(&self, (ix, iy, l): Cell) -> Vector3<f64> {
        Vector3::new(self.xs[ix], self.ys[iy], self.alts[l])
    }

    /// Where `a` leads from `cell`: a move off the grid stays put, a level
    /// change is clamped, as [`crate::uav::Uav::apply`] does.
    pub(super) fn after(&self, (ix, iy, l): Cell, a: Action) -> Cell {
        let step = |i: usize, d: i8, len: usize| match i.checked_add_signed(isize::from(d)) {
            Some(j) if j < len => j,
            _ => i,
        };
        let (dx, dy) = a.horizontal();
        let top = self.alts.len() as i64 - 1;
        let jl = (l as i64 + i64::from(a.level_delta())).clamp(0, top);
        (
            step(ix, dx, self.xs.len()),
            step(iy, dy, self.ys.len()),
            jl as usize,
        )
    }
}

/// A cell by its indices: x, y, height level.
pub(super) type Cell = (usize, usize, usize);

/// Per grid cell, a 32-bit value valid only for the tag (a tick) it was
/// written with, which shares its word: a tick overwrites the cells it
/// touches instead of clearing the grid, and a lookup reads one word (the
/// planner's passes look up cells all over its kept set, and two threads
/// share a core's caches). Zeroed on allocation and tags start at 1, so a
/// new buffer holds nothing and its pages are touched only where the
/// planner goes.
pub(super) struct Stamped(Vec<u64>);

impl Stamped {
    pub(super) fn new(cells: usize) -> Stamped {
        Stamped(vec![0; cells])
    }

    pub(super) fn get(&self, i: usize, tag: u32) -> Option<u32> {
        let w = self.0[i];
        ((w >> 32) as u32 == tag).then_some(w as u32)
    }

    pub(super) fn set(&mut self, i: usize, tag: u32, v: u32) {
        self.0[i] = (u64::from(tag) << 32) | u64::from(v);
    }
}
