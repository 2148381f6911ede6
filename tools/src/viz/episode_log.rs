//! One episode as a self-contained JSON log: what the trajectory plot and the
//! replay draw, whether the episode ran in the world model or in SITL.
//!
//! The format is documented field by field in `docs/replay-log.md`. It carries
//! the map (arena, roads, buildings, camera) as well as the ticks, so that a
//! log can be drawn without the scenario file it came from. SITL writes the
//! same struct: build it with [`EpisodeLog::from_trace`] and serialize it with
//! [`EpisodeLog::to_json`].

use anyhow::{bail, Context};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use world::eval::{eval_episode_seed, run_episode, TraceStep};
use world::fov::FootprintShape;
use world::obstacles::Obstacle;
use world::policy::Policy;
use world::reward::RewardBranch;
use world::{Action, Scenario, World};

/// The value of the `format` field.
pub const FORMAT: &str = "tfdqn-episode-log";

/// The version this code writes and reads. Bump it when a field changes meaning.
pub const VERSION: u32 = 1;

/// An episode, start to end.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeLog {
    /// Always [`FORMAT`].
    pub format: String,
    /// Always [`VERSION`].
    pub version: u32,
    /// Who ran it: `world` (the world model) or `sitl`.
    pub source: String,
    /// Scenario name.
    pub scenario: String,
    /// Policy name (`greedy`, `paper-n3.tfdqn`).
    pub policy: String,
    /// The run seed (`--seed`).
    pub seed: u64,
    /// The seed the world was reset with: `eval_episode_seed(seed, 0)` for
    /// logs made by `tfdqn`, so the episode is the first of `tfdqn eval --seed`.
    pub episode_seed: u64,
    /// Side of the square arena, metres.
    pub side_m: f64,
    /// Episode length limit, ticks.
    pub t_max: u32,
    /// The camera.
    pub fov: LogFov,
    /// The UAV's altitude band.
    pub uav: LogUav,
    /// The road network.
    pub roads: LogRoads,
    /// The buildings at tick 0.
    pub obstacles: Vec<LogObstacle>,
    /// The buildings over polygons (they stand still); absent when there
    /// are none, as in every log written before they existed.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub polygons: Vec<LogPolygon>,
    /// Positions at tick 0, before the first move.
    pub start: LogState,
    /// One entry per tick, in order, ticks 1, 2, ...
    pub steps: Vec<LogStep>,
}

/// The camera's field of view.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LogFov {
    /// Half-angle of the camera cone, degrees.
    pub half_angle_deg: f64,
    /// Footprint shape: `square` or `disk`.
    pub shape: LogFootprint,
}

/// Footprint shape of the downward camera.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LogFootprint {
    /// An axis-aligned square of side `2 z tan(theta)`.
    Square,
    /// A disk of diameter `2 z tan(theta)`.
    Disk,
}

/// The UAV's altitude band.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LogUav {
    /// Lowest altitude, metres.
    pub h_min_m: f64,
    /// Highest altitude (the ceiling), metres.
    pub h_max_m: f64,
}

/// The road network: junctions and the roads between them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LogRoads {
    /// Junctions, `[x, y]` metres.
    pub nodes: Vec<[f64; 2]>,
    /// Roads as pairs of junction indices.
    pub edges: Vec<[usize; 2]>,
}

/// A building: a vertical cylinder from the ground.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LogObstacle {
    /// Centre at tick 0, `[x, y]` metres.
    pub center: [f64; 2],
    /// Radius, metres.
    pub radius_m: f64,
    /// Height, metres.
    pub height_m: f64,
    /// The far end of its track, if it moves.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub moves_to: Option<[f64; 2]>,
}

/// A building over a polygon: a vertical prism from the ground.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LogPolygon {
    /// The footprint, `[[x, y], ...]` metres, counter-clockwise.
    pub outline: Vec<[f64; 2]>,
    /// Height of the roof, metres.
    pub height_m: f64,
}

/// Most vertices a log's polygon may have (`world::prism::MAX_PRISM_VERTICES`).
pub const MAX_LOG_POLYGON_VERTICES: usize = world::prism::MAX_PRISM_VERTICES;

/// Positions at one instant.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LogState {
    /// The UAV, `[x, y, altitude]` metres.
    pub uav: [f64; 3],
    /// The target, `[x, y, 0]` metres.
    pub target: [f64; 3],
}

/// Which branch of Algorithm 1 a tick took.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LogBranch {
    /// The UAV was inside a building.
    Collision,
    /// A building blocked the line of sight.
    Occluded,
    /// The target was in the footprint and in sight.
    Visible,
    /// The target was outside the footprint (the line of sight was clear).
    NotVisible,
}

impl From<RewardBranch> for LogBranch {
    fn from(b: RewardBranch) -> LogBranch {
        match b {
            RewardBranch::Collision => LogBranch::Collision,
            RewardBranch::Occluded => LogBranch::Occluded,
            RewardBranch::Visible => LogBranch::Visible,
            RewardBranch::NotVisible => LogBranch::NotVisible,
        }
    }
}

/// One tick: the move, the state after it, its reward.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LogStep {
    /// Tick after the move (1 for the first).
    pub tick: u32,
    /// The move: `north`, `south`, `west`, `east`, `up`, `down` or `hold`.
    pub action: String,
    /// The UAV after the move, `[x, y, altitude]` metres.
    pub uav: [f64; 3],
    /// The target after the move, `[x, y, 0]` metres.
    pub target: [f64; 3],
    /// The reward of Algorithm 1.
    pub reward: f64,
    /// Its branch.
    pub branch: LogBranch,
    /// Centres of the buildings now, in the order of `obstacles`; absent when
    /// no building moves.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub obstacles: Option<Vec<[f64; 2]>>,
}

fn xyz(v: &Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// Largest coordinate (and arena side) an episode log may hold, metres: a
/// thousand kilometres, far beyond any arena the world flies (10 km at
/// most) and the firmware's own position bound.
pub const MAX_LOG_COORD_M: f64 = 1.0e6;

impl EpisodeLog {
    /// Run `policy` for one episode of `scenario` in the world model and log
    /// it. The episode is the first of `tfdqn eval --seed seed`.
    pub fn record(scenario: &Scenario, policy: &mut dyn Policy, seed: u64) -> EpisodeLog {
        let episode_seed = eval_episode_seed(seed, 0);
        let mut world = World::new(scenario.clone());
        world.reset(episode_seed);
        let layout = world.layout().to_vec();
        let start = (world.uav_position(), world.target_position());
        let mut trace = Vec::with_capacity(scenario.t_max as usize);
        // `run_episode` resets again with the same seed: the same episode, bit for bit.
        run_episode(&mut world, policy, episode_seed, Some(&mut trace));
        EpisodeLog::from_trace(
            // The episode's own city, for a scenario family.
            world.scenario(),
            &policy.name(),
            "world",
            seed,
            episode_seed,
            &layout,
            start,
            &trace,
        )
    }

    /// A log from a recorded trace. `layout` is the episode's buildings (with
    /// their tracks), `start` the UAV and target positions at tick 0.
    #[allow(
        clippy::too_many_arguments,
        reason = "each is one documented field of the log; a builder would only rename them"
    )]
    pub fn from_trace(
        scenario: &Scenario,
        policy: &str,
        source: &str,
        seed: u64,
        episode_seed: u64,
        layout: &[Obstacle],
        start: (Vector3<f64>, Vector3<f64>),
        trace: &[TraceStep],
    ) -> EpisodeLog {
        let moving = layout.iter().any(Obstacle::is_dynamic);
        EpisodeLog {
            format: FORMAT.to_string(),
            version: VERSION,
            source: source.to_string(),
            scenario: scenario.name.clone(),
            policy: policy.to_string(),
            seed,
            episode_seed,
            side_m: scenario.side_m,
            t_max: scenario.t_max,
            fov: LogFov {
                half_angle_deg: scenario.fov.half_angle_rad().to_degrees(),
                shape: match scenario.fov.shape() {
                    FootprintShape::Square => LogFootprint::Square,
                    FootprintShape::Disk => LogFootprint::Disk,
                },
            },
            uav: LogUav {
                h_min_m: scenario.uav.h_min_m,
                h_max_m: scenario.uav.h_max_m,
            },
            roads: LogRoads {
                nodes: scenario.roads.nodes().iter().map(|p| [p.x, p.y]).collect(),
                edges: scenario.roads.edges().iter().map(|e| [e.a, e.b]).collect(),
            },
            obstacles: layout
                .iter()
                .map(|o| LogObstacle {
                    center: [o.base.center.x, o.base.center.y],
                    radius_m: o.base.radius_m,
                    height_m: o.base.height_m,
                    moves_to: o.moves_to.filter(|_| o.is_dynamic()).map(|p| [p.x, p.y]),
                })
                .collect(),
            polygons: scenario
                .prisms
                .as_slice()
                .iter()
                .map(|p| LogPolygon {
                    outline: p.outline().iter().map(|v| [v.x, v.y]).collect(),
                    height_m: p.height_m(),
                })
                .collect(),
            start: LogState {
                uav: xyz(&start.0),
                target: xyz(&start.1),
            },
            steps: trace
                .iter()
                .map(|s| LogStep {
                    tick: s.tick,
                    action: s.action.name().to_string(),
                    uav: xyz(&s.uav),
                    target: xyz(&s.target),
                    reward: s.reward,
                    branch: s.branch.into(),
                    obstacles: moving.then(|| {
                        layout
                            .iter()
                            .map(|o| {
                                let c = o.at(s.tick).center;
                                [c.x, c.y]
                            })
                            .collect()
                    }),
                })
                .collect(),
        }
    }

    /// The log as JSON text (compact: a replay embeds it).
    pub fn to_json(&self) -> String {
        // Serializing plain numbers, strings and vectors cannot fail.
        serde_json::to_string(self).unwrap_or_default()
    }

    /// Read and check a log; errors name the field at fault.
    pub fn from_json(text: &str) -> anyhow::Result<EpisodeLog> {
        let probe: serde_json::Value = serde_json::from_str(text).context("not JSON")?;
        match probe.get("format").and_then(|f| f.as_str()) {
            Some(FORMAT) => {}
            Some(other) => bail!("`format` is `{other}`, not `{FORMAT}`"),
            None => bail!("no `format` field: not a tfdqn episode log (see docs/replay-log.md)"),
        }
        match probe.get("version").and_then(|v| v.as_u64()) {
            Some(v) if v == u64::from(VERSION) => {}
            Some(v) => bail!("version {v} is not supported (this tfdqn reads version {VERSION})"),
            None => bail!("no `version` field"),
        }
        let log: EpisodeLog = serde_json::from_value(probe)
            .context("does not match the episode-log format (docs/replay-log.md)")?;
        log.validate()?;
        Ok(log)
    }

    /// Check what serde cannot: finite numbers within [`MAX_LOG_COORD_M`],
    /// indices in range, ticks in order.
    pub fn validate(&self) -> anyhow::Result<()> {
        // Finite, and within a bound that keeps a plot's extent (and so the
        // work of drawing it) what an arena's is: a coordinate near 1e308
        // made `plot trajectory` run for more than ten minutes.
        let finite = |v: &[f64]| {
            v.iter()
                .all(|x| x.is_finite() && x.abs() <= MAX_LOG_COORD_M)
        };
        if !(self.side_m.is_finite() && self.side_m > 0.0 && self.side_m <= MAX_LOG_COORD_M) {
            bail!(
                "`side_m` must be a positive number of at most {MAX_LOG_COORD_M} m, not {}",
                self.side_m
            );
        }
        if !(self.fov.half_angle_deg > 0.0 && self.fov.half_angle_deg < 90.0) {
            bail!(
                "`fov.half_angle_deg` must lie in (0, 90), not {}",
                self.fov.half_angle_deg
            );
        }
        if !(finite(&[self.uav.h_min_m, self.uav.h_max_m]) && self.uav.h_min_m <= self.uav.h_max_m)
        {
            bail!("`uav` must have finite h_min_m <= h_max_m");
        }
        for (i, n) in self.roads.nodes.iter().enumerate() {
            if !finite(n) {
                bail!("`roads.nodes[{i}]` is not a finite coordinate within {MAX_LOG_COORD_M} m");
            }
        }
        for (i, e) in self.roads.edges.iter().enumerate() {
            if e.iter().any(|&n| n >= self.roads.nodes.len()) {
                bail!("`roads.edges[{i}]` = {e:?} names a junction that does not exist ({} junctions)", self.roads.nodes.len());
            }
        }
        for (i, o) in self.obstacles.iter().enumerate() {
            let ok = finite(&o.center)
                && o.radius_m.is_finite()
                && o.radius_m > 0.0
                && o.height_m.is_finite()
                && o.height_m > 0.0;
            if !ok || o.moves_to.is_some_and(|m| !finite(&m)) {
                bail!("`obstacles[{i}]` needs a finite centre and a positive radius and height");
            }
        }
        for (i, p) in self.polygons.iter().enumerate() {
            let ok = (3..=MAX_LOG_POLYGON_VERTICES).contains(&p.outline.len())
                && p.outline.iter().all(|v| finite(v))
                && p.height_m.is_finite()
                && p.height_m > 0.0;
            if !ok {
                bail!(
                    "`polygons[{i}]` needs 3 to {MAX_LOG_POLYGON_VERTICES} finite vertices and a \
                     positive height"
                );
            }
        }
        if !finite(&self.start.uav) || !finite(&self.start.target) {
            bail!("`start` positions must be finite");
        }
        if self.steps.is_empty() {
            bail!("`steps` is empty: nothing to draw");
        }
        let mut last_tick = 0;
        for (i, s) in self.steps.iter().enumerate() {
            if s.tick <= last_tick {
                bail!(
                    "`steps[{i}].tick` = {} does not follow tick {last_tick}",
                    s.tick
                );
            }
            last_tick = s.tick;
            if !Action::ALL.iter().any(|a| a.name() == s.action) {
                bail!("`steps[{i}].action` = `{}` is not a move (north, south, west, east, up, down, hold)", s.action);
            }
            if !finite(&s.uav) || !finite(&s.target) || !s.reward.is_finite() {
                bail!(
                    "`steps[{i}]` has a position or reward that is not a finite number (positions \
                     within {MAX_LOG_COORD_M} m)"
                );
            }
            if let Some(obs) = &s.obstacles {
                if obs.len() != self.obstacles.len() {
                    bail!(
                        "`steps[{i}].obstacles` has {} centres for {} buildings",
                        obs.len(),
                        self.obstacles.len()
                    );
                }
                if obs.iter().any(|c| !finite(c)) {
                    bail!("`steps[{i}].obstacles` has a centre that is not finite");
                }
            }
        }
        Ok(())
    }

    /// The UAV's positions, tick 0 first.
    pub fn uav_path(&self) -> impl Iterator<Item = [f64; 3]> + Clone + '_ {
        std::iter::once(self.start.uav).chain(self.steps.iter().map(|s| s.uav))
    }

    /// The target's positions, tick 0 first.
    pub fn target_path(&self) -> impl Iterator<Item = [f64; 3]> + Clone + '_ {
        std::iter::once(self.start.target).chain(self.steps.iter().map(|s| s.target))
    }

    /// The square `[lo, hi]` (metres, both axes) that holds the arena and
    /// everything that moved: the UAV may fly a margin beyond the arena.
    pub fn extent_m(&self) -> (f64, f64) {
        let coords = self
            .uav_path()
            .chain(self.target_path())
            .flat_map(|p| [p[0], p[1]]);
        let (lo, hi) = coords.fold((0.0f64, self.side_m), |(lo, hi), v| (lo.min(v), hi.max(v)));
        // A little room so a vehicle on the edge is not cut in half.
        let pad = if lo < 0.0 || hi > self.side_m {
            0.02 * (hi - lo)
        } else {
            0.0
        };
        (lo - pad, hi + pad)
    }

    /// Ticks with the target visible.
    pub fn visible_steps(&self) -> usize {
        self.steps
            .iter()
            .filter(|s| s.branch == LogBranch::Visible)
            .count()
    }

    /// Sum of rewards.
    pub fn total_reward(&self) -> f64 {
        self.steps.iter().map(|s| s.reward).sum()
    }

    /// Mean horizontal UAV-target distance over the ticks, metres.
    pub fn avg_distance_m(&self) -> f64 {
        let sum: f64 = self
            .steps
            .iter()
            .map(|s| (s.uav[0] - s.target[0]).hypot(s.uav[1] - s.target[1]))
            .sum();
        sum / self.steps.len().max(1) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use world::policy::Greedy;

    fn greedy_log(scenario: &str, seed: u64) -> EpisodeLog {
        let s = Scenario::load(scenario).unwrap();
        EpisodeLog::record(&s, &mut Greedy::new(), seed)
    }

    #[test]
    fn a_recorded_episode_is_the_first_eval_episode() {
        let s = Scenario::load("paper-n3").unwrap();
        let log = greedy_log("paper-n3", 7);
        let mut world = World::new(s);
        let m = run_episode(
            &mut world,
            &mut Greedy::new(),
            eval_episode_seed(7, 0),
            None,
        );
        assert_eq!(log.steps.len() as u32, m.steps);
        assert_eq!(log.visible_steps() as u32, m.visible_steps);
        assert!((log.total_reward() - m.reward).abs() < 1e-9);
        assert!(
            (log.avg_distance_m() - m.avg_distance_m).abs() < 1e-9,
            "{} vs {}",
            log.avg_distance_m(),
            m.avg_distance_m
        );
        assert_eq!(log.obstacles.len(), 3);
        assert!(
            log.steps.iter().all(|s| s.obstacles.is_none()),
            "paper-n3's buildings do not move"
        );
        assert_eq!(log.uav_path().count(), log.steps.len() + 1);
        log.validate().unwrap();
        let (lo, hi) = log.extent_m();
        assert!(lo <= 0.0 && hi >= 100.0);
        assert!(log
            .uav_path()
            .all(|p| (lo..=hi).contains(&p[0]) && (lo..=hi).contains(&p[1])));
    }

    #[test]
    fn json_round_trips() {
        let log = greedy_log("paper-n5", 1);
        let back = EpisodeLog::from_json(&log.to_json()).unwrap();
        assert!(back == log, "the log changed in a JSON round trip");
    }

    #[test]
    fn polygons_are_logged_and_checked() {
        let s = Scenario::load("helsinki-south").unwrap();
        let log = greedy_log("helsinki-south", 2);
        assert_eq!(log.polygons.len(), s.prisms.len());
        assert_eq!(
            log.polygons[0].outline.len(),
            s.prisms.as_slice()[0].outline().len()
        );
        let back = EpisodeLog::from_json(&log.to_json()).unwrap();
        assert!(back == log, "the log changed in a JSON round trip");
        // A log without polygons says nothing of them.
        assert!(!greedy_log("paper-n3", 2).to_json().contains("polygons"));
        let mut bad = log.clone();
        bad.polygons[3].outline.truncate(2);
        let err = EpisodeLog::from_json(&bad.to_json())
            .unwrap_err()
            .to_string();
        assert!(err.contains("polygons[3]"), "{err}");
    }

    #[test]
    fn moving_buildings_are_logged_every_tick() {
        let s = Scenario::load("urban-hard").unwrap();
        let log = EpisodeLog::record(&s, &mut Greedy::new(), 3);
        // urban-hard draws a third of its twelve buildings as moving ones.
        let moving = log
            .obstacles
            .iter()
            .position(|o| o.moves_to.is_some())
            .expect("a moving building");
        let at = |k: usize| {
            log.steps[k]
                .obstacles
                .as_ref()
                .expect("positions of moving buildings")[moving]
        };
        assert_eq!(
            log.steps[0].obstacles.as_ref().unwrap().len(),
            log.obstacles.len()
        );
        assert_ne!(at(0), at(log.steps.len() - 1), "it moved");
        EpisodeLog::from_json(&log.to_json()).unwrap();
    }

    fn check_refused(edit: impl FnOnce(&mut serde_json::Value), expected: &str) {
        let mut v: serde_json::Value =
            serde_json::from_str(&greedy_log("paper-n3", 0).to_json()).unwrap();
        edit(&mut v);
        let err = format!("{:#}", EpisodeLog::from_json(&v.to_string()).unwrap_err());
        assert!(err.contains(expected), "expected `{expected}` in `{err}`");
    }

    #[test]
    fn bad_logs_are_refused_with_the_field() {
        check_refused(|v| v["format"] = "other".into(), "`format` is `other`");
        check_refused(|v| v["version"] = 99.into(), "version 99 is not supported");
        check_refused(|v| v["steps"] = serde_json::json!([]), "`steps` is empty");
        check_refused(|v| v["steps"][3]["tick"] = 1.into(), "`steps[3].tick` = 1");
        check_refused(
            |v| v["steps"][0]["action"] = "jump".into(),
            "`jump` is not a move",
        );
        check_refused(
            |v| v["steps"][0]["branch"] = "maybe".into(),
            "does not match",
        );
        check_refused(
            |v| v["roads"]["edges"][0] = serde_json::json!([0, 999]),
            "`roads.edges[0]`",
        );
        check_refused(
            |v| v["obstacles"][0]["radius_m"] = (-1.0).into(),
            "`obstacles[0]`",
        );
        check_refused(
            |v| v["steps"][2]["obstacles"] = serde_json::json!([[1.0, 2.0]]),
            "has 1 centres for 3 buildings",
        );
        check_refused(|v| v["surprise"] = 1.into(), "unknown field");
        assert!(EpisodeLog::from_json("{")
            .unwrap_err()
            .to_string()
            .contains("not JSON"));
        assert!(EpisodeLog::from_json("{}")
            .unwrap_err()
            .to_string()
            .contains("no `format` field"));
    }
}
