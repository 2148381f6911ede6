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
//! target that an optimal flight may pass through ([`solve()`]), so planning
//! costs about the same on a 100 m arena as on a 1 km one (README,
//! "Evaluation on every core, and the oracle's cost").
//!
//! The oracle then flies its plan through the ordinary evaluation loop, so its
//! figures are measured like every other policy's. It is not a baseline to
//! beat but a ceiling: no causal policy can score more on the same episode.
//!
//! The planner lives beside this file, one part a file:
//!
//! - `oracle/grid.rs`: the cells the UAV can be in ([`Grid`](grid::Grid)),
//!   and the per-cell buffer the passes share;
//! - `oracle/marks.rs`: what each cell holds at each tick (visible,
//!   collided or nothing), judged by Algorithm 1's own branch;
//! - `oracle/sweeps.rs`: the moves that meet a moving building during a tick;
//! - `oracle/problem.rs`: one episode as the planner sees it, and the bound
//!   on what a flight can still see;
//! - `oracle/solve.rs`: the branch and bound that makes the plan ([`solve()`]);
//! - `oracle/reach.rs`: the programme over every cell in reach, its fallback
//!   and reference;
//! - `oracle/full_grid.rs` (tests only): the programme over the whole grid,
//!   the reference both are pinned to.

use super::Policy;
use crate::env::World;
use crate::scenario::Scenario;
use crate::sense::Sensed;
use crate::uav::Action;

#[cfg(test)]
mod full_grid;
mod grid;
mod marks;
mod problem;
mod reach;
mod solve;
mod sweeps;

use solve::solve;

/// A collision's value: below every flight that avoids one, however short.
const CRASH: i32 = -(1 << 24);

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::{eval_episode_seed, run_episode};
    use crate::policy::{Greedy, Lookahead};

    pub(super) fn scenario(name: &str) -> Scenario {
        Scenario::load(name).expect("shipped scenario")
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
}
