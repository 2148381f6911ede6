//! The programme over every cell in reach ([`solve_in_reach`]): the
//! planner's fallback where every flight collides, and the reference the
//! branch and bound is tested against. [`Reach`] is the set of cells the UAV
//! can be in after a number of ticks.

use super::grid::{Cell, Grid};
use super::marks::{COLLIDED, NOTHING};
use super::problem::Problem;
use super::CRASH;
use crate::env::World;
use crate::uav::Action;

/// The cells within `radius` moves of `start` (cells counted along x, y and
/// levels, an L1 ball clipped to the grid): all the UAV can reach after
/// `radius` ticks, since a move changes one index by at most one. Stored
/// row by row (one row per level and y), so a cell's index is its row's
/// offset plus its x.
struct Reach {
    /// Per row `level * ny + iy`: the first x, the last x plus one (empty
    /// where equal), and the index of the row's first cell.
    rows: Vec<(u32, u32, u32)>,
    ny: usize,
    len: usize,
}

impl Reach {
    fn new(grid: &Grid, start: Cell, radius: usize) -> Reach {
        let (nx, ny, nl) = (grid.xs.len(), grid.ys.len(), grid.alts.len());
        let mut rows = Vec::with_capacity(nl * ny);
        let mut len = 0;
        for l in 0..nl {
            for iy in 0..ny {
                let off = l.abs_diff(start.2) + iy.abs_diff(start.1);
                let (lo, hi) = match radius.checked_sub(off) {
                    Some(w) => (start.0.saturating_sub(w), (start.0 + w + 1).min(nx)),
                    None => (0, 0),
                };
                rows.push((lo as u32, hi as u32, len as u32));
                len += hi - lo;
            }
        }
        Reach { rows, ny, len }
    }

    /// The index of `cell`, which must be in reach.
    fn index(&self, (ix, iy, l): Cell) -> usize {
        let (lo, hi, off) = self.rows[l * self.ny + iy];
        debug_assert!((lo as usize..hi as usize).contains(&ix));
        off as usize + ix - lo as usize
    }
}

/// The plan [`solve`] makes, over every cell in reach: [`solve`]'s fallback
/// where no flight avoids a collision, and the reference it is tested
/// against.
///
/// The dynamic programme runs backwards in time over the cells the UAV can
/// reach by each tick only ([`Reach`]): a cell in reach at tick `t` leads
/// only to cells in reach at `t + 1`, so its value and its best move are
/// exactly those of a programme over the whole grid, and so is the plan
/// read from the start cell. The moves chosen are stored for those cells
/// only. Planning costs the sum over ticks of the cells in reach: in a
/// 500-tick episode at 2 m a move the reach covers the paper's 100 m arena
/// after about 30 ticks, a 400 m one after about 200 to 400 (it depends on
/// the start junction), and a 1 km one never entirely.
pub(super) fn solve_in_reach(world: &World) -> (Vec<Action>, u32) {
    let mut p = Problem::new(world);
    let (start, ticks, ends) = (p.start, p.ticks, p.ends);
    // Where each tick's chosen moves start in `choice`.
    let mut first = Vec::with_capacity(ticks + 1);
    let mut total = 0;
    for t in 0..ticks {
        first.push(total);
        total += Reach::new(&p.grid, start, t).len;
    }
    first.push(total);
    let mut later_reach = Reach::new(&p.grid, start, ticks);
    let mut later = vec![0i32; later_reach.len];
    let mut now = Vec::new();
    let mut choice = vec![0u8; total];
    for t in (0..ticks).rev() {
        let moving = p.set_tick(t);
        let (grid, marks, sweeps) = (&p.grid, &p.marks, &p.sweeps);
        let reach = Reach::new(grid, start, t);
        now.clear();
        now.resize(reach.len, 0);
        let nx = grid.xs.len();
        for (row, &(lo, hi, off)) in reach.rows.iter().enumerate() {
            let (l, iy) = (row / grid.ys.len(), row % grid.ys.len());
            // Per move: its x step, and where its target row starts in
            // `later` and in `marks` (a move off the grid stays put).
            let mut to = [(0i8, 0usize, 0usize, 0usize, 0usize); Action::ALL.len()];
            for (k, &a) in p.actions.iter().enumerate() {
                let (_, jy, jl) = grid.after((lo as usize, iy, l), a);
                let (jlo, _, joff) = later_reach.rows[jl * grid.ys.len() + jy];
                // The row's cells in reach at t lead to cells in reach at
                // t + 1, so `jx >= jlo` below; the base may wrap on its own.
                let later_base = (joff as usize).wrapping_sub(jlo as usize);
                to[k] = (a.horizontal().0, later_base, grid.index(0, jy, jl), jy, jl);
            }
            for ix in lo as usize..hi as usize {
                let mut best = (i32::MIN, 0u8);
                for (k, &(dx, later_base, mark_base, jy, jl)) in
                    to[..p.actions.len()].iter().enumerate()
                {
                    // Off the grid (below 0 wraps past it) stays put.
                    let jx = ix.wrapping_add_signed(isize::from(dx));
                    let jx = if jx < nx { jx } else { ix };
                    let later_d = later[later_base.wrapping_add(jx)];
                    let swept = moving && sweeps.hit(grid, (ix, iy, l), (jx, jy, jl));
                    let v = match marks.get(mark_base + jx) {
                        _ if swept && ends => CRASH,
                        _ if swept => later_d,
                        COLLIDED if ends => CRASH,
                        COLLIDED | NOTHING => later_d,
                        _ => 1 + later_d,
                    };
                    if v > best.0 {
                        best = (v, k as u8);
                    }
                }
                let i = off as usize + ix - lo as usize;
                now[i] = best.0;
                choice[first[t] + i] = best.1;
            }
        }
        std::mem::swap(&mut now, &mut later);
        later_reach = reach;
    }
    p.read_plan_with(|grid, t, c| {
        usize::from(choice[first[t] + Reach::new(grid, start, t).index(c)])
    })
}
