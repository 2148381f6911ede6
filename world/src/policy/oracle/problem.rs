//! One episode as the planner sees it ([`Problem`]): the grid, the
//! episode foreseen, each tick's verdicts, and the bound on what a flight
//! can still see that lets [`solve`](super::solve::solve) drop cells. The
//! passes over it are in `solve.rs` and `reach.rs`.

use super::grid::{axis, Cell, Grid};
use super::marks::{judged, Marks, Sights, COLLIDED, VISIBLE};
use super::sweeps::Sweeps;
use crate::env::World;
use crate::scenario::CollisionMode;
use crate::uav::Action;

/// One episode as the planner sees it, with its scratch buffers.
pub(super) struct Problem<'w> {
    world: &'w World,
    pub(super) grid: Grid,
    pub(super) start: Cell,
    future: crate::env::Foresight,
    pub(super) ticks: usize,
    pub(super) ends: bool,
    pub(super) actions: &'static [Action],
    sights: Sights,
    pub(super) marks: Marks,
    pub(super) sweeps: Sweeps,
}

impl<'w> Problem<'w> {
    pub(super) fn new(world: &'w World) -> Problem<'w> {
        let s = world.scenario();
        let spec = &s.uav;
        let (lo, hi) = (-spec.margin_m, s.side_m + spec.margin_m);
        let uav = world.uav();
        let (xs, ix0) = axis(uav.x_m, spec.step_m, lo, hi);
        let (ys, iy0) = axis(uav.y_m, spec.step_m, lo, hi);
        let alts: Vec<f64> = (0..spec.n_levels).map(|l| spec.altitude_m(l)).collect();
        let grid = Grid { xs, ys, alts };
        let future = world.foresee();
        let marks = Marks::new(&grid, &future.prisms);
        Problem {
            sights: Sights::new(&grid, s, &future),
            world,
            start: (ix0, iy0, uav.level as usize),
            ticks: future.target.len() - 1,
            future,
            ends: s.on_collision == CollisionMode::End,
            actions: spec.actions(),
            marks,
            sweeps: Sweeps::new(grid.cells()),
            grid,
        }
    }

    /// Judge the move from tick `t` to `t + 1`: the cells at `t + 1` and the
    /// moving buildings between. Returns whether any building moves.
    pub(super) fn set_tick(&mut self, t: usize) -> bool {
        let s = self.world.scenario();
        let f = &self.future;
        self.marks.set_from(
            &self.grid,
            self.sights.at(t + 1),
            &f.obstacles[t + 1],
            t + 1,
        );
        let pair = (&f.obstacles[t][..], &f.obstacles[t + 1][..]);
        self.sweeps
            .set_tick(&self.grid, &s.uav, self.world.layout(), pair, t);
        !self.sweeps.moving.is_empty()
    }

    /// What the move from `from` to `to` between the ticks last set meets.
    pub(super) fn held(&self, moving: bool, from: Cell, to: Cell) -> u8 {
        match moving && self.sweeps.hit(&self.grid, from, to) {
            true => COLLIDED,
            false => self.marks.get(self.grid.index(to.0, to.1, to.2)),
        }
    }

    /// An upper bound on the visible steps a flight from `cell` at tick `t`
    /// can still score, exact where it is at least `need`.
    ///
    /// The bound relaxes the episode to the boxes around each tick's visible
    /// cells, at every height. A flight first sees the target at the first
    /// tick `t + d` whose box is at most `d` moves away (a move changes one
    /// axis by one step), and at best at every later tick with a visible
    /// cell. Where even a first sight at `t + d` could not reach `need`, the
    /// search stops and returns what that sight would score.
    pub(super) fn upper(&self, t: usize, (ix, iy, _): Cell, need: i32) -> i32 {
        let (x, y) = (self.grid.xs[ix], self.grid.ys[iy]);
        let step = self.world.scenario().uav.step_m;
        // Moves along one axis into `lo..=hi` (rounded down by a hair, so
        // the bound stays above the truth).
        let moves = |v: f64, lo: f64, hi: f64| ((lo - v).max(v - hi).max(0.0) / step - 1e-9).ceil();
        for u in t + 1..=self.ticks {
            let ahead = self.sights.ahead[u];
            if ahead < need {
                return ahead;
            }
            let [x0, x1, y0, y1] = self.sights.boxes[u];
            if x0 <= x1 && moves(x, x0, x1) + moves(y, y0, y1) <= (u - t) as f64 {
                return ahead;
            }
        }
        0
    }

    /// The plan from the start cell, with `choose` giving the index of the
    /// move chosen in a cell at a tick, and the visible steps it scores.
    pub(super) fn read_plan_with(
        &mut self,
        choose: impl Fn(&Grid, usize, Cell) -> usize,
    ) -> (Vec<Action>, u32) {
        let s = self.world.scenario();
        let mut c = self.start;
        let mut plan = Vec::with_capacity(self.ticks);
        let mut visible = 0;
        for t in 0..self.ticks {
            let a = self.actions[choose(&self.grid, t, c)];
            plan.push(a);
            let from = c;
            c = self.grid.after(c, a);
            let pair = (
                &self.future.obstacles[t][..],
                &self.future.obstacles[t + 1][..],
            );
            self.sweeps
                .set_tick(&self.grid, &s.uav, self.world.layout(), pair, t);
            let verdict = match self.sweeps.hit(&self.grid, from, c) {
                true => COLLIDED,
                false => judged(
                    s,
                    &self.future.obstacles[t + 1],
                    &self.grid.position(c),
                    &self.future.target[t + 1],
                ),
            };
            match verdict {
                VISIBLE => visible += 1,
                COLLIDED if self.ends => break,
                _ => {}
            }
        }
        (plan, visible)
    }
}
