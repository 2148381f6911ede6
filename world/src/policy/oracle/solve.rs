//! The branch and bound that plans an episode ([`solve`]): a narrow forward
//! pass for a known flight, a second pass where the first may have dropped
//! an optimal one, and the backward programme over the cells kept.

use super::grid::Stamped;
use super::marks::{COLLIDED, NOTHING, VISIBLE};
use super::problem::Problem;
use super::reach::solve_in_reach;
use super::CRASH;
use crate::env::World;
use crate::uav::Action;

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
pub(super) fn solve(world: &World) -> (Vec<Action>, u32) {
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

// The passes of the branch and bound, over the episode `problem.rs` holds
// (one type's `impl` split by concern, as smoltcp splits `InterfaceInner`).
impl Problem<'_> {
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
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::eval_episode_seed;
    use crate::policy::oracle::full_grid::solve_full_grid;
    use crate::policy::oracle::tests::scenario;
    use crate::policy::{Oracle, Policy};
    use crate::scenario::Scenario;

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
}
