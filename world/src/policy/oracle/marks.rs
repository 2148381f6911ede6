//! What each cell holds at each tick, for the planner: [`VISIBLE`],
//! [`COLLIDED`] or [`NOTHING`], judged by Algorithm 1's own branch
//! ([`judged`]). [`Sights`] judges every tick's visible cells once per
//! episode; [`Marks`] holds one tick's verdicts for every cell.

use nalgebra::Vector3;

use super::grid::{span, Grid, Stamped, SLACK_M};
use crate::env::judge;
use crate::geometry::Cylinder;
use crate::prism::Prisms;
use crate::reward::RewardBranch;
use crate::scenario::Scenario;

/// What a cell holds at one tick, for the planner.
pub(super) const NOTHING: u8 = 0;
pub(super) const VISIBLE: u8 = 1;
pub(super) const COLLIDED: u8 = 2;

/// What one cell holds: Algorithm 1's own branch, so that the planner and
/// the world cannot disagree.
pub(super) fn judged(
    s: &Scenario,
    obstacles: &[Cylinder],
    uav: &Vector3<f64>,
    target: &Vector3<f64>,
) -> u8 {
    let facts = judge(&s.fov, obstacles, &s.prisms, uav, target);
    match s.reward.reward(&facts, &mut 0).1 {
        RewardBranch::Visible => VISIBLE,
        RewardBranch::Collision => COLLIDED,
        _ => NOTHING,
    }
}

/// Every tick's visible cells, judged once per episode for the planner's
/// passes to share: the judgement costs more than the passes' moves.
pub(super) struct Sights {
    /// Grid indices, tick by tick (tick 0, never scored, has none).
    cells: Vec<u32>,
    /// Where each tick's cells start in `cells`, and where the last ends.
    first: Vec<usize>,
    /// Per tick, the box around its visible cells: x from, x to, y from,
    /// y to (empty where from exceeds to).
    pub(super) boxes: Vec<[f64; 4]>,
    /// Per tick `t`, how many ticks from `t` on have a visible cell (one
    /// more entry, 0, past the last tick).
    pub(super) ahead: Vec<i32>,
}

impl Sights {
    pub(super) fn new(grid: &Grid, s: &Scenario, future: &crate::env::Foresight) -> Sights {
        let ticks = future.target.len() - 1;
        let mut out = Sights {
            cells: Vec::new(),
            first: vec![0, 0],
            boxes: vec![[
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
            ]],
            ahead: vec![0; ticks + 2],
        };
        for t in 1..=ticks {
            let (target, obstacles) = (&future.target[t], &future.obstacles[t][..]);
            let mut b = out.boxes[0];
            for (l, &alt) in grid.alts.iter().enumerate() {
                let half = s.fov.half_width_m(alt);
                for iy in span(&grid.ys, target.y - half, target.y + half) {
                    for ix in span(&grid.xs, target.x - half, target.x + half) {
                        let (x, y) = (grid.xs[ix], grid.ys[iy]);
                        let uav = Vector3::new(x, y, alt);
                        if judged(s, obstacles, &uav, target) == VISIBLE {
                            out.cells.push(grid.index(ix, iy, l) as u32);
                            b = [b[0].min(x), b[1].max(x), b[2].min(y), b[3].max(y)];
                        }
                    }
                }
            }
            out.first.push(out.cells.len());
            out.boxes.push(b);
        }
        for t in (0..=ticks).rev() {
            let seen = out.first[t + 1] > out.first[t];
            out.ahead[t] = out.ahead[t + 1] + i32::from(seen);
        }
        out
    }

    pub(super) fn at(&self, t: usize) -> &[u32] {
        &self.cells[self.first[t]..self.first[t + 1]]
    }
}

/// What every cell holds at one tick: judged for the cells that could be
/// visible or inside a building (boxes around the target's footprint and
/// the buildings), [`NOTHING`] for all others, stamped with the tick.
pub(super) struct Marks {
    held: Stamped,
    tick: u32,
    /// The cells inside a building over a polygon: the same every tick,
    /// since those stand still.
    in_prisms: Vec<u32>,
}

impl Marks {
    pub(super) fn new(grid: &Grid, prisms: &Prisms) -> Marks {
        let mut in_prisms = Vec::new();
        for (l, &alt) in grid.alts.iter().enumerate() {
            for p in prisms
                .as_slice()
                .iter()
                .filter(|p| alt <= p.height_m() + SLACK_M)
            {
                let (lo, hi) = p.bounds();
                for iy in span(&grid.ys, lo.y, hi.y) {
                    for ix in span(&grid.xs, lo.x, hi.x) {
                        if p.contains(&grid.position((ix, iy, l))) {
                            in_prisms.push(grid.index(ix, iy, l) as u32);
                        }
                    }
                }
            }
        }
        Marks {
            held: Stamped::new(grid.cells()),
            tick: 0,
            in_prisms,
        }
    }

    /// What cell `i` (by its grid index) holds at the tick last set.
    pub(super) fn get(&self, i: usize) -> u8 {
        self.held.get(i, self.tick).map_or(NOTHING, |v| v as u8)
    }

    /// Tick `t` from its visible cells judged beforehand ([`Sights`]) and
    /// the buildings at `obstacles`: the same marks as judging every box
    /// (`Marks::set`, the tests' reference), since a cell inside a building
    /// is judged collided before anything else and every other cell is
    /// visible or holds nothing.
    pub(super) fn set_from(
        &mut self,
        grid: &Grid,
        visible: &[u32],
        obstacles: &[Cylinder],
        t: usize,
    ) {
        self.tick = t as u32 + 1;
        for &i in visible {
            self.held.set(i as usize, self.tick, VISIBLE.into());
        }
        for (l, &alt) in grid.alts.iter().enumerate() {
            for o in obstacles.iter().filter(|o| alt <= o.height_m + SLACK_M) {
                let r = o.radius_m;
                for iy in span(&grid.ys, o.center.y - r, o.center.y + r) {
                    for ix in span(&grid.xs, o.center.x - r, o.center.x + r) {
                        if o.contains(&grid.position((ix, iy, l))) {
                            let i = grid.index(ix, iy, l);
                            self.held.set(i, self.tick, COLLIDED.into());
                        }
                    }
                }
            }
        }
        for &i in &self.in_prisms {
            self.held.set(i as usize, self.tick, COLLIDED.into());
        }
    }

    /// Judge tick `t`'s boxes: the target at `target`, the buildings at
    /// `obstacles` (the tests' whole-grid reference judges this way, apart
    /// from [`Sights`]).
    #[cfg(test)]
    pub(super) fn set(
        &mut self,
        grid: &Grid,
        s: &Scenario,
        (target, obstacles): (&Vector3<f64>, &[Cylinder]),
        t: usize,
    ) {
        // Stamps start at 1, so a fresh buffer holds nothing.
        self.tick = t as u32 + 1;
        let mut judge_box = |xr: std::ops::Range<usize>, yr: std::ops::Range<usize>, l: usize| {
            for iy in yr {
                for ix in xr.clone() {
                    let uav = Vector3::new(grid.xs[ix], grid.ys[iy], grid.alts[l]);
                    let held = judged(s, obstacles, &uav, target);
                    self.held.set(grid.index(ix, iy, l), self.tick, held.into());
                }
            }
        };
        for (l, &alt) in grid.alts.iter().enumerate() {
            let half = s.fov.half_width_m(alt);
            judge_box(
                span(&grid.xs, target.x - half, target.x + half),
                span(&grid.ys, target.y - half, target.y + half),
                l,
            );
            for o in obstacles.iter().filter(|o| alt <= o.height_m + SLACK_M) {
                let r = o.radius_m;
                judge_box(
                    span(&grid.xs, o.center.x - r, o.center.x + r),
                    span(&grid.ys, o.center.y - r, o.center.y + r),
                    l,
                );
            }
            for p in s
                .prisms
                .as_slice()
                .iter()
                .filter(|p| alt <= p.height_m() + SLACK_M)
            {
                let (lo, hi) = p.bounds();
                judge_box(span(&grid.xs, lo.x, hi.x), span(&grid.ys, lo.y, hi.y), l);
            }
        }
    }
}
