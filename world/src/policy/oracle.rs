//! The `oracle`: a clairvoyant upper bound on what any policy can score.
//!
//! A real tracker cannot know where the target will turn. The oracle does:
//! at reset it reads the whole episode ahead from the world model
//! ([`World::foresee`]): the target's path and the buildings at every tick.
//! The UAV's moves cannot change either, so the best flight is a shortest-path
//! problem over the cells the UAV can be in (its horizontal grid times its
//! height levels), solved exactly by dynamic programming. The value
//! maximised is the number of visible steps, Algorithm 1's `Visible` branch,
//! with a collision worth less than any flight that avoids one. A bound on
//! what a flight can still see keeps the programme to the cells near the
//! target that an optimal flight may pass through ([`solve`]), so planning
//! costs about the same on a 100 m arena as on a 1 km one (README,
//! "Evaluation on every core, and the oracle's cost").
//!
//! The oracle then flies its plan through the ordinary evaluation loop, so its
//! figures are measured like every other policy's. It is not a baseline to
//! beat but a ceiling: no causal policy can score more on the same episode.

use nalgebra::{Vector2, Vector3};

use super::Policy;
use crate::env::{judge, World};
use crate::geometry::Cylinder;
use crate::reward::RewardBranch;
use crate::scenario::{CollisionMode, Scenario};
use crate::sense::Sensed;
use crate::uav::Action;

/// What a cell holds at one tick, for the planner.
const NOTHING: u8 = 0;
const VISIBLE: u8 = 1;
const COLLIDED: u8 = 2;

/// A collision's value: below every flight that avoids one, however short.
const CRASH: i32 = -(1 << 24);

/// Tolerance when picking candidate cells; every candidate is then judged
/// exactly.
const SLACK_M: f64 = 1e-6;

/// The clairvoyant planner.
#[derive(Clone, Debug)]
pub struct Oracle {
    world: World,
    plan: Vec<Action>,
    planned_visible: u32,
}

impl Oracle {
    /// An oracle for `scenario`. It must be evaluated on the same scenario,
    /// and is reset with the episode's seed like every policy; it plans at
    /// reset, so a new one has no plan yet.
    pub fn new(scenario: Scenario) -> Oracle {
        Oracle {
            world: World::new(scenario),
            plan: Vec::new(),
            planned_visible: 0,
        }
    }

    /// Visible steps the current plan scores, if flown from the episode's
    /// start (the bound itself).
    pub fn planned_visible(&self) -> u32 {
        self.planned_visible
    }

    /// The current plan: one move per tick.
    pub fn plan(&self) -> &[Action] {
        &self.plan
    }
}

impl Policy for Oracle {
    fn name(&self) -> String {
        "oracle".to_string()
    }

    fn reset(&mut self, episode_seed: u64) {
        self.world.reset(episode_seed);
        let (plan, visible) = solve(&self.world);
        self.plan = plan;
        self.planned_visible = visible;
    }

    fn act(&mut self, sensed: &Sensed<'_>) -> Action {
        // Past the plan's end only a world stepped beyond `t_max` asks, and
        // the world ignores moves then.
        self.plan
            .get(sensed.tick as usize)
            .copied()
            .unwrap_or(Action::Up)
    }
}

/// The positions one axis of the UAV can reach from `start`, ascending, made
/// with the same additions and range test as [`crate::uav::Uav::apply`].
fn axis(start: f64, step: f64, lo: f64, hi: f64) -> (Vec<f64>, usize) {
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
fn span(xs: &[f64], a: f64, b: f64) -> std::ops::Range<usize> {
    xs.partition_point(|&x| x < a - SLACK_M)..xs.partition_point(|&x| x <= b + SLACK_M)
}

/// The moving buildings of one tick, for the world's own test of them: a
/// move collides if its path meets one anywhere during the tick
/// (`Cylinder::swept_hit`), though both its ends are clear. Static
/// buildings are judged at the move's end ([`mark`]), as the world does.
struct Sweeps {
    /// Each moving building at the tick's start, and its centre at the end.
    moving: Vec<(Cylinder, Vector2<f64>)>,
    /// Cells a move from which may meet one (stamped with the tick + 1, so
    /// the buffer is filled once per episode).
    near: Vec<u32>,
    stamp: u32,
}

impl Sweeps {
    fn new(cells: usize) -> Sweeps {
        Sweeps {
            moving: Vec::new(),
            near: vec![0; cells],
            stamp: 0,
        }
    }

    /// Moves from tick `t` to `t + 1`: `layout`'s moving buildings at both.
    fn set_tick(
        &mut self,
        grid: &Grid,
        spec: &crate::uav::UavSpec,
        layout: &[crate::obstacles::Obstacle],
        (at, next): (&[Cylinder], &[Cylinder]),
        t: usize,
    ) {
        self.moving.clear();
        self.moving.extend(
            layout
                .iter()
                .zip(at.iter().zip(next))
                .filter(|(o, _)| o.is_dynamic())
                .map(|(_, (a, n))| (*a, n.center)),
        );
        self.stamp = t as u32 + 1;
        // A move covers one step horizontally or one level's gap vertically,
        // and the building at most its own shift: cells farther than that
        // from its footprint at both ends, or above its roof by more than a
        // level, cannot meet it.
        let gap = grid
            .alts
            .windows(2)
            .map(|w| w[1] - w[0])
            .fold(0.0, f64::max);
        for (c, n) in &self.moving {
            let reach = c.radius_m + spec.step_m + (n - c.center).norm();
            let (xr, yr) = (
                span(
                    &grid.xs,
                    c.center.x.min(n.x) - reach,
                    c.center.x.max(n.x) + reach,
                ),
                span(
                    &grid.ys,
                    c.center.y.min(n.y) - reach,
                    c.center.y.max(n.y) + reach,
                ),
            );
            for (l, &alt) in grid.alts.iter().enumerate() {
                if alt > c.height_m + gap + SLACK_M {
                    continue;
                }
                for iy in yr.clone() {
                    for ix in xr.clone() {
                        self.near[grid.index(ix, iy, l)] = self.stamp;
                    }
                }
            }
        }
    }

    /// Whether the move from cell `from` (by its index) to `to` meets a
    /// moving building during the tick.
    fn hit(&self, grid: &Grid, from: Cell, to: Cell) -> bool {
        self.near[grid.index(from.0, from.1, from.2)] == self.stamp && {
            let (a, b) = (grid.position(from), grid.position(to));
            self.moving.iter().any(|(c, n)| c.swept_hit(*n, &a, &b))
        }
    }
}

/// The cells the UAV could be in: a horizontal grid times the height levels.
struct Grid {
    xs: Vec<f64>,
    ys: Vec<f64>,
    alts: Vec<f64>,
}

impl Grid {
    fn cells(&self) -> usize {
        self.xs.len() * self.ys.len() * self.alts.len()
    }

    fn index(&self, ix: usize, iy: usize, level: usize) -> usize {
        (level * self.ys.len() + iy) * self.xs.len() + ix
    }

    /// The cell at grid index `i`, on a grid `nx` by `ny` cells a level.
    fn cell(&self, i: usize, nx: usize, ny: usize) -> Cell {
        (i % nx, i / nx % ny, i / (nx * ny))
    }

    fn position(&self, (ix, iy, l): Cell) -> Vector3<f64> {
        Vector3::new(self.xs[ix], self.ys[iy], self.alts[l])
    }

    /// Where `a` leads from `cell`: a move off the grid stays put, a level
    /// change is clamped, as [`crate::uav::Uav::apply`] does.
    fn after(&self, (ix, iy, l): Cell, a: Action) -> Cell {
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
type Cell = (usize, usize, usize);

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

/// Plan the whole episode `world` has just been reset to: the moves and the
/// visible steps they score.
///
/// A branch and bound over the cells in reach. A forward pass computes, for
/// each cell at each tick, the most visible steps any flight to it scores
/// (`G`), and bounds what a flight from it can still score (`U`, see
/// [`Problem::upper`]); a cell with `G + U` below the visible steps of a
/// known flight (`L`) lies on no optimal flight and is dropped, with every
/// cell only it leads to. The backward programme of [`solve_in_reach`] then
/// runs over the cells kept, and makes the same plans move for move (tested
/// against the whole grid): every cell of an optimal flight is kept with its
/// exact `G`, since its `G + U` is at least the optimum and so at least `L`,
/// and a move to a dropped cell scores below the optimum, so it never ties
/// with the best move.
///
/// `L` comes from a first, narrow pass ([`Keep::Beam`]), whose best flight is
/// a real one. Where that pass dropped no cell whose bound reached its best
/// flight, it has kept every optimal flight and its cells are used as they
/// are; otherwise a second pass keeps every cell whose bound reaches that
/// flight ([`Keep::AtLeast`]). The cells kept follow the target, so time and
/// memory grow with the footprint and with how far from the target a flight
/// can stray and still be optimal, not with the arena
/// (`docs/results/bench/oracle-side-*.json`).
fn solve(world: &World) -> (Vec<Action>, u32) {
    let mut p = Problem::new(world);
    // Where every flight collides, only the programme over every cell in
    // reach ranks the crashes.
    let Some(beam) = p.forward(Keep::Beam(BEAM_STEPS)) else {
        return solve_in_reach(world);
    };
    let kept = match beam.certified {
        true => beam,
        false => match p.forward(Keep::AtLeast(beam.best)) {
            Some(kept) => kept,
            None => {
                debug_assert!(false, "the beam's best flight keeps a cell at every tick");
                return solve_in_reach(world);
            }
        },
    };
    let choice = p.backward(&kept);
    p.read_plan(&kept, &choice)
}

/// How far below the best bound at its tick the first pass keeps a cell, in
/// visible steps. Narrow enough to cost little, wide enough that its best
/// flight is usually the optimum, which keeps the second pass narrow too.
const BEAM_STEPS: i32 = 2;

/// Which cells a forward pass keeps (see [`solve`]).
#[derive(Clone, Copy, Debug)]
enum Keep {
    /// Those whose bound is within this many visible steps of the best bound
    /// at their tick.
    Beam(i32),
    /// Those whose bound is at least this many visible steps.
    AtLeast(i32),
}

/// The cells a forward pass kept.
struct Kept {
    /// Grid indices, tick by tick, each tick's ascending.
    cells: Vec<u32>,
    /// Where each tick's cells start in `cells`, and where the last ends.
    first: Vec<usize>,
    /// The visible steps of the best flight kept.
    best: i32,
    /// Whether every cell dropped had a bound below `best`: then every
    /// optimal flight was kept.
    certified: bool,
}

impl Kept {
    fn at(&self, t: usize) -> &[u32] {
        &self.cells[self.first[t]..self.first[t + 1]]
    }
}

/// One episode as the planner sees it, with its scratch buffers.
struct Problem<'w> {
    world: &'w World,
    grid: Grid,
    start: Cell,
    future: crate::env::Foresight,
    ticks: usize,
    ends: bool,
    actions: &'static [Action],
    sights: Sights,
    marks: Marks,
    sweeps: Sweeps,
}

impl<'w> Problem<'w> {
    fn new(world: &'w World) -> Problem<'w> {
        let s = world.scenario();
        let spec = &s.uav;
        let (lo, hi) = (-spec.margin_m, s.side_m + spec.margin_m);
        let uav = world.uav();
        let (xs, ix0) = axis(uav.x_m, spec.step_m, lo, hi);
        let (ys, iy0) = axis(uav.y_m, spec.step_m, lo, hi);
        let alts: Vec<f64> = (0..spec.n_levels).map(|l| spec.altitude_m(l)).collect();
        let grid = Grid { xs, ys, alts };
        let future = world.foresee();
        Problem {
            sights: Sights::new(&grid, s, &future),
            world,
            start: (ix0, iy0, uav.level as usize),
            ticks: future.target.len() - 1,
            future,
            ends: s.on_collision == CollisionMode::End,
            actions: spec.actions(),
            marks: Marks::new(grid.cells()),
            sweeps: Sweeps::new(grid.cells()),
            grid,
        }
    }

    /// Judge the move from tick `t` to `t + 1`: the cells at `t + 1` and the
    /// moving buildings between. Returns whether any building moves.
    fn set_tick(&mut self, t: usize) -> bool {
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
    fn held(&self, moving: bool, from: Cell, to: Cell) -> u8 {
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
    fn upper(&self, t: usize, (ix, iy, _): Cell, need: i32) -> i32 {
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

    /// The forward pass: from the start, the cells `keep` keeps at each tick,
    /// or `None` where every flight collides before the end.
    fn forward(&mut self, keep: Keep) -> Option<Kept> {
        let n = self.grid.cells();
        let (nx, ny) = (self.grid.xs.len(), self.grid.ys.len());
        // The best visible steps into each cell of the next tick, tagged
        // with the tick + 1.
        let mut into = Stamped::new(n);
        let mut kept = Kept {
            cells: vec![self.grid.index(self.start.0, self.start.1, self.start.2) as u32],
            first: vec![0, 1],
            best: 0,
            certified: true,
        };
        let mut g = vec![0i32];
        let (mut touched, mut bounds) = (Vec::new(), Vec::new());
        let mut dropped = i32::MIN;
        for t in 0..self.ticks {
            let moving = self.set_tick(t);
            let tag = t as u32 + 1;
            touched.clear();
            for (&c, &gc) in kept.at(t).iter().zip(&g) {
                let from = self.grid.cell(c as usize, nx, ny);
                for &a in self.actions {
                    let to = self.grid.after(from, a);
                    let gain = match self.held(moving, from, to) {
                        COLLIDED if self.ends => continue,
                        VISIBLE => 1,
                        _ => 0,
                    };
                    let d = self.grid.index(to.0, to.1, to.2);
                    let v = gc + gain;
                    match into.get(d, tag) {
                        None => {
                            into.set(d, tag, v as u32);
                            touched.push(d as u32);
                        }
                        Some(was) if v > was as i32 => into.set(d, tag, v as u32),
                        Some(_) => {}
                    }
                }
            }
            if touched.is_empty() {
                return None;
            }
            touched.sort_unstable();
            bounds.clear();
            let into_d = |d: u32| into.get(d as usize, tag).unwrap_or(0) as i32;
            bounds.extend(touched.iter().map(|&d| {
                let gd = into_d(d);
                let need = match keep {
                    Keep::Beam(_) => i32::MIN,
                    Keep::AtLeast(l) => l - gd,
                };
                gd + self.upper(t + 1, self.grid.cell(d as usize, nx, ny), need)
            }));
            let floor = match keep {
                Keep::Beam(w) => bounds.iter().copied().max().unwrap_or(i32::MIN) - w,
                Keep::AtLeast(l) => l,
            };
            g.clear();
            for (&d, &b) in touched.iter().zip(&bounds) {
                if b >= floor {
                    kept.cells.push(d);
                    g.push(into_d(d));
                } else {
                    dropped = dropped.max(b);
                }
            }
            if g.is_empty() {
                return None;
            }
            kept.first.push(kept.cells.len());
        }
        kept.best = g.iter().copied().max().unwrap_or(0);
        kept.certified = dropped < kept.best;
        Some(kept)
    }

    /// The backward programme over the cells kept: each one's best move,
    /// chosen as [`solve_in_reach`] chooses it.
    fn backward(&mut self, kept: &Kept) -> Vec<u8> {
        let n = self.grid.cells();
        let (nx, ny) = (self.grid.xs.len(), self.grid.ys.len());
        // The value of each cell kept at the later tick, tagged with that
        // tick + 1.
        let mut later = Stamped::new(n);
        for &c in kept.at(self.ticks) {
            later.set(c as usize, self.ticks as u32 + 1, 0);
        }
        let mut choice = vec![0u8; kept.first[self.ticks]];
        let mut now = Vec::new();
        for t in (0..self.ticks).rev() {
            let moving = self.set_tick(t);
            let tag = t as u32 + 2;
            now.clear();
            for (i, &c) in kept.at(t).iter().enumerate() {
                let from = self.grid.cell(c as usize, nx, ny);
                let mut best = (i32::MIN, 0u8);
                for (k, &a) in self.actions.iter().enumerate() {
                    let to = self.grid.after(from, a);
                    let d = self.grid.index(to.0, to.1, to.2);
                    // A dropped cell is on no optimal flight.
                    let Some(later_d) = later.get(d, tag) else {
                        continue;
                    };
                    let later_d = later_d as i32;
                    let v = match self.held(moving, from, to) {
                        COLLIDED if self.ends => CRASH,
                        COLLIDED | NOTHING => later_d,
                        _ => 1 + later_d,
                    };
                    if v > best.0 {
                        best = (v, k as u8);
                    }
                }
                now.push(best.0);
                choice[kept.first[t] + i] = best.1;
            }
            for (&c, &v) in kept.at(t).iter().zip(&now) {
                later.set(c as usize, t as u32 + 1, v as u32);
            }
        }
        choice
    }

    /// The plan from the start cell, and the visible steps it scores.
    fn read_plan(&mut self, kept: &Kept, choice: &[u8]) -> (Vec<Action>, u32) {
        self.read_plan_with(|grid, t, c| {
            let i = grid.index(c.0, c.1, c.2) as u32;
            let Ok(at) = kept.at(t).binary_search(&i) else {
                unreachable!("every cell of an optimal flight is kept");
            };
            usize::from(choice[kept.first[t] + at])
        })
    }

    /// The plan from the start cell, with `choose` giving the index of the
    /// move chosen in a cell at a tick, and the visible steps it scores.
    fn read_plan_with(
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
fn solve_in_reach(world: &World) -> (Vec<Action>, u32) {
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

/// What one cell holds: Algorithm 1's own branch, so that the planner and
/// the world cannot disagree.
fn judged(s: &Scenario, obstacles: &[Cylinder], uav: &Vector3<f64>, target: &Vector3<f64>) -> u8 {
    let facts = judge(&s.fov, obstacles, uav, target);
    match s.reward.reward(&facts, &mut 0).1 {
        RewardBranch::Visible => VISIBLE,
        RewardBranch::Collision => COLLIDED,
        _ => NOTHING,
    }
}

/// Every tick's visible cells, judged once per episode for the planner's
/// passes to share: the judgement costs more than the passes' moves.
struct Sights {
    /// Grid indices, tick by tick (tick 0, never scored, has none).
    cells: Vec<u32>,
    /// Where each tick's cells start in `cells`, and where the last ends.
    first: Vec<usize>,
    /// Per tick, the box around its visible cells: x from, x to, y from,
    /// y to (empty where from exceeds to).
    boxes: Vec<[f64; 4]>,
    /// Per tick `t`, how many ticks from `t` on have a visible cell (one
    /// more entry, 0, past the last tick).
    ahead: Vec<i32>,
}

impl Sights {
    fn new(grid: &Grid, s: &Scenario, future: &crate::env::Foresight) -> Sights {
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

    fn at(&self, t: usize) -> &[u32] {
        &self.cells[self.first[t]..self.first[t + 1]]
    }
}

/// Per grid cell, a 32-bit value valid only for the tag (a tick) it was
/// written with, which shares its word: a tick overwrites the cells it
/// touches instead of clearing the grid, and a lookup reads one word (the
/// planner's passes look up cells all over its kept set, and two threads
/// share a core's caches). Zeroed on allocation and tags start at 1, so a
/// new buffer holds nothing and its pages are touched only where the
/// planner goes.
struct Stamped(Vec<u64>);

impl Stamped {
    fn new(cells: usize) -> Stamped {
        Stamped(vec![0; cells])
    }

    fn get(&self, i: usize, tag: u32) -> Option<u32> {
        let w = self.0[i];
        ((w >> 32) as u32 == tag).then_some(w as u32)
    }

    fn set(&mut self, i: usize, tag: u32, v: u32) {
        self.0[i] = (u64::from(tag) << 32) | u64::from(v);
    }
}

/// What every cell holds at one tick: judged for the cells that could be
/// visible or inside a building (boxes around the target's footprint and
/// the buildings), [`NOTHING`] for all others, stamped with the tick.
struct Marks {
    held: Stamped,
    tick: u32,
}

impl Marks {
    fn new(cells: usize) -> Marks {
        Marks {
            held: Stamped::new(cells),
            tick: 0,
        }
    }

    /// What cell `i` (by its grid index) holds at the tick last set.
    fn get(&self, i: usize) -> u8 {
        self.held.get(i, self.tick).map_or(NOTHING, |v| v as u8)
    }

    /// Tick `t` from its visible cells judged beforehand ([`Sights`]) and
    /// the buildings at `obstacles`: the same marks as judging every box
    /// (`Marks::set`, the tests' reference), since a cell inside a building
    /// is judged collided before anything else and every other cell is
    /// visible or holds nothing.
    fn set_from(&mut self, grid: &Grid, visible: &[u32], obstacles: &[Cylinder], t: usize) {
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
    }

    /// Judge tick `t`'s boxes: the target at `target`, the buildings at
    /// `obstacles` (the tests' whole-grid reference judges this way, apart
    /// from [`Sights`]).
    #[cfg(test)]
    fn set(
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
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::{eval_episode_seed, run_episode};
    use crate::policy::{Greedy, Lookahead};

    fn scenario(name: &str) -> Scenario {
        Scenario::load(name).expect("shipped scenario")
    }

    #[test]
    fn the_bounded_plan_is_the_full_grids_plan_on_a_400_m_arena() {
        // random-n5's roads and a new layout of 16 buildings every episode,
        // on four times the side; 250 ticks take the reach (500 m of moves)
        // past the arena's edges (211 cells a side) from any start.
        let text = crate::scenario::BUILTIN
            .iter()
            .find(|(n, _)| *n == "random-n5")
            .unwrap()
            .1
            .replace("side_m = 100.0", "side_m = 400.0")
            .replace("n = 5", "n = 16")
            .replace("t_max = 500", "t_max = 250");
        let s = Scenario::from_toml(&text, "random-400").unwrap();
        for name_s in [s, scenario("urban-hard")] {
            let mut oracle = Oracle::new(name_s.clone());
            let mut world = World::new(name_s.clone());
            for k in 0..2 {
                let seed = eval_episode_seed(5, k);
                oracle.reset(seed);
                world.reset(seed);
                let (plan, visible) = solve_full_grid(&world);
                let at = format!("{} episode {k}", name_s.name);
                assert_eq!(oracle.plan(), plan, "{at}");
                assert_eq!(oracle.planned_visible(), visible, "{at}");
                assert!(visible > 0, "{at}: nothing to see");
                // The fallback, over every cell in reach.
                assert_eq!(solve_in_reach(&world), (plan, visible), "{at}");
            }
        }
    }

    /// The second pass, which keeps every cell whose bound reaches the first
    /// pass's best flight, makes the same plans as the programme over every
    /// cell in reach (itself pinned to the whole grid's above). A first pass
    /// with no slack at all often misses an optimal flight, so it is not
    /// always certified; where it is, its own cells give the same plan too.
    #[test]
    fn the_second_pass_gives_the_same_plans() {
        let mut uncertified = 0;
        for name in ["paper-n5", "city-family", "urban-hard"] {
            let s = scenario(name);
            let mut world = World::new(s);
            for k in 0..4 {
                world.reset(eval_episode_seed(9, k));
                let reference = solve_in_reach(&world);
                let at = format!("{name} episode {k}");
                let mut p = Problem::new(&world);
                let beam = p
                    .forward(Keep::Beam(0))
                    .expect("a flight that avoids collisions");
                let again = p.forward(Keep::AtLeast(beam.best)).unwrap();
                let choice = p.backward(&again);
                assert_eq!(p.read_plan(&again, &choice), reference, "{at}");
                if beam.certified {
                    let choice = p.backward(&beam);
                    assert_eq!(p.read_plan(&beam, &choice), reference, "{at}: first pass");
                } else {
                    assert!(beam.best <= reference.1 as i32, "{at}");
                    uncertified += 1;
                }
            }
        }
        assert!(
            uncertified > 0,
            "every first pass was certified: the second went untested"
        );
    }

    /// A move that passes through a moving building during the tick
    /// collides in the world though both its ends are clear; the plan
    /// avoids it. Episode 37 of `eval --seed 0` on city-family crashed when
    /// the planner judged moving buildings at tick ends only.
    #[test]
    fn the_plan_never_passes_through_a_moving_building() {
        let s = scenario("city-family");
        let mut world = World::new(s.clone());
        let mut oracle = Oracle::new(s.clone());
        let seed = eval_episode_seed(0, 37);
        let m = run_episode(&mut world, &mut oracle, seed, None);
        assert_eq!(m.collision_steps, 0);
        assert_eq!(m.visible_steps, oracle.planned_visible());
        world.reset(seed);
        let (plan, visible) = solve_full_grid(&world);
        assert_eq!(
            (oracle.plan(), oracle.planned_visible()),
            (&plan[..], visible)
        );
    }

    #[test]
    fn the_flown_plan_scores_what_the_planner_promised() {
        // Fixed layout, random layouts and moving buildings.
        for name in ["paper-n7", "random-n5", "urban-hard"] {
            let s = scenario(name);
            let mut world = World::new(s.clone());
            let mut oracle = Oracle::new(s);
            for k in 0..3 {
                let seed = eval_episode_seed(7, k);
                let m = run_episode(&mut world, &mut oracle, seed, None);
                assert_eq!(
                    m.visible_steps,
                    oracle.planned_visible(),
                    "{name} episode {k}"
                );
                assert_eq!(m.collision_steps, 0, "{name} episode {k}");
            }
        }
    }

    #[test]
    fn no_policy_beats_the_oracle() {
        let s = scenario("paper-n5");
        let mut world = World::new(s.clone());
        let mut oracle = Oracle::new(s.clone());
        let mut greedy = Greedy::new();
        let speed = 0.5 * (s.target.speed_min + s.target.speed_max);
        let mut lookahead = Lookahead::new(s.roads.clone(), s.reward.clone(), speed, 3);
        for k in 0..4 {
            let seed = eval_episode_seed(3, k);
            let best = run_episode(&mut world, &mut oracle, seed, None).visible_steps;
            let g = run_episode(&mut world, &mut greedy, seed, None).visible_steps;
            let l = run_episode(&mut world, &mut lookahead, seed, None).visible_steps;
            assert!(
                best >= g && best >= l,
                "episode {k}: oracle {best}, greedy {g}, lookahead {l}"
            );
        }
    }

    #[test]
    fn the_bound_is_exact_on_a_small_arena() {
        // Brute force over every move sequence of a short episode: the best
        // any sequence scores is what the oracle plans.
        // Low, slow and short: the footprint is small and the UAV slower
        // than the target, so the best sequence must guess its turns right.
        let mut s = scenario("paper-n3");
        s.t_max = 7;
        s.uav.step_m = 0.25;
        s.target.speed_min = 1.0;
        s.uav.h_max_m = 8.0;
        s.uav.n_levels = 2;
        s.start_level = 0;
        let mut world = World::new(s.clone());
        let mut oracle = Oracle::new(s.clone());
        let n = s.uav.n_actions();
        for k in 0..4 {
            let seed = eval_episode_seed(11, k);
            oracle.reset(seed);
            let (mut best, mut worst) = (0, u32::MAX);
            for code in 0..n.pow(s.t_max) {
                world.reset(seed);
                let (mut c, mut visible) = (code, 0);
                while !world.done() {
                    let a = Action::from_index(c % n).unwrap();
                    c /= n;
                    visible += u32::from(world.step(a).visible);
                }
                best = best.max(visible);
                worst = worst.min(visible);
            }
            assert!(worst < best, "episode {k}: every sequence scores {best}");
            assert_eq!(oracle.planned_visible(), best, "episode {k}");
        }
    }

    #[test]
    fn foresight_matches_the_world_as_it_runs() {
        let s = scenario("urban-hard");
        let mut world = World::new(s);
        world.reset(42);
        let future = world.foresee();
        assert_eq!(future.target.len(), world.scenario().t_max as usize + 1);
        let mut t = 0;
        loop {
            assert_eq!(future.target[t], world.target_position(), "tick {t}");
            assert_eq!(future.obstacles[t], world.obstacles(), "tick {t}");
            if world.done() {
                break;
            }
            // Moves must not matter: vary them.
            world.step(Action::from_index(t % 6).unwrap());
            t += 1;
        }
    }

    /// The planner as it was before it kept to the cells in reach: the same
    /// programme over every cell of the grid at every tick, kept here as the
    /// reference the planner must agree with move for move.
    fn solve_full_grid(world: &World) -> (Vec<Action>, u32) {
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
        let mut marks = Marks::new(n);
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
}
