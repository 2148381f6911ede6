//! The moves that meet a moving building during a tick: the world tests a
//! move's whole path against each one (`Cylinder::swept_hit`), so the
//! planner does too, on the cells near enough to meet one.

use nalgebra::Vector2;

use super::grid::{span, Cell, Grid, SLACK_M};
use crate::geometry::Cylinder;

/// The moving buildings of one tick, for the world's own test of them: a
/// move collides if its path meets one anywhere during the tick
/// (`Cylinder::swept_hit`), though both its ends are clear. Static
/// buildings are judged at the move's end ([`mark`]), as the world does.
pub(super) struct Sweeps {
    /// Each moving building at the tick's start, and its centre at the end.
    pub(super) moving: Vec<(Cylinder, Vector2<f64>)>,
    /// Cells a move from which may meet one (stamped with the tick + 1, so
    /// the buffer is filled once per episode).
    near: Vec<u32>,
    stamp: u32,
}

impl Sweeps {
    pub(super) fn new(cells: usize) -> Sweeps {
        Sweeps {
            moving: Vec::new(),
            near: vec![0; cells],
            stamp: 0,
        }
    }

    /// Moves from tick `t` to `t + 1`: `layout`'s moving buildings at both.
    pub(super) fn set_tick(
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
    pub(super) fn hit(&self, grid: &Grid, from: Cell, to: Cell) -> bool {
        self.near[grid.index(from.0, from.1, from.2)] == self.stamp && {
            let (a, b) = (grid.position(from), grid.position(to));
            self.moving.iter().any(|(c, n)| c.swept_hit(*n, &a, &b))
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::env::World;
    use crate::eval::{eval_episode_seed, run_episode};
    use crate::policy::oracle::full_grid::solve_full_grid;
    use crate::policy::oracle::tests::scenario;
    use crate::policy::Oracle;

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
}
