//! The `oracle`: a clairvoyant upper bound on what any policy can score.
//!
//! A real tracker cannot know where the target will turn. The oracle does:
//! at reset it reads the whole episode ahead from the world model
//! ([`World::foresee`]): the target's path and the buildings at every tick.
//! The UAV's moves cannot change either, so the best flight is a shortest-path
//! problem, solved exactly by dynamic programming backwards in time over every
//! cell the UAV can reach (its horizontal grid times its height levels). The
//! value maximised is the number of visible steps, Algorithm 1's `Visible`
//! branch, with a collision worth less than any flight that avoids one.
//!
//! The oracle then flies its plan through the ordinary evaluation loop, so its
//! figures are measured like every other policy's. It is not a baseline to
//! beat but a ceiling: no causal policy can score more on the same episode.
//! A decision costs nothing, but planning one 500-tick episode of the paper's
//! arena takes a few tens of milliseconds and about 15 MB.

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
/// The dynamic programme runs backwards in time over the cells the UAV can
/// reach by each tick only ([`Reach`]): a cell in reach at tick `t` leads
/// only to cells in reach at `t + 1`, so its value and its best move are
/// exactly those of a programme over the whole grid, and so is the plan
/// read from the start cell. The moves chosen are stored for those cells
/// only. Planning costs the sum over ticks of the cells in reach: in a
/// 500-tick episode at 2 m a move the reach covers the paper's 100 m arena
/// after about 30 ticks, a 400 m one after about 200 to 400 (it depends on
/// the start junction), and a 1 km one never entirely.
fn solve(world: &World) -> (Vec<Action>, u32) {
    let s = world.scenario();
    let spec = &s.uav;
    let actions = spec.actions();
    let (lo, hi) = (-spec.margin_m, s.side_m + spec.margin_m);
    let uav = world.uav();
    let (xs, ix0) = axis(uav.x_m, spec.step_m, lo, hi);
    let (ys, iy0) = axis(uav.y_m, spec.step_m, lo, hi);
    let alts: Vec<f64> = (0..spec.n_levels).map(|l| spec.altitude_m(l)).collect();
    let grid = Grid { xs, ys, alts };
    let start: Cell = (ix0, iy0, uav.level as usize);

    let future = world.foresee();
    let ticks = future.target.len() - 1;
    let ends = s.on_collision == CollisionMode::End;
    // Where each tick's chosen moves start in `choice`.
    let mut first = Vec::with_capacity(ticks + 1);
    let mut total = 0;
    for t in 0..ticks {
        first.push(total);
        total += Reach::new(&grid, start, t).len;
    }
    first.push(total);
    let mut marks = vec![NOTHING; grid.cells()];
    let mut sweeps = Sweeps::new(grid.cells());
    let layout = world.layout();
    let mut later_reach = Reach::new(&grid, start, ticks);
    let mut later = vec![0i32; later_reach.len];
    let mut now = Vec::new();
    let mut choice = vec![0u8; total];
    for t in (0..ticks).rev() {
        mark(
            &grid,
            s,
            &future.target[t + 1],
            &future.obstacles[t + 1],
            &mut marks,
        );
        let pair = (&future.obstacles[t][..], &future.obstacles[t + 1][..]);
        sweeps.set_tick(&grid, spec, layout, pair, t);
        let moving = !sweeps.moving.is_empty();
        let reach = Reach::new(&grid, start, t);
        now.clear();
        now.resize(reach.len, 0);
        let nx = grid.xs.len();
        for (row, &(lo, hi, off)) in reach.rows.iter().enumerate() {
            let (l, iy) = (row / grid.ys.len(), row % grid.ys.len());
            // Per move: its x step, and where its target row starts in
            // `later` and in `marks` (a move off the grid stays put).
            let mut to = [(0i8, 0usize, 0usize, 0usize, 0usize); Action::ALL.len()];
            for (k, &a) in actions.iter().enumerate() {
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
                    to[..actions.len()].iter().enumerate()
                {
                    // Off the grid (below 0 wraps past it) stays put.
                    let jx = ix.wrapping_add_signed(isize::from(dx));
                    let jx = if jx < nx { jx } else { ix };
                    let later_d = later[later_base.wrapping_add(jx)];
                    let swept = moving && sweeps.hit(&grid, (ix, iy, l), (jx, jy, jl));
                    let v = match marks[mark_base + jx] {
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

    // Read the plan forwards from the start cell, counting what it scores.
    let mut c = start;
    let mut plan = Vec::with_capacity(ticks);
    let mut visible = 0;
    for t in 0..ticks {
        let k = usize::from(choice[first[t] + Reach::new(&grid, start, t).index(c)]);
        plan.push(actions[k]);
        let from = c;
        c = grid.after(c, actions[k]);
        let pair = (&future.obstacles[t][..], &future.obstacles[t + 1][..]);
        sweeps.set_tick(&grid, spec, layout, pair, t);
        let verdict = match sweeps.hit(&grid, from, c) {
            true => COLLIDED,
            false => judged(
                s,
                &future.obstacles[t + 1],
                &grid.position(c),
                &future.target[t + 1],
            ),
        };
        match verdict {
            VISIBLE => visible += 1,
            COLLIDED if ends => break,
            _ => {}
        }
    }
    (plan, visible)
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

/// Judge, for one tick, every cell that could be visible or inside a
/// building; all others hold nothing.
fn mark(
    grid: &Grid,
    s: &Scenario,
    target: &Vector3<f64>,
    obstacles: &[Cylinder],
    marks: &mut [u8],
) {
    marks.fill(NOTHING);
    let mut judge_box = |xr: std::ops::Range<usize>, yr: std::ops::Range<usize>, l: usize| {
        for iy in yr {
            for ix in xr.clone() {
                let uav = Vector3::new(grid.xs[ix], grid.ys[iy], grid.alts[l]);
                marks[grid.index(ix, iy, l)] = judged(s, obstacles, &uav, target);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::{eval_episode_seed, run_episode};
    use crate::policy::{Greedy, Lookahead};

    fn scenario(name: &str) -> Scenario {
        Scenario::load(name).expect("shipped scenario")
    }

    #[test]
    fn planning_in_reach_gives_the_full_grids_plans_on_a_400_m_arena() {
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
                assert_eq!(oracle.plan(), plan, "{} episode {k}", name_s.name);
                assert_eq!(
                    oracle.planned_visible(),
                    visible,
                    "{} episode {k}",
                    name_s.name
                );
                assert!(visible > 0, "{} episode {k}: nothing to see", name_s.name);
            }
        }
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
        let mut marks = vec![NOTHING; n];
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
            mark(
                &grid,
                s,
                &future.target[t + 1],
                &future.obstacles[t + 1],
                &mut marks,
            );
            for c in 0..n {
                let mut best = (i32::MIN, 0u8);
                for k in 0..actions.len() {
                    let d = next[c * actions.len() + k] as usize;
                    let v = match marks[d] {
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
