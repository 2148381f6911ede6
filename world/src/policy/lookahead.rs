//! The `lookahead` baseline: a receding-horizon search on the world model.
//!
//! From the current detection (or the last one), the target's possible paths
//! along the road graph are rolled forward for a few ticks, branching at
//! every junction as the real target may. Every sequence of UAV moves up to
//! the horizon is then scored against those paths with the world's own rules
//! (collision, occlusion, footprint, Algorithm 1's reward), and the first move
//! of the best sequence is flown. It is a strong reference, not something a
//! flight controller could afford: a decision costs tens of thousands of
//! geometry tests.

use std::sync::Arc;

use nalgebra::{Vector2, Vector3};

use super::greedy::{after, unsafe_at, Greedy, TargetMemory};
use super::Policy;
use crate::geometry::Sight;
use crate::reward::{RewardSpec, StepFacts};
use crate::roads::RoadGraph;
use crate::scenario::{CityWindows, Family, Scenario};
use crate::sense::Sensed;
use crate::uav::{Action, Uav};

/// Most target paths kept (the branching is cut beyond this).
const MAX_PATHS: usize = 12;

/// The receding-horizon planner.
#[derive(Clone, Debug)]
pub struct Lookahead {
    roads: RoadGraph,
    reward: RewardSpec,
    speed_guess: f64,
    horizon: usize,
    memory: TargetMemory,
    fallback: Greedy,
    paths: Vec<Vec<Vector2<f64>>>,
    /// A scenario family: each episode's map is its own city's, which the
    /// planner knows as it knows a fixed scenario's (the roads of the
    /// episode `reset` names).
    family: Option<Arc<Family>>,
    /// A map's windows, whose roads vary as a family's do.
    windows: Option<Arc<CityWindows>>,
}

impl Lookahead {
    /// A planner that knows the road map and the reward, searching `horizon`
    /// moves deep (3 is a good trade-off); `speed_guess` is the target's typical
    /// speed, used until detections give an estimate.
    pub fn new(
        roads: RoadGraph,
        reward: RewardSpec,
        speed_guess: f64,
        horizon: usize,
    ) -> Lookahead {
        Lookahead {
            roads,
            reward,
            speed_guess,
            horizon: horizon.clamp(1, 5),
            memory: TargetMemory::default(),
            fallback: Greedy::new(),
            paths: Vec::new(),
            family: None,
            windows: None,
        }
    }

    /// The planner for `scenario`: its roads and reward, the midpoint of
    /// its target speeds as the first guess, and for a family each
    /// episode's own roads and speeds.
    pub fn for_scenario(scenario: &Scenario, horizon: usize) -> Lookahead {
        let mut l = Lookahead::new(
            scenario.roads.clone(),
            scenario.reward.clone(),
            0.5 * (scenario.target.speed_min + scenario.target.speed_max),
            horizon,
        );
        l.family = scenario.family.clone();
        l.windows = scenario.windows.clone();
        l
    }

    /// Roll the target's possible paths `horizon` ticks forward from `p`.
    fn predict_paths(&mut self, p: Vector2<f64>, velocity: Vector2<f64>, lead: u32) {
        self.paths.clear();
        // Snap to the nearest road and pick the end the velocity points at.
        let (mut best_e, mut best_d, mut best_t) = (0, f64::INFINITY, 0.0);
        for (idx, e) in self.roads.edges().iter().enumerate() {
            let a = self.roads.nodes()[e.a];
            let d = self.roads.nodes()[e.b] - a;
            let t = ((p - a).dot(&d) / d.norm_squared()).clamp(0.0, 1.0);
            let dist = (p - (a + d * t)).norm();
            if dist < best_d {
                (best_e, best_d, best_t) = (idx, dist, t);
            }
        }
        let e = self.roads.edges()[best_e];
        let (na, nb) = (self.roads.nodes()[e.a], self.roads.nodes()[e.b]);
        let speed = if velocity.norm() > 0.05 {
            velocity.norm()
        } else {
            self.speed_guess
        };
        let on = na + (nb - na) * best_t;
        let toward_b = velocity.dot(&(nb - na)) >= 0.0;
        let starts: Vec<(usize, usize)> = if velocity.norm() > 0.05 {
            vec![if toward_b { (e.a, e.b) } else { (e.b, e.a) }]
        } else {
            vec![(e.a, e.b), (e.b, e.a)]
        };
        let steps = self.horizon + lead as usize;
        for (from, to) in starts {
            self.extend(vec![on], on, from, to, speed, steps);
        }
        // Drop the ticks already elapsed since the detection.
        for path in &mut self.paths {
            path.drain(..lead as usize);
        }
    }

    fn extend(
        &mut self,
        mut path: Vec<Vector2<f64>>,
        mut at: Vector2<f64>,
        mut from: usize,
        mut to: usize,
        speed: f64,
        steps: usize,
    ) {
        while path.len() <= steps {
            let mut left = speed;
            loop {
                let end = self.roads.nodes()[to];
                let d = (end - at).norm();
                if d > left {
                    at += (end - at) * (left / d);
                    break;
                }
                left -= d;
                at = end;
                let outs: Vec<usize> = self
                    .roads
                    .neighbours(to)
                    .iter()
                    .map(|&(_, m)| m)
                    .filter(|&m| m != from)
                    .collect();
                let outs = if outs.is_empty() { vec![from] } else { outs };
                // Branch: every way on but the first becomes a path of its own.
                for &m in &outs[1..] {
                    if self.paths.len() + 1 < MAX_PATHS {
                        let mut fork = path.clone();
                        let mut fork_at = at;
                        let dir = (self.roads.nodes()[m] - at).normalize();
                        fork_at += dir * left.min((self.roads.nodes()[m] - at).norm());
                        fork.push(fork_at);
                        self.extend(fork, fork_at, to, m, speed, steps);
                    }
                }
                (from, to) = (to, outs[0]);
            }
            path.push(at);
        }
        self.paths.push(path);
    }

    /// Expected reward of standing at `p` at step `k` over the predicted paths.
    fn score(&self, s: &Sensed<'_>, p: &Vector3<f64>, k: usize) -> f64 {
        let mut total = 0.0;
        for path in &self.paths {
            let g = path[k.min(path.len() - 1)];
            let target = Vector3::new(g.x, g.y, 0.0);
            let facts = StepFacts {
                collided: false,
                occluded: s.obstacles.iter().any(|c| c.blocks_segment(p, &target))
                    || s.prisms.blocks(&Sight::new(p, &target)),
                in_footprint: s.fov.covers(p, &target),
                dist_xy_m: (p.xy() - g).norm(),
                alt_m: p.z,
            };
            let mut t_nv = 0;
            let (r, _) = self.reward.reward(&facts, &mut t_nv);
            // A small pull towards the target breaks ties between "not visible" states.
            total += r - facts.dist_xy_m;
        }
        total / self.paths.len() as f64
    }

    fn search(&self, s: &Sensed<'_>, uav: Uav, depth: usize) -> f64 {
        if depth == self.horizon {
            return 0.0;
        }
        let here = Sensed {
            uav: uav.position(s.uav_spec),
            level: uav.level,
            ..s.clone()
        };
        let mut best = f64::NEG_INFINITY;
        for &a in s.uav_spec.actions() {
            let next = after(&here, a);
            let p = next.position(s.uav_spec);
            if unsafe_at(s, &p) {
                continue;
            }
            let v = self.score(s, &p, depth + 1) + 0.9 * self.search(s, next, depth + 1);
            best = best.max(v);
        }
        if best == f64::NEG_INFINITY {
            self.reward.collision
        } else {
            best
        }
    }
}

impl Policy for Lookahead {
    fn name(&self) -> String {
        "lookahead".to_string()
    }

    fn reset(&mut self, seed: u64) {
        self.memory = TargetMemory::default();
        self.fallback.reset(seed);
        if let Some(family) = &self.family {
            let city = family.episode(seed);
            self.speed_guess = 0.5 * (city.target.speed_min + city.target.speed_max);
            self.roads = city.roads;
        } else if let Some(windows) = &self.windows {
            self.roads = windows.episode(seed).roads;
        }
    }

    fn act(&mut self, s: &Sensed<'_>) -> Action {
        self.memory.update(s);
        let (Some(last), true) = (self.memory.last(), self.memory.age() <= 12) else {
            return self.fallback.act(s);
        };
        self.predict_paths(last, self.memory.velocity(), self.memory.age());
        let now = Uav {
            x_m: s.uav.x,
            y_m: s.uav.y,
            level: s.level,
        };
        let mut best: Option<(Action, f64)> = None;
        for &a in s.uav_spec.actions() {
            let next = now.apply(a, s.uav_spec, s.side_m);
            let p = next.position(s.uav_spec);
            if unsafe_at(s, &p) {
                continue;
            }
            let v = self.score(s, &p, 1) + 0.9 * self.search(s, next, 1);
            if best.is_none_or(|(_, b)| v > b) {
                best = Some((a, v));
            }
        }
        best.map_or(Action::Up, |(a, _)| a)
    }
}
