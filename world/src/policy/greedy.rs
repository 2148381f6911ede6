//! The `greedy` baseline: fly at the last detection, keep it in the footprint,
//! never step into a known building, and search when the target is lost.

use nalgebra::{Vector2, Vector3};

use super::Policy;
use crate::geometry::Sight;
use crate::sense::Sensed;
use crate::uav::{Action, Uav};

/// How long a last detection is trusted, ticks.
const MEMORY_TICKS: u32 = 25;
/// Extra clearance kept from every building, metres (moving ones drift).
const CLEARANCE_M: f64 = 0.6;

/// Target memory shared by the hand-written baselines: the last detection in
/// the world frame and a velocity estimate from consecutive detections.
#[derive(Clone, Debug, Default)]
pub(crate) struct TargetMemory {
    last: Option<Vector2<f64>>,
    velocity: Vector2<f64>,
    age: u32,
}

impl TargetMemory {
    pub(crate) fn update(&mut self, s: &Sensed<'_>) {
        match s.target_from_uav {
            Some(rel) => {
                let p = s.uav.xy() + rel.xy();
                if let (Some(prev), true) = (self.last, self.age <= 3) {
                    let v = (p - prev) / f64::from(self.age + 1);
                    // Smooth: the detector may be noisy.
                    self.velocity = self.velocity * 0.5 + v * 0.5;
                }
                self.last = Some(p);
                self.age = 0;
            }
            None => self.age = self.age.saturating_add(1),
        }
    }

    /// Predicted position `ahead` ticks after now, if the memory is fresh.
    pub(crate) fn predict(&self, ahead: u32) -> Option<Vector2<f64>> {
        let last = self.last?;
        (self.age <= MEMORY_TICKS).then(|| last + self.velocity * f64::from(self.age + ahead))
    }

    pub(crate) fn last(&self) -> Option<Vector2<f64>> {
        self.last
    }

    pub(crate) fn velocity(&self) -> Vector2<f64> {
        self.velocity
    }

    pub(crate) fn age(&self) -> u32 {
        self.age
    }
}

/// Whether the UAV at `p` would be inside (or within the clearance of) a known building.
pub(crate) fn unsafe_at(s: &Sensed<'_>, p: &Vector3<f64>) -> bool {
    s.obstacles.iter().any(|c| {
        let r = c.radius_m + CLEARANCE_M;
        (p.xy() - c.center).norm_squared() <= r * r && p.z <= c.height_m + CLEARANCE_M
    }) || s.prisms.within(p, CLEARANCE_M)
}

/// The state after `a` from the sensed state.
pub(crate) fn after(s: &Sensed<'_>, a: Action) -> Uav {
    let now = Uav {
        x_m: s.uav.x,
        y_m: s.uav.y,
        level: s.level,
    };
    now.apply(a, s.uav_spec, s.side_m)
}

/// The hand-written greedy tracker.
#[derive(Clone, Debug, Default)]
pub struct Greedy {
    memory: TargetMemory,
    search_leg: u32,
    search_progress: f64,
    search_dir: usize,
}

impl Greedy {
    /// A greedy tracker with empty memory.
    pub fn new() -> Greedy {
        Greedy::default()
    }

    /// Lowest level whose footprint half-width covers `need_m`, or the top level.
    fn level_covering(s: &Sensed<'_>, need_m: f64) -> u32 {
        (0..s.uav_spec.n_levels)
            .find(|&l| s.fov.half_width_m(s.uav_spec.altitude_m(l)) >= need_m)
            .unwrap_or(s.uav_spec.n_levels - 1)
    }

    /// Best safe action by `score`, ties to the lowest index.
    pub(crate) fn best_safe(s: &Sensed<'_>, mut score: impl FnMut(&Uav) -> f64) -> Action {
        let mut best: Option<(Action, f64)> = None;
        for &a in s.uav_spec.actions() {
            let next = after(s, a);
            if unsafe_at(s, &next.position(s.uav_spec)) {
                continue;
            }
            let v = score(&next);
            if best.is_none_or(|(_, b)| v > b) {
                best = Some((a, v));
            }
        }
        // Every move is unsafe only when already inside a clearance ring: climb out.
        best.map_or(Action::Up, |(a, _)| a)
    }

    /// Chase a predicted target position.
    fn track(&self, s: &Sensed<'_>, goal: Vector2<f64>) -> Action {
        let slack = s.uav_spec.step_m + 1.0;
        let target = Vector3::new(goal.x, goal.y, 0.0);
        Greedy::best_safe(s, |next| {
            let p = next.position(s.uav_spec);
            let off = goal - p.xy();
            let need = off.x.abs().max(off.y.abs()) + slack;
            let want = Greedy::level_covering(s, need);
            let level_gap = (i64::from(next.level) - i64::from(want)).abs() as f64;
            let in_view = s.fov.covers(&p, &target);
            let blocked = s.obstacles.iter().any(|c| c.blocks_segment(&p, &target))
                || s.prisms.blocks(&Sight::new(&p, &target));
            -off.norm() - 1.5 * level_gap + if in_view && !blocked { 4.0 } else { 0.0 }
                - if blocked { 3.0 } else { 0.0 }
        })
    }

    /// Lost: climb to the top level, then fly an expanding square spiral
    /// around where the target was last seen (or where the UAV is).
    fn search(&mut self, s: &Sensed<'_>) -> Action {
        if s.level + 1 < s.uav_spec.n_levels
            && !unsafe_at(s, &after(s, Action::Up).position(s.uav_spec))
        {
            return Action::Up;
        }
        const DIRS: [Action; 4] = [Action::East, Action::North, Action::West, Action::South];
        let leg_m = s.fov.half_width_m(s.uav.z) * f64::from(1 + self.search_leg / 2);
        if self.search_progress >= leg_m {
            self.search_progress = 0.0;
            self.search_leg += 1;
            self.search_dir = (self.search_dir + 1) % 4;
        }
        self.search_progress += s.uav_spec.step_m;
        let wanted = DIRS[self.search_dir];
        let next = after(s, wanted);
        if !unsafe_at(s, &next.position(s.uav_spec)) && (next.x_m != s.uav.x || next.y_m != s.uav.y)
        {
            return wanted;
        }
        // Blocked by a building or the arena edge: turn the spiral.
        self.search_progress = leg_m;
        let home = self
            .memory
            .last()
            .unwrap_or(Vector2::new(s.side_m / 2.0, s.side_m / 2.0));
        Greedy::best_safe(s, |n| -(Vector2::new(n.x_m, n.y_m) - home).norm())
    }
}

impl Policy for Greedy {
    fn name(&self) -> String {
        "greedy".to_string()
    }

    fn reset(&mut self, _episode_seed: u64) {
        *self = Greedy::default();
    }

    fn act(&mut self, s: &Sensed<'_>) -> Action {
        self.memory.update(s);
        match self.memory.predict(1) {
            Some(goal) => {
                self.search_leg = 0;
                self.search_progress = 0.0;
                self.track(s, goal)
            }
            None => self.search(s),
        }
    }
}
