//! The environment: one UAV, one target, buildings, stepped one tick at a time.

use std::collections::VecDeque;

use base::Setpoint;
use nalgebra::Vector3;

use crate::dynamics::{Body, Dynamics, Seen, Target as FlyTarget};

use crate::fov::Fov;
use crate::geometry::{Cylinder, Sight};
use crate::layout::episode_layout;
use crate::metrics::EpisodeTally;
use crate::obstacles::{Obstacle, LAYOUT_ATTEMPTS};
use crate::prism::Prisms;
use crate::reward::RewardBranch;
use crate::reward::StepFacts;
use crate::rng::{derive_seed, stream, Rng};
use crate::scenario::{CollisionMode, Scenario};
use crate::sense::Sensed;
use crate::target::Target;
use crate::uav::{Action, Uav};

/// What one step did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepOutcome {
    /// The world's own reward (Algorithm 1).
    pub reward: f64,
    /// The branch of Algorithm 1 that gave it.
    pub branch: RewardBranch,
    /// The target was visible: in the footprint, in sight, no collision.
    pub visible: bool,
    /// The episode is over (`t_max` reached, or a crash).
    pub done: bool,
}

/// The future of an episode, from [`World::foresee`].
#[derive(Clone, Debug, PartialEq)]
pub struct Foresight {
    /// The target's ground position at each tick (z = 0).
    pub target: Vec<Vector3<f64>>,
    /// The buildings at each tick.
    pub obstacles: Vec<Vec<Cylinder>>,
    /// The buildings over polygons, which stand still.
    pub prisms: std::sync::Arc<Prisms>,
}

/// What Algorithm 1 judges of a UAV at `uav` and the target at `target` among
/// `obstacles` and `prisms`: the one definition the world and the oracle share.
pub(crate) fn judge(
    fov: &Fov,
    obstacles: &[Cylinder],
    prisms: &Prisms,
    uav: &Vector3<f64>,
    target: &Vector3<f64>,
) -> StepFacts {
    let collided = obstacles.iter().any(|c| c.contains(uav)) || prisms.contains(uav);
    let occluded = !collided && {
        let sight = Sight::new(uav, target);
        obstacles.iter().any(|c| c.blocks(&sight)) || prisms.blocks(&sight)
    };
    StepFacts {
        collided,
        occluded,
        in_footprint: fov.covers(uav, target),
        dist_xy_m: (uav.xy() - target.xy()).norm(),
        alt_m: uav.z,
    }
}

/// A sensor of the target in place of the scenario's `[sensor]` (which
/// hands the policy the target's true offset, with its noise and misses):
/// for instance a camera and a detector outside the world
/// (`perception::camera_sensor`). The world asks it once a tick, after the
/// tick's moves, for the target's offset from the UAV's true position as
/// the sensor reports it (`None`: not found); camera latency and a
/// collision's blindness still apply. It must draw only from its own seed
/// streams, so that the episode is the same as with any other sensor.
pub trait TargetSensor: std::fmt::Debug + Send + Sync {
    /// A new episode, `seed` the world's, the world already reset.
    fn reset(&mut self, world: &World, seed: u64);
    /// What it reports of the target this tick.
    fn sense(&mut self, world: &World) -> Option<Vector3<f64>>;
    /// A copy, for a cloned world.
    fn clone_box(&self) -> Box<dyn TargetSensor>;
}

impl Clone for Box<dyn TargetSensor> {
    fn clone(&self) -> Box<dyn TargetSensor> {
        self.clone_box()
    }
}

/// The simulator. Deterministic: [`World::reset`] with one seed gives the same
/// episode bit for bit, whatever the policy's own randomness or the thread.
#[derive(Clone, Debug)]
pub struct World {
    scenario: Scenario,
    layout: Vec<Obstacle>,
    obstacles_now: Vec<Cylinder>,
    any_dynamic: bool,
    /// For a layout that stands still, whether each road passes under a
    /// building (`roofed[edge]`); empty when buildings move. See
    /// [`World::target_hidden`].
    roofed: Vec<bool>,
    /// The target's ground position this tick (z = 0), kept as it moves:
    /// the world reads it several times a tick.
    target_now: Vector3<f64>,
    uav: Uav,
    target: Target,
    tick: u32,
    t_nv: u32,
    target_rng: Rng,
    sensor_rng: Rng,
    detection: Option<Vector3<f64>>,
    /// The sensor in place of the scenario's, if any ([`World::set_sensor`]).
    sensor: Option<Box<dyn TargetSensor>>,
    /// The multicopter, under [`crate::dynamics::Dynamics::Multicopter`].
    body: Option<Body>,
    /// Gusts and the position estimate's error.
    air_rng: Rng,
    /// Camera reports still on their way (camera latency), oldest first.
    in_flight: VecDeque<Option<Vector3<f64>>>,
    /// The buildings as collision prevention sees them this tick.
    seen: Vec<Seen>,
    done: bool,
    tally: EpisodeTally,
}

impl World {
    /// A world for `scenario`, reset with seed 0.
    pub fn new(scenario: Scenario) -> World {
        let placeholder_target = Target {
            from: 0,
            to: 0,
            edge: 0,
            along_m: 0.0,
            speed: 0.0,
            hold_left: 0,
        };
        let mut w = World {
            layout: Vec::with_capacity(scenario.max_obstacles()),
            obstacles_now: Vec::with_capacity(scenario.max_obstacles()),
            any_dynamic: false,
            roofed: Vec::new(),
            target_now: Vector3::zeros(),
            uav: Uav {
                x_m: 0.0,
                y_m: 0.0,
                level: 0,
            },
            target: placeholder_target,
            tick: 0,
            t_nv: 0,
            target_rng: Rng::new(0),
            sensor_rng: Rng::new(0),
            detection: None,
            sensor: None,
            body: None,
            air_rng: Rng::new(0),
            in_flight: VecDeque::new(),
            seen: Vec::new(),
            done: false,
            tally: EpisodeTally::new((scenario.uav.h_min_m, scenario.uav.h_max_m), scenario.t_max),
            scenario,
        };
        w.reset(0);
        w
    }

    /// How the vehicle flies from the next [`World::reset`] on (a family's
    /// draw keeps it, as it keeps dynamics set after loading).
    pub fn set_dynamics(&mut self, dynamics: Dynamics) {
        self.scenario.dynamics = dynamics;
    }

    /// Start a new episode from `seed`: for a scenario family, in the city
    /// `seed` draws from it ([`World::scenario`] is then that city's).
    pub fn reset(&mut self, seed: u64) {
        if let Some(family) = self.scenario.family.clone() {
            // A family varies the city and perhaps the vehicle, not how
            // it flies: the dynamics (perhaps set after loading) carry over.
            let dynamics = std::mem::take(&mut self.scenario.dynamics);
            self.scenario = family.episode(seed);
            self.scenario.dynamics = dynamics;
        }
        if let Some(windows) = self.scenario.windows.clone() {
            // As for a family: the window varies, the dynamics carry over.
            let dynamics = std::mem::take(&mut self.scenario.dynamics);
            self.scenario = windows.episode(seed);
            self.scenario.dynamics = dynamics;
        }
        if let Dynamics::HopBound(m) = &self.scenario.dynamics {
            // The hop that bounds the multicopter, on this episode's vehicle.
            self.scenario.uav.step_m = m.hop_bound_step_m();
            self.scenario.uav.hold_enabled = true;
        }
        let s = &self.scenario;
        self.target_rng = Rng::new(derive_seed(seed, stream::TARGET));
        self.sensor_rng = Rng::new(derive_seed(seed, stream::SENSOR));

        let start = if let Some(spec) = &s.layout {
            episode_layout(
                spec,
                s.side_m,
                &s.roads,
                seed,
                &mut self.layout,
                LAYOUT_ATTEMPTS,
            )
        } else {
            let mut layout_rng = Rng::new(derive_seed(seed, stream::LAYOUT));
            self.layout.clear();
            self.layout.extend_from_slice(&s.obstacles);
            s.start_nodes[layout_rng.below(s.start_nodes.len() as u64) as usize]
        };
        self.any_dynamic = self.layout.iter().any(Obstacle::is_dynamic);
        self.obstacles_now.clear();
        self.obstacles_now
            .extend(self.layout.iter().map(|o| o.at(0)));

        self.target = Target::new(&s.roads, start, &s.target, &mut self.target_rng);
        self.roofed.clear();
        if !self.any_dynamic {
            let roads = &s.roads;
            self.roofed.extend(roads.edges().iter().map(|e| {
                let (a, b) = (roads.nodes()[e.a], roads.nodes()[e.b]);
                self.obstacles_now.iter().any(|c| c.may_cover_segment(a, b))
            }));
        }
        self.target_now = self.locate_target();
        let p = s.roads.nodes()[start];
        self.uav = Uav {
            x_m: p.x,
            y_m: p.y,
            level: s.start_level,
        };
        self.air_rng = Rng::new(derive_seed(seed, stream::AIR));
        self.body = s
            .dynamics
            .multicopter()
            .map(|m| Body::at_rest(self.uav.position(&s.uav), m, &mut self.air_rng));
        self.in_flight.clear();
        self.tick = 0;
        self.t_nv = 0;
        self.done = false;
        self.tally = EpisodeTally::new((s.uav.h_min_m, s.uav.h_max_m), s.t_max);
        if let Some(mut sensor) = self.sensor.take() {
            sensor.reset(self, seed);
            self.sensor = Some(sensor);
        }
        let facts = self.facts();
        let seen = self.detect(&facts);
        self.detection = self.report(seen);
    }

    /// Sense the target with `sensor` instead of the scenario's `[sensor]`
    /// from the next [`World::reset`] on (`None`: the scenario's again).
    pub fn set_sensor(&mut self, sensor: Option<Box<dyn TargetSensor>>) {
        self.sensor = sensor;
    }

    /// The camera's report reaching the policy now, given what it sees now:
    /// under a multicopter's camera latency, what it saw that many ticks ago
    /// (nothing before then).
    fn report(&mut self, seen: Option<Vector3<f64>>) -> Option<Vector3<f64>> {
        let latency = self
            .scenario
            .dynamics
            .multicopter()
            .map_or(0, |m| m.camera_latency_ticks) as usize;
        if latency == 0 {
            return seen;
        }
        self.in_flight.push_back(seen);
        if self.in_flight.len() > latency {
            self.in_flight.pop_front().flatten()
        } else {
            None
        }
    }

    /// Advance one tick with `action`. After the episode is over this does
    /// nothing and reports `done`.
    ///
    /// `Hold` stays in place even where the scenario turns it off; callers
    /// that load a policy check its action set against the scenario's.
    ///
    /// Order within a tick: the UAV moves, the target moves, moving buildings
    /// move, then Algorithm 1 scores the new state.
    pub fn step(&mut self, action: Action) -> StepOutcome {
        if self.done {
            return StepOutcome {
                reward: 0.0,
                branch: RewardBranch::NotVisible,
                visible: false,
                done: true,
            };
        }
        if let Some(sp) = self.setpoint(action) {
            return self.fly(sp);
        }
        let s = &self.scenario;
        let from = self.uav_position();
        self.uav = self.uav.apply(action, &s.uav, s.side_m);
        self.advance_world();
        // A moving building is tested along the whole tick, so that it
        // cannot pass through the UAV between two samples. Static ones keep
        // the paper's test at tick ends: the UAV's discrete hop is the
        // paper's motion model, and their episodes stay as they were.
        let hit = self.any_dynamic && {
            let to = self.uav_position();
            let tick = self.tick;
            self.layout
                .iter()
                .zip(&self.obstacles_now)
                .filter(|(o, _)| o.is_dynamic())
                .any(|(o, now)| o.at(tick - 1).swept_hit(now.center, &from, &to))
        };
        self.score(self.facts_hit(hit))
    }

    /// The rest of a tick once the UAV has moved: the target drives, the
    /// clock advances, moving buildings move.
    fn advance_world(&mut self) {
        let s = &self.scenario;
        self.target.step(&s.roads, &s.target, &mut self.target_rng);
        self.target_now = self.locate_target();
        self.tick += 1;
        if self.any_dynamic {
            for (now, o) in self.obstacles_now.iter_mut().zip(&self.layout) {
                *now = o.at(self.tick);
            }
        }
    }

    /// The facts now, a collision if the tick's path `hit` a building.
    fn facts_hit(&self, hit: bool) -> StepFacts {
        let mut facts = self.facts();
        if hit && !facts.collided {
            facts.collided = true;
            facts.occluded = false;
        }
        facts
    }

    /// Algorithm 1 on the tick's facts, and the camera's report.
    fn score(&mut self, facts: StepFacts) -> StepOutcome {
        let (reward, branch) = self.scenario.reward.reward(&facts, &mut self.t_nv);
        let visible = branch == RewardBranch::Visible;
        // A target inside a footprint (its road runs under the building) is
        // hidden from every position: see `EpisodeMetrics::hidden_steps`.
        let hidden = self.target_hidden();
        self.tally.record(&facts, reward, branch, hidden);
        let seen = self.detect(&facts);
        self.detection = self.report(seen);
        self.done = self.tick >= self.scenario.t_max
            || (facts.collided && self.scenario.on_collision == CollisionMode::End);
        StepOutcome {
            reward,
            branch,
            visible,
            done: self.done,
        }
    }

    /// The setpoint `action` becomes under a multicopter (`None` in the
    /// discrete model): one move from the position estimate, pulled inside
    /// the arena plus margin and the height band, flown in one tick. The
    /// firmware computes the same in the same `f32` steps
    /// (`runtime::link::firmware`: `move_target`, `clamp_to_envelope`), from
    /// the estimate it reads in LOCAL_POSITION_NED and the vehicle's
    /// `TRK_*` parameters, so that SITL and `eval` fly the same setpoints.
    pub fn setpoint(&self, action: Action) -> Option<Setpoint> {
        let m = self.scenario.dynamics.multicopter()?;
        let u = &self.scenario.uav;
        let est = self.estimate();
        let from = [est.x as f32, est.y as f32, est.z as f32];
        let (h_min, h_max) = (u.h_min_m as f32, u.h_max_m as f32);
        let level_step = (h_max - h_min) / (u.n_levels - 1) as f32;
        let mut to = action.target_from(from, u.step_m as f32, level_step);
        let (margin, side) = (u.margin_m as f32, self.scenario.side_m as f32);
        for v in &mut to[..2] {
            *v = v.clamp(0.0 - margin, side + margin);
        }
        to[2] = to[2].clamp(h_min, h_max);
        Some(Setpoint::toward(from, to, m.tick_ms))
    }

    /// Fly one tick toward `sp` (world frame). Under a multicopter the body
    /// follows it at the physics rate, and a building it touches at any
    /// physics step is a collision (moving ones where they are at that
    /// moment); the target and buildings then move, and Algorithm 1 scores
    /// the pose at the tick's end. In the discrete model this is one move
    /// toward `sp` ([`World::action_toward`]).
    pub fn fly(&mut self, sp: Setpoint) -> StepOutcome {
        self.fly_with_acceleration(sp, [0.0; 3])
    }

    /// [`World::fly`] with an acceleration feed-forward, m/s² (world
    /// frame): what a vehicle flying PX4's offboard acceleration setpoints
    /// asks. The discrete model has no acceleration and moves as `fly` does.
    pub fn fly_with_acceleration(
        &mut self,
        sp: Setpoint,
        acceleration_m_s2: [f32; 3],
    ) -> StepOutcome {
        let Some(m) = self.scenario.dynamics.multicopter() else {
            let to = FlyTarget::from(sp).position;
            return self.step(self.action_toward(to));
        };
        if self.done {
            return self.step(Action::Hold);
        }
        let Some(body) = self.body.as_mut() else {
            unreachable!("reset gives a multicopter scenario its body");
        };
        let a = acceleration_m_s2.map(f64::from);
        let sp = FlyTarget {
            acceleration: Vector3::new(a[0], a[1], a[2]),
            ..FlyTarget::from(sp)
        };
        let n = m.substeps();
        let dt = m.tick_s() / f64::from(n);
        let t0 = f64::from(self.tick);
        // What collision prevention knows: the map now, and how each
        // building moves over this tick.
        self.seen.clear();
        self.seen.extend(
            self.layout
                .iter()
                .zip(&self.obstacles_now)
                .map(|(o, now)| Seen {
                    cylinder: *now,
                    velocity: if o.is_dynamic() {
                        let next = o.at_time(t0 + 1.0).center;
                        let v = (next - now.center) / m.tick_s();
                        Vector3::new(v.x, v.y, 0.0)
                    } else {
                        Vector3::zeros()
                    },
                }),
        );
        // Collision prevention knows a polygon by its enclosing cylinder
        // (`Prism::enclosing_cylinder`): conservative, as a vehicle's
        // obstacle map of circles would be.
        self.seen
            .extend(self.scenario.prisms.enclosing().iter().map(|&c| Seen {
                cylinder: c,
                velocity: Vector3::zeros(),
            }));
        let mut hit = false;
        for k in 1..=n {
            body.advance(m, &sp, &self.seen, dt, &mut self.air_rng);
            if !hit {
                let at = t0 + f64::from(k) / f64::from(n);
                hit = self.layout.iter().zip(&self.obstacles_now).any(|(o, now)| {
                    if o.is_dynamic() {
                        o.at_time(at).contains(&body.position)
                    } else {
                        now.contains(&body.position)
                    }
                }) || self.scenario.prisms.contains(&body.position);
            }
        }
        body.drift_estimate(m, &mut self.air_rng);
        let p = body.position;
        self.uav = Uav {
            x_m: p.x,
            y_m: p.y,
            level: self.scenario.uav.level_of(p.z),
        };
        self.advance_world();
        self.score(self.facts_hit(hit))
    }

    /// One discrete move toward `target` (world frame): along the axis with
    /// the largest offset in moves (steps horizontally, levels vertically),
    /// or hold when it is less than half a move away on every axis.
    pub fn action_toward(&self, target: Vector3<f64>) -> Action {
        let spec = &self.scenario.uav;
        let now = self.uav_position();
        let step = spec.step_m.max(1e-9);
        let level = spec.level_step_m().max(1e-9);
        let moves = [
            (target.x - now.x) / step,
            (target.y - now.y) / step,
            (target.z - now.z) / level,
        ];
        let (axis, offset) = moves
            .iter()
            .copied()
            .enumerate()
            .fold((0, 0.0f64), |best, (i, m)| {
                if m.abs() > best.1.abs() {
                    (i, m)
                } else {
                    best
                }
            });
        if offset.abs() < 0.5 || !offset.is_finite() {
            return Action::Hold;
        }
        match (axis, offset > 0.0) {
            (0, true) => Action::East,
            (0, false) => Action::West,
            (1, true) => Action::North,
            (1, false) => Action::South,
            (_, true) => Action::Up,
            (_, false) => Action::Down,
        }
    }

    fn facts(&self) -> StepFacts {
        judge(
            &self.scenario.fov,
            &self.obstacles_now,
            &self.scenario.prisms,
            &self.uav_position(),
            &self.target_position(),
        )
    }

    /// The rest of this episode as it will be whatever the UAV does: the
    /// target's ground position and the buildings at every tick from now to
    /// `t_max`, index 0 being the current tick.
    ///
    /// Nothing a vehicle could know; only the clairvoyant
    /// [`Oracle`](crate::policy::Oracle) uses it, to bound what any policy can
    /// score. The target's motion draws only on its own seed stream, so the
    /// UAV's moves cannot change it.
    pub fn foresee(&self) -> Foresight {
        let s = &self.scenario;
        let mut target = self.target.clone();
        let mut rng = self.target_rng.clone();
        let ticks = self.tick..=s.t_max.max(self.tick);
        let mut out = Foresight {
            target: Vec::with_capacity(ticks.clone().count()),
            obstacles: Vec::with_capacity(ticks.clone().count()),
            prisms: std::sync::Arc::default(),
        };
        for tick in ticks {
            if tick > self.tick {
                target.step(&s.roads, &s.target, &mut rng);
            }
            let p = target.position(&s.roads);
            out.target.push(Vector3::new(p.x, p.y, 0.0));
            out.obstacles
                .push(self.layout.iter().map(|o| o.at(tick)).collect());
        }
        out.prisms = std::sync::Arc::clone(&s.prisms);
        out
    }

    /// The camera's report for a state: the target only when visible, and
    /// then with the scenario's noise and misses.
    fn detect(&mut self, f: &StepFacts) -> Option<Vector3<f64>> {
        if let Some(mut sensor) = self.sensor.take() {
            // A collision blinds any sensor; otherwise it is the sensor's
            // to say (occlusion and the footprint are in its picture).
            let seen = sensor.sense(self).filter(|_| !f.collided);
            self.sensor = Some(sensor);
            return seen;
        }
        if f.collided || f.occluded || !f.in_footprint {
            return None;
        }
        let sensor = &self.scenario.sensor;
        if sensor.miss_probability > 0.0 && self.sensor_rng.chance(sensor.miss_probability) {
            return None;
        }
        let mut rel = self.target_position() - self.uav_position();
        if sensor.noise_std_m > 0.0 {
            rel.x += sensor.noise_std_m * self.sensor_rng.normal();
            rel.y += sensor.noise_std_m * self.sensor_rng.normal();
        }
        Some(rel)
    }

    /// What the vehicle knows now. Policies see only this.
    pub fn sense(&self) -> Sensed<'_> {
        let s = &self.scenario;
        let uav = self.estimate();
        Sensed {
            tick: self.tick,
            t_max: s.t_max,
            uav,
            // The hop flies whole levels: its level is the state's own,
            // not a rounding of the altitude made from it.
            level: match &self.body {
                Some(_) => s.uav.level_of(uav.z),
                None => self.uav.level,
            },
            target_from_uav: self.detection,
            obstacles: &self.obstacles_now,
            prisms: &s.prisms,
            side_m: s.side_m,
            uav_spec: &s.uav,
            fov: &s.fov,
            roads: &s.roads,
        }
    }

    /// The scenario this episode flies (for a family, this episode's draw).
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// Ground truth: the UAV's position (x, y, altitude).
    pub fn uav_position(&self) -> Vector3<f64> {
        match &self.body {
            Some(b) => b.position,
            None => self.uav.position(&self.scenario.uav),
        }
    }

    /// Where the vehicle believes it is: the truth, but for a multicopter's
    /// position-estimate error.
    pub fn estimate(&self) -> Vector3<f64> {
        match &self.body {
            Some(b) => b.estimate(),
            None => self.uav_position(),
        }
    }

    /// The multicopter's state (`None` in the discrete model).
    pub fn body(&self) -> Option<&Body> {
        self.body.as_ref()
    }

    /// Ground truth: the UAV's state (under a multicopter, its position and
    /// nearest height level).
    pub fn uav(&self) -> Uav {
        self.uav
    }

    /// Ground truth: the target's position on the ground (z = 0).
    pub fn target_position(&self) -> Vector3<f64> {
        self.target_now
    }

    fn locate_target(&self) -> Vector3<f64> {
        let p = self.target.position(&self.scenario.roads);
        Vector3::new(p.x, p.y, 0.0)
    }

    /// Whether the target is inside a building's footprint (its road runs
    /// under the building), which hides it from every position.
    ///
    /// A road that passes no footprint, by more than the margin
    /// [`Cylinder::may_cover_segment`] keeps, cannot have the target inside
    /// one however its position is rounded, so on a layout that stands still
    /// only the roads under a roof need the per-building test: most ticks
    /// skip it.
    fn target_hidden(&self) -> bool {
        let target = self.target_now;
        let under_cylinder = self.roofed.get(self.target.edge) != Some(&false)
            && self.obstacles_now.iter().any(|c| c.contains(&target));
        under_cylinder || self.scenario.prisms.covers(target.xy())
    }

    /// Ground truth: the target's state.
    pub fn target(&self) -> &Target {
        &self.target
    }

    /// The buildings at their current positions.
    pub fn obstacles(&self) -> &[Cylinder] {
        &self.obstacles_now
    }

    /// This episode's layout (tracks of moving buildings included).
    pub fn layout(&self) -> &[Obstacle] {
        &self.layout
    }

    /// Ticks since the reset.
    pub fn tick(&self) -> u32 {
        self.tick
    }

    /// Ticks since the target was last visible (`t_nv` of Algorithm 1).
    pub fn t_nv(&self) -> u32 {
        self.t_nv
    }

    /// Whether the episode is over.
    pub fn done(&self) -> bool {
        self.done
    }

    /// This episode's metrics so far.
    pub fn tally(&self) -> &EpisodeTally {
        &self.tally
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layout::LAYOUT_PROBES;

    #[test]
    fn an_episode_that_runs_out_of_attempts_flies_a_probe_in_full() {
        // Every random-n5 layout needs more than one candidate, so a budget
        // of one forces the fallback: probe `seed % LAYOUT_PROBES`, whole.
        let s = Scenario::load("random-n5").unwrap();
        let spec = s.layout.clone().unwrap();
        let mut world = World::new(s.clone());
        let mut out = Vec::new();
        for seed in [1000, 1001, 77_777, u64::MAX] {
            let start = episode_layout(&spec, s.side_m, &s.roads, seed, &mut out, 1);
            assert_eq!(out.len(), spec.n, "seed {seed}");
            world.reset(seed % LAYOUT_PROBES);
            assert_eq!(out, world.layout(), "seed {seed}");
            assert_eq!(
                s.roads.nodes()[start],
                world.uav_position().xy(),
                "seed {seed}"
            );
        }
    }
}
