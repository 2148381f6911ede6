//! The reference the planner is pinned to in tests: the programme over
//! every cell of the grid at every tick, with no bound and no reach.

use nalgebra::Vector3;

use super::grid::{axis, Grid};
use super::marks::{judged, Marks, COLLIDED, NOTHING, VISIBLE};
use super::CRASH;
use crate::env::World;
use crate::scenario::CollisionMode;
use crate::uav::Action;

/// The planner as it was before it kept to the cells in reach: the same
/// programme over every cell of the grid at every tick, kept here as the
/// reference the planner must agree with move for move.
pub(super) fn solve_full_grid(world: &World) -> (Vec<Action>, u32) {
    let s = world.scenario();
    let spec = &s.uav;
    let actions = spec.actions();
    let (lo, hi) = (-spec.margin_m, s.side_m + spec.margin_m);
    let uav = world.uav();
    let (xs, ix0) = axis(uav.x_m, spec.step_m, lo, hi);
    let (ys, iy0) = axis(uav.y_m, spec.step_m, lo, hi);
    let alts: Vec<f64> = (0..spec.n_levels).map(|l| spec.altitude_m(l)).collect();
    let grid = Grid { xs, ys, alts };
    let n = grid.cells();
    let (nx, ny, nl) = (grid.xs.len(), grid.ys.len(), grid.alts.len());

    // Where each move leads from each cell (a move off the grid stays put).
    let mut next = vec![0u32; n * actions.len()];
    for l in 0..nl {
        for iy in 0..ny {
            for ix in 0..nx {
                let c = grid.index(ix, iy, l);
                for (k, a) in actions.iter().enumerate() {
                    let (dx, dy) = a.horizontal();
                    let (dx, dy) = (f64::from(dx), f64::from(dy));
                    let step = |i: usize, d: f64, len: usize| {
                        let j = i as i64 + d as i64;
                        if (0..len as i64).contains(&j) {
                            j as usize
                        } else {
                            i
                        }
                    };
                    let jl = (l as i64 + i64::from(a.level_delta())).clamp(0, nl as i64 - 1);
                    next[c * actions.len() + k] =
                        grid.index(step(ix, dx, nx), step(iy, dy, ny), jl as usize) as u32;
                }
            }
        }
    }

    let future = world.foresee();
    let ticks = future.target.len() - 1;
    let ends = s.on_collision == CollisionMode::End;
    let mut marks = Marks::new(&grid, &future.prisms);
    let mut later = vec![0i32; n];
    let mut now = vec![0i32; n];
    let mut choice = vec![0u8; ticks * n];
    // The world's swept test of moving buildings, move by move with no
    // pruning: the reference for `Sweeps`' cells near them.
    let at = |c: usize| {
        let (ix, iy, l) = (c % nx, c / nx % ny, c / (nx * ny));
        Vector3::new(grid.xs[ix], grid.ys[iy], grid.alts[l])
    };
    let dynamic: Vec<usize> = (0..world.layout().len())
        .filter(|&i| world.layout()[i].is_dynamic())
        .collect();
    let swept = |t: usize, c: usize, d: usize| {
        dynamic.iter().any(|&i| {
            future.obstacles[t][i].swept_hit(future.obstacles[t + 1][i].center, &at(c), &at(d))
        })
    };
    for t in (0..ticks).rev() {
        marks.set(
            &grid,
            s,
            (&future.target[t + 1], &future.obstacles[t + 1]),
            t + 1,
        );
        for c in 0..n {
            let mut best = (i32::MIN, 0u8);
            for k in 0..actions.len() {
                let d = next[c * actions.len() + k] as usize;
                let v = match marks.get(d) {
                    _ if swept(t, c, d) && ends => CRASH,
                    _ if swept(t, c, d) => later[d],
                    COLLIDED if ends => CRASH,
                    COLLIDED | NOTHING => later[d],
                    _ => 1 + later[d],
                };
                if v > best.0 {
                    best = (v, k as u8);
                }
            }
            now[c] = best.0;
            choice[t * n + c] = best.1;
        }
        std::mem::swap(&mut now, &mut later);
    }

    // Read the plan forwards from the start cell, counting what it scores.
    let mut c = grid.index(ix0, iy0, uav.level as usize);
    let mut plan = Vec::with_capacity(ticks);
    let mut visible = 0;
    for t in 0..ticks {
        let k = usize::from(choice[t * n + c]);
        plan.push(actions[k]);
        let from = c;
        c = next[c * actions.len() + k] as usize;
        let verdict = match swept(t, from, c) {
            true => COLLIDED,
            false => judged(s, &future.obstacles[t + 1], &at(c), &future.target[t + 1]),
        };
        match verdict {
            VISIBLE => visible += 1,
            COLLIDED if ends => break,
            _ => {}
        }
    }
    (plan, visible)
}
