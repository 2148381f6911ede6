//! Scenarios: every setting of an arena, read from a TOML file and validated.
//!
//! Each field is documented once, in `docs/scenarios.md`. Parsing goes through
//! `Raw*` structs that mirror the file (unknown fields refused), then
//! [`Scenario::from_toml`] checks every value and builds the world's types.

use base::input_file::{self, InputFileError};
use nalgebra::Vector2;
use serde::Deserialize;

use crate::dynamics::{Dynamics, MulticopterSpec, WindSpec};
use crate::fov::{FootprintShape, Fov};
use crate::geometry::Cylinder;
use crate::layout::{LAYOUT_PROBES, LAYOUT_PROBE_ATTEMPTS};
use crate::obstacles::{LayoutSpec, Obstacle, LAYOUT_ATTEMPTS};
use crate::reward::{NotVisibleForm, RewardSpec};
use crate::roads::{Edge, RoadGraph};
use crate::target::TargetSpec;
use crate::uav::UavSpec;

mod family;
pub use family::{Family, FamilyField, MAX_VEHICLES};

/// What happens when the UAV flies into a building.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CollisionMode {
    /// The episode ends (a crash). The default.
    End,
    /// The episode goes on, as in the paper's Algorithm 1.
    Continue,
}

/// Detection noise and misses of the simulated camera.
#[derive(Clone, Debug, PartialEq)]
pub struct SensorSpec {
    /// Standard deviation of the Gaussian noise on each horizontal axis of a detection, metres.
    pub noise_std_m: f64,
    /// Chance that a visible target is not reported.
    pub miss_probability: f64,
}

/// A validated scenario.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// Short name (`paper-n3`).
    pub name: String,
    /// One line for `tfdqn scenarios`.
    pub description: String,
    /// Where it came from: `builtin:NAME` or a file path.
    pub source: String,
    /// Side of the square arena, metres.
    pub side_m: f64,
    /// The road network.
    pub roads: RoadGraph,
    /// How the target drives.
    pub target: TargetSpec,
    /// How the UAV moves.
    pub uav: UavSpec,
    /// How it flies between decisions (`[dynamics]`; the paper's discrete hop
    /// when absent).
    pub dynamics: Dynamics,
    /// Height level the UAV starts at.
    pub start_level: u32,
    /// The camera.
    pub fov: Fov,
    /// Detection noise and misses.
    pub sensor: SensorSpec,
    /// Reward constants.
    pub reward: RewardSpec,
    /// Episode length `t_max`, ticks.
    pub t_max: u32,
    /// What a collision does.
    pub on_collision: CollisionMode,
    /// The fixed layout (empty when `layout` draws a new one every episode).
    pub obstacles: Vec<Obstacle>,
    /// Constraints for a random layout drawn every episode.
    pub layout: Option<LayoutSpec>,
    /// Junctions where an episode may start (the UAV above them clear of every building).
    pub start_nodes: Vec<usize>,
    /// The family this scenario belongs to (a `[family]` table): every
    /// episode flies its own draw of it ([`Family::episode`]).
    pub family: Option<std::sync::Arc<Family>>,
    /// The values this scenario drew from its family, in draw order (empty
    /// for a scenario without one; the family's low corner as loaded).
    pub drawn: Vec<(FamilyField, f64)>,
    /// The vehicle this scenario drew from its family's `[[family.vehicles]]`
    /// (`None` for a scenario that gives its own `[uav]`).
    pub vehicle: Option<String>,
}

/// Why a scenario was refused: the file, the field and the reason.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ScenarioError {
    /// The file (or `builtin:NAME`).
    pub file: String,
    /// The field, as a TOML path (`reward.collision`, `obstacles[2].center`); empty when unknown.
    pub field: String,
    /// What is wrong with it.
    pub reason: String,
}

impl std::fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.field.is_empty() {
            write!(f, "scenario {}: {}", self.file, self.reason)
        } else {
            write!(
                f,
                "scenario {}: field `{}`: {}",
                self.file, self.field, self.reason
            )
        }
    }
}

impl std::error::Error for ScenarioError {}

/// Largest scenario file read, bytes: the shipped ones are under 4 KiB, and
/// an explicit road graph of [`crate::roads::MAX_ROAD_NODES`] junctions
/// fits well inside.
pub const MAX_SCENARIO_BYTES: u64 = 1 << 20;

/// Most buildings a scenario can hold, fixed (`[[obstacles]]`) or drawn
/// (`layout.n`). Every tick tests each of them against the UAV and the line
/// of sight, so this bounds a tick's cost.
pub const MAX_BUILDINGS: usize = 64;

/// Fastest a building may move, metres per tick: a quarter of the paper's
/// 2 m move, so a UAV can always outrun one, and the bound the runtime's
/// shield predicts within (`runtime::motion::MAX_OBSTACLE_SPEED_M`, the same
/// number). Faster "buildings" are vehicles, which this world does not model.
pub const MAX_BUILDING_SPEED: f64 = 0.5;

macro_rules! builtin {
    ($($name:literal),* $(,)?) => {
        /// The scenarios shipped in `scenarios/`, compiled in: `(name, TOML text)`.
        pub const BUILTIN: &[(&str, &str)] = &[
            $(($name, include_str!(concat!("../../scenarios/", $name, ".toml")))),*
        ];
    };
}

builtin!(
    "paper-n3",
    "paper-n5",
    "paper-n7",
    "authors-sim",
    "random-n5",
    "urban-hard",
    "city-family",
    "paper-n5-multicopter",
    "city-fleet"
);

impl Scenario {
    /// A shipped scenario by name, or a TOML file by path.
    ///
    /// A string that names a shipped scenario is that scenario; anything
    /// else is read as a path.
    pub fn load(name_or_path: &str) -> Result<Scenario, ScenarioError> {
        if let Some((name, text)) = BUILTIN.iter().find(|(n, _)| *n == name_or_path) {
            return Scenario::from_toml(text, &format!("builtin:{name}"));
        }
        let path = std::path::Path::new(name_or_path);
        let text = input_file::read_to_string(path, MAX_SCENARIO_BYTES).map_err(|e| {
            let reason = match &e {
                InputFileError::Io { source, .. }
                    if source.kind() == std::io::ErrorKind::NotFound =>
                {
                    let names: Vec<&str> = BUILTIN.iter().map(|(n, _)| *n).collect();
                    format!(
                        "no such file, and not a shipped scenario (those are: {})",
                        names.join(", ")
                    )
                }
                InputFileError::Io { source, .. } => format!("cannot read: {source}"),
                other => other.to_string(),
            };
            ScenarioError {
                file: name_or_path.to_string(),
                field: String::new(),
                reason,
            }
        })?;
        Scenario::from_toml(&text, name_or_path)
    }

    /// Parse and validate a scenario; `file` names it in errors.
    pub fn from_toml(text: &str, file: &str) -> Result<Scenario, ScenarioError> {
        if let Ok(table) = toml::from_str::<toml::Table>(text) {
            if table.contains_key("family") {
                return family::load(table, file);
            }
        }
        let raw: RawScenario = toml::from_str(text).map_err(|e| ScenarioError {
            file: file.to_string(),
            field: String::new(),
            reason: e.to_string().trim_end().to_string(),
        })?;
        let mut v = Validator { file, error: None };
        let s = raw.validate(&mut v, file, true);
        match (v.error, s) {
            (Some(e), _) => Err(e),
            (None, Some(s)) => Ok(s),
            (None, None) => Err(ScenarioError {
                file: file.to_string(),
                field: String::new(),
                reason: "invalid scenario".to_string(),
            }),
        }
    }

    /// Whether every episode draws a new layout.
    pub fn random_layout(&self) -> bool {
        self.layout.is_some()
    }

    /// The largest number of buildings an episode can have (over the
    /// family, for one).
    pub fn max_obstacles(&self) -> usize {
        self.buildings_range()[1]
    }

    /// The range of `field` over the family, or its value here.
    fn family_range(&self, field: FamilyField, value: f64) -> [f64; 2] {
        self.family
            .as_ref()
            .and_then(|f| f.range(field))
            .unwrap_or([value, value])
    }

    /// The arena sides episodes fly, metres: `[side_m, side_m]` but for a family.
    pub fn side_range_m(&self) -> [f64; 2] {
        self.family_range(FamilyField::SideM, self.side_m)
    }

    /// The building counts episodes fly.
    pub fn buildings_range(&self) -> [usize; 2] {
        match &self.layout {
            Some(l) => {
                let [lo, hi] = self.family_range(FamilyField::LayoutN, l.n as f64);
                [lo as usize, hi as usize]
            }
            None => [self.obstacles.len(); 2],
        }
    }

    /// This scenario as each vehicle its episodes may fly would fly it: one
    /// scenario per `[[family.vehicles]]` entry, or this one alone. What
    /// checks a vehicle (a blob's envelope, the trainer's export) checks
    /// every one of these.
    pub fn vehicle_scenarios(&self) -> Vec<Scenario> {
        match &self.family {
            Some(f) => f.with_each_vehicle(self),
            None => vec![self.clone()],
        }
    }

    /// The slowest and fastest target speeds episodes may draw, m/tick.
    pub fn target_speed_range(&self) -> [f64; 2] {
        let lo = self.family_range(FamilyField::TargetSpeedMin, self.target.speed_min)[0];
        let hi = self.family_range(FamilyField::TargetSpeedMax, self.target.speed_max)[1];
        [lo, hi]
    }
}

/// Records the first validation failure.
struct Validator<'a> {
    file: &'a str,
    error: Option<ScenarioError>,
}

impl Validator<'_> {
    fn check(&mut self, ok: bool, field: &str, reason: impl FnOnce() -> String) -> bool {
        if !ok && self.error.is_none() {
            self.error = Some(ScenarioError {
                file: self.file.to_string(),
                field: field.to_string(),
                reason: reason(),
            });
        }
        ok
    }

    fn range(&mut self, value: f64, lo: f64, hi: f64, field: &str) -> bool {
        self.check(
            value.is_finite() && value >= lo && value <= hi,
            field,
            || format!("{value} is out of range [{lo}, {hi}]"),
        )
    }
}

/// A TOML array of exactly two elements. serde's own `[T; 2]` reads the
/// first two and drops the rest (`hold_ticks = [3, 8, 9]` would load as
/// `[3, 8]`); this refuses any other length, and toml's error names the line.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Pair<T>([T; 2]);

impl<'de, T: Deserialize<'de>> Deserialize<'de> for Pair<T> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let items = Vec::<T>::deserialize(d)?;
        let n = items.len();
        <[T; 2]>::try_from(items)
            .map(Pair)
            .map_err(|_| serde::de::Error::invalid_length(n, &"exactly 2 elements"))
    }
}

impl<T> std::ops::Deref for Pair<T> {
    type Target = [T; 2];
    fn deref(&self) -> &[T; 2] {
        &self.0
    }
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    name: String,
    description: String,
    arena: RawArena,
    roads: RawRoads,
    target: RawTarget,
    uav: RawUav,
    sensor: RawSensor,
    reward: RawReward,
    episode: RawEpisode,
    #[serde(default)]
    obstacles: Vec<RawObstacle>,
    layout: Option<RawLayout>,
    dynamics: Option<RawDynamics>,
}

#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "lowercase")]
enum RawModel {
    Discrete,
    Multicopter,
}

/// `[dynamics]`: every field but `model` optional, defaulting to
/// [`MulticopterSpec::default`].
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDynamics {
    model: RawModel,
    tick_ms: Option<u32>,
    physics_hz: Option<u32>,
    xy_vel_max_m_s: Option<f64>,
    z_vel_max_up_m_s: Option<f64>,
    z_vel_max_dn_m_s: Option<f64>,
    acc_hor_max_m_s2: Option<f64>,
    acc_up_max_m_s2: Option<f64>,
    acc_down_max_m_s2: Option<f64>,
    jerk_max_m_s3: Option<f64>,
    xy_p: Option<f64>,
    z_p: Option<f64>,
    xy_vel_p: Option<f64>,
    z_vel_p: Option<f64>,
    drag_per_s: Option<f64>,
    wind_m_s: Option<f64>,
    wind_from_deg: Option<f64>,
    gust_m_s: Option<f64>,
    gust_tau_s: Option<f64>,
    position_noise_m: Option<f64>,
    camera_latency_ticks: Option<u32>,
    collision_prevention_m: Option<f64>,
}

impl RawDynamics {
    /// The dynamics, checked into `v`.
    fn validate(&self, v: &mut Validator<'_>, side: f64) -> Dynamics {
        let d = MulticopterSpec::default();
        let reals = [
            (
                self.xy_vel_max_m_s,
                d.xy_vel_max_m_s,
                "xy_vel_max_m_s",
                0.1,
                100.0,
            ),
            (
                self.z_vel_max_up_m_s,
                d.z_vel_max_up_m_s,
                "z_vel_max_up_m_s",
                0.1,
                100.0,
            ),
            (
                self.z_vel_max_dn_m_s,
                d.z_vel_max_dn_m_s,
                "z_vel_max_dn_m_s",
                0.1,
                100.0,
            ),
            (
                self.acc_hor_max_m_s2,
                d.acc_hor_max_m_s2,
                "acc_hor_max_m_s2",
                0.1,
                100.0,
            ),
            (
                self.acc_up_max_m_s2,
                d.acc_up_max_m_s2,
                "acc_up_max_m_s2",
                0.1,
                100.0,
            ),
            (
                self.acc_down_max_m_s2,
                d.acc_down_max_m_s2,
                "acc_down_max_m_s2",
                0.1,
                100.0,
            ),
            (
                self.jerk_max_m_s3,
                d.jerk_max_m_s3,
                "jerk_max_m_s3",
                0.1,
                1000.0,
            ),
            (self.xy_p, d.xy_p, "xy_p", 0.01, 100.0),
            (self.z_p, d.z_p, "z_p", 0.01, 100.0),
            (self.xy_vel_p, d.xy_vel_p, "xy_vel_p", 0.01, 100.0),
            (self.z_vel_p, d.z_vel_p, "z_vel_p", 0.01, 100.0),
            (self.drag_per_s, d.drag_per_s, "drag_per_s", 0.0, 10.0),
            (self.wind_m_s, d.wind.mean_m_s, "wind_m_s", 0.0, 50.0),
            (
                self.wind_from_deg,
                d.wind.from_deg,
                "wind_from_deg",
                0.0,
                360.0,
            ),
            (self.gust_m_s, d.wind.gust_m_s, "gust_m_s", 0.0, 20.0),
            (
                self.gust_tau_s,
                d.wind.gust_tau_s,
                "gust_tau_s",
                0.1,
                1000.0,
            ),
            (
                self.position_noise_m,
                d.position_noise_m,
                "position_noise_m",
                0.0,
                side,
            ),
            (
                self.collision_prevention_m,
                d.collision_prevention_m,
                "collision_prevention_m",
                0.0,
                side,
            ),
        ]
        .map(|(given, default, field, lo, hi)| {
            let value = given.unwrap_or(default);
            v.range(value, lo, hi, &format!("dynamics.{field}"));
            (given.is_some(), value)
        });
        let tick_ms = self.tick_ms.unwrap_or(d.tick_ms);
        let physics_hz = self.physics_hz.unwrap_or(d.physics_hz);
        let latency = self.camera_latency_ticks.unwrap_or(d.camera_latency_ticks);
        v.check((10..=10_000).contains(&tick_ms), "dynamics.tick_ms", || {
            format!("{tick_ms} is out of range [10, 10000]")
        });
        v.check(
            (10..=2_000).contains(&physics_hz),
            "dynamics.physics_hz",
            || format!("{physics_hz} is out of range [10, 2000]"),
        );
        v.check(latency <= 100, "dynamics.camera_latency_ticks", || {
            format!("{latency} is out of range [0, 100]")
        });
        if self.model == RawModel::Discrete {
            let tuned = reals.iter().any(|(given, _)| *given)
                || self.tick_ms.is_some()
                || self.physics_hz.is_some()
                || self.camera_latency_ticks.is_some();
            v.check(!tuned, "dynamics.model", || {
                "the discrete model has no settings: give `model = \"multicopter\"` or drop them"
                    .into()
            });
            return Dynamics::Discrete;
        }
        let [xy_vel_max_m_s, z_vel_max_up_m_s, z_vel_max_dn_m_s, acc_hor_max_m_s2, acc_up_max_m_s2, acc_down_max_m_s2, jerk_max_m_s3, xy_p, z_p, xy_vel_p, z_vel_p, drag_per_s, wind_m_s, wind_from_deg, gust_m_s, gust_tau_s, position_noise_m, collision_prevention_m] =
            reals.map(|(_, value)| value);
        Dynamics::Multicopter(MulticopterSpec {
            tick_ms,
            physics_hz,
            xy_vel_max_m_s,
            z_vel_max_up_m_s,
            z_vel_max_dn_m_s,
            acc_hor_max_m_s2,
            acc_up_max_m_s2,
            acc_down_max_m_s2,
            jerk_max_m_s3,
            xy_p,
            z_p,
            xy_vel_p,
            z_vel_p,
            drag_per_s,
            wind: WindSpec {
                mean_m_s: wind_m_s,
                from_deg: wind_from_deg,
                gust_m_s,
                gust_tau_s,
            },
            position_noise_m,
            camera_latency_ticks: latency,
            collision_prevention_m,
        })
    }
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawArena {
    side_m: f64,
    uav_margin_m: f64,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRoads {
    lattice_spacing_m: Option<f64>,
    nodes: Option<Vec<Pair<f64>>>,
    edges: Option<Vec<Pair<usize>>>,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTarget {
    speed_min: f64,
    speed_max: f64,
    hold_ticks: Pair<u32>,
    stop_probability: f64,
    start_node: Option<usize>,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawUav {
    step_m: f64,
    h_min_m: f64,
    h_max_m: f64,
    n_levels: u32,
    start_level: u32,
    hold_action: bool,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "lowercase")]
enum RawFootprint {
    Square,
    Disk,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSensor {
    fov_half_angle_deg: f64,
    footprint: RawFootprint,
    noise_std_m: f64,
    miss_probability: f64,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "lowercase")]
enum RawNotVisible {
    Paper,
    Growing,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawReward {
    collision: f64,
    occlusion: f64,
    visible_distance: f64,
    visible_height: f64,
    not_visible: f64,
    beta: f64,
    not_visible_form: RawNotVisible,
    growth_ticks: f64,
    distance_floor_m: f64,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEpisode {
    t_max: u32,
    on_collision: CollisionMode,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawObstacle {
    center: Pair<f64>,
    radius_m: f64,
    height_m: f64,
    moves_to: Option<Pair<f64>>,
    speed: Option<f64>,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLayout {
    n: usize,
    radius_m: Pair<f64>,
    height_m: Pair<f64>,
    keep_out_m: f64,
    min_gap_m: f64,
    dynamic_fraction: f64,
    dynamic_speed: f64,
    dynamic_track_m: f64,
}

impl RawScenario {
    /// The scenario, or `None` with the first failure in `v`. `probe`:
    /// draw [`LAYOUT_PROBES`] layouts to check a random `[layout]` fits
    /// (off for a family's episodes, whose load probed them).
    fn validate(self, v: &mut Validator<'_>, file: &str, probe: bool) -> Option<Scenario> {
        let side = self.arena.side_m;
        // Everything below is sized by the side: stop at a bad one.
        if !v.range(side, 10.0, 10_000.0, "arena.side_m") {
            return None;
        }
        v.range(self.arena.uav_margin_m, 0.0, side, "arena.uav_margin_m");
        v.check(!self.name.trim().is_empty(), "name", || {
            "must not be empty".into()
        });

        // Roads: a lattice, or explicit nodes and edges, not both.
        let roads = match (
            self.roads.lattice_spacing_m,
            self.roads.nodes,
            self.roads.edges,
        ) {
            (Some(spacing), None, None) => {
                if !v.range(spacing, 1.0, side, "roads.lattice_spacing_m") {
                    return None;
                }
                match RoadGraph::lattice(side, spacing) {
                    Ok(g) => g,
                    Err(e) => {
                        v.check(false, "roads.lattice_spacing_m", || e.to_string());
                        return None;
                    }
                }
            }
            (None, Some(nodes), Some(edges)) => {
                if nodes.len() > crate::roads::MAX_ROAD_NODES {
                    v.check(false, "roads.nodes", || {
                        crate::roads::RoadError::TooManyNodes {
                            n: nodes.len() as f64,
                        }
                        .to_string()
                    });
                    return None;
                }
                let nodes = nodes.iter().map(|p| Vector2::new(p[0], p[1])).collect();
                let edges = edges.iter().map(|e| Edge { a: e[0], b: e[1] }).collect();
                match RoadGraph::new(nodes, edges, side) {
                    Ok(g) => g,
                    Err(e) => {
                        v.check(false, "roads", || e.to_string());
                        return None;
                    }
                }
            }
            _ => {
                v.check(false, "roads", || {
                    "give either `lattice_spacing_m`, or both `nodes` and `edges`".into()
                });
                return None;
            }
        };

        let t = &self.target;
        v.range(t.speed_max, 1e-6, side, "target.speed_max");
        v.range(t.speed_min, 0.0, t.speed_max, "target.speed_min");
        v.check(
            t.hold_ticks[0] >= 1 && t.hold_ticks[0] <= t.hold_ticks[1],
            "target.hold_ticks",
            || {
                format!(
                    "{:?} must be [min, max] with 1 <= min <= max",
                    t.hold_ticks.0
                )
            },
        );
        v.range(t.stop_probability, 0.0, 1.0, "target.stop_probability");
        let shortest = (0..roads.edges().len())
            .map(|e| roads.edge_length(e))
            .fold(f64::INFINITY, f64::min);
        v.check(shortest > t.speed_max, "target.speed_max", || {
            format!(
                "{} is not below the shortest road's length {shortest}",
                t.speed_max
            )
        });
        if let Some(n) = t.start_node {
            v.check(n < roads.nodes().len(), "target.start_node", || {
                format!(
                    "node {n} does not exist (the graph has {})",
                    roads.nodes().len()
                )
            });
        }

        let u = &self.uav;
        v.range(u.step_m, 1e-3, side, "uav.step_m");
        v.range(u.h_min_m, 0.1, 10_000.0, "uav.h_min_m");
        v.range(u.h_max_m, u.h_min_m + 1e-3, 10_000.0, "uav.h_max_m");
        v.check((2..=64).contains(&u.n_levels), "uav.n_levels", || {
            format!("{} is out of range [2, 64]", u.n_levels)
        });
        v.check(u.start_level < u.n_levels, "uav.start_level", || {
            format!("{} is not below n_levels = {}", u.start_level, u.n_levels)
        });

        let s = &self.sensor;
        v.range(s.fov_half_angle_deg, 1.0, 89.0, "sensor.fov_half_angle_deg");
        v.range(s.noise_std_m, 0.0, side, "sensor.noise_std_m");
        v.range(s.miss_probability, 0.0, 1.0, "sensor.miss_probability");

        let r = &self.reward;
        v.range(r.collision, -1e9, 0.0, "reward.collision");
        v.range(r.occlusion, -1e9, 0.0, "reward.occlusion");
        v.range(r.not_visible, -1e9, 0.0, "reward.not_visible");
        v.range(r.visible_distance, 0.0, 1e9, "reward.visible_distance");
        v.range(r.visible_height, 0.0, 1e9, "reward.visible_height");
        v.range(r.beta, 0.0, 1e3, "reward.beta");
        v.range(r.growth_ticks, 1e-3, 1e9, "reward.growth_ticks");
        v.range(r.distance_floor_m, 1e-3, 1e6, "reward.distance_floor_m");

        v.check(
            (1..=1_000_000).contains(&self.episode.t_max),
            "episode.t_max",
            || format!("{} is out of range [1, 1000000]", self.episode.t_max),
        );

        if !v.check(self.obstacles.len() <= MAX_BUILDINGS, "obstacles", || {
            format!(
                "{} buildings, more than a scenario can hold ({MAX_BUILDINGS})",
                self.obstacles.len()
            )
        }) {
            return None;
        }
        let mut obstacles = Vec::with_capacity(self.obstacles.len());
        for (i, o) in self.obstacles.iter().enumerate() {
            let inside = |p: [f64; 2]| (0.0..=side).contains(&p[0]) && (0.0..=side).contains(&p[1]);
            v.check(inside(*o.center), &format!("obstacles[{i}].center"), || {
                format!("{:?} lies outside the arena [0, {side}]^2", o.center.0)
            });
            v.range(
                o.radius_m,
                0.1,
                side / 2.0,
                &format!("obstacles[{i}].radius_m"),
            );
            v.range(
                o.height_m,
                0.1,
                10_000.0,
                &format!("obstacles[{i}].height_m"),
            );
            if let Some(end) = o.moves_to {
                v.check(inside(*end), &format!("obstacles[{i}].moves_to"), || {
                    format!("{:?} lies outside the arena [0, {side}]^2", end.0)
                });
                v.check(o.speed.is_some(), &format!("obstacles[{i}].speed"), || {
                    "a moving obstacle (`moves_to`) needs a speed".into()
                });
            }
            if let Some(sp) = o.speed {
                v.range(
                    sp,
                    0.0,
                    MAX_BUILDING_SPEED,
                    &format!("obstacles[{i}].speed"),
                );
            }
            obstacles.push(Obstacle {
                base: Cylinder::new(o.center[0], o.center[1], o.radius_m, o.height_m),
                moves_to: o.moves_to.map(|p| Vector2::new(p[0], p[1])),
                speed: o.speed.unwrap_or(0.0),
            });
        }

        let layout = self.layout.map(|l| {
            v.check(self.obstacles.is_empty(), "layout", || {
                "give either a fixed `obstacles` list or a random `layout`, not both".into()
            });
            v.check(l.n <= MAX_BUILDINGS, "layout.n", || {
                format!("{} is out of range [0, {MAX_BUILDINGS}]", l.n)
            });
            let ordered = |r: [f64; 2], hi: f64| r[0] > 0.0 && r[0] <= r[1] && r[1] <= hi;
            v.check(ordered(*l.radius_m, side / 2.0), "layout.radius_m", || {
                format!(
                    "{:?} must be [min, max] with 0 < min <= max <= {}",
                    l.radius_m.0,
                    side / 2.0
                )
            });
            v.check(ordered(*l.height_m, 10_000.0), "layout.height_m", || {
                format!(
                    "{:?} must be [min, max] with 0 < min <= max <= 10000",
                    l.height_m.0
                )
            });
            v.range(l.keep_out_m, 0.0, side, "layout.keep_out_m");
            v.range(l.min_gap_m, 0.0, side, "layout.min_gap_m");
            v.range(l.dynamic_fraction, 0.0, 1.0, "layout.dynamic_fraction");
            v.range(
                l.dynamic_speed,
                0.0,
                MAX_BUILDING_SPEED,
                "layout.dynamic_speed",
            );
            v.range(l.dynamic_track_m, 0.0, side, "layout.dynamic_track_m");
            LayoutSpec {
                n: l.n,
                radius_m: (l.radius_m[0], l.radius_m[1]),
                height_m: (l.height_m[0], l.height_m[1]),
                keep_out_m: l.keep_out_m,
                min_gap_m: l.min_gap_m,
                dynamic_fraction: l.dynamic_fraction,
                dynamic_speed: l.dynamic_speed,
                dynamic_track_m: l.dynamic_track_m,
            }
        });
        if v.error.is_some() {
            return None;
        }
        if let Some(spec) = layout.as_ref().filter(|_| probe) {
            let most = crate::obstacles::packing_bound(spec, side);
            v.check(spec.n <= most, "layout.n", || {
                format!(
                    "{} buildings of radius at least {} m, {} m apart, cannot stand in a {side} m \
                     arena: at most {most} fit (disk packing bound)",
                    spec.n, spec.radius_m.0, spec.min_gap_m
                )
            });
            let mut placed = Vec::with_capacity(spec.n);
            for seed in 0..LAYOUT_PROBES {
                if v.error.is_some() {
                    return None;
                }
                let (_, drawn) = crate::layout::draw_layout_within(
                    spec,
                    side,
                    &roads,
                    seed,
                    &mut placed,
                    LAYOUT_PROBE_ATTEMPTS,
                );
                if let Err(e) = drawn {
                    v.check(false, "layout.n", || {
                        format!(
                            "{} buildings do not fit reliably: the episode with seed {seed} {e} \
                             (a quarter of the {LAYOUT_ATTEMPTS} an episode may spend; `n`, \
                             `radius_m`, `min_gap_m`, `keep_out_m` and `dynamic_track_m` \
                             together ask for more room than the arena has)",
                            spec.n
                        )
                    });
                }
            }
            if v.error.is_some() {
                return None;
            }
        }

        let dynamics = self
            .dynamics
            .as_ref()
            .map_or(Dynamics::Discrete, |d| d.validate(v, side));
        if v.error.is_some() {
            return None;
        }
        let uav = UavSpec {
            step_m: u.step_m,
            h_min_m: u.h_min_m,
            h_max_m: u.h_max_m,
            n_levels: u.n_levels,
            hold_enabled: u.hold_action,
            margin_m: self.arena.uav_margin_m,
        };
        // An episode starts with the target at a junction and the UAV above it
        // at the start level; keep only junctions where that is clear of every
        // building over the whole track of moving ones (checked at tick 0).
        let start_alt = uav.altitude_m(u.start_level);
        let start_nodes: Vec<usize> = (0..roads.nodes().len())
            .filter(|&n| {
                let p = roads.nodes()[n];
                obstacles.iter().all(|o| {
                    !o.at(0)
                        .contains(&nalgebra::Vector3::new(p.x, p.y, start_alt))
                })
            })
            .filter(|&n| t.start_node.is_none_or(|s| s == n))
            .collect();
        v.check(!start_nodes.is_empty(), "target.start_node", || {
            "no junction is clear of buildings at the UAV's start altitude".into()
        });
        if v.error.is_some() {
            return None;
        }

        Some(Scenario {
            name: self.name,
            description: self.description,
            source: file.to_string(),
            side_m: side,
            roads,
            target: TargetSpec {
                speed_min: t.speed_min,
                speed_max: t.speed_max,
                hold_min_ticks: t.hold_ticks[0],
                hold_max_ticks: t.hold_ticks[1],
                stop_probability: t.stop_probability,
                start_node: t.start_node,
            },
            uav,
            dynamics,
            start_level: u.start_level,
            fov: Fov {
                half_angle_rad: s.fov_half_angle_deg.to_radians(),
                shape: match s.footprint {
                    RawFootprint::Square => FootprintShape::Square,
                    RawFootprint::Disk => FootprintShape::Disk,
                },
            },
            sensor: SensorSpec {
                noise_std_m: s.noise_std_m,
                miss_probability: s.miss_probability,
            },
            reward: RewardSpec {
                collision: r.collision,
                occlusion: r.occlusion,
                visible_distance: r.visible_distance,
                visible_height: r.visible_height,
                not_visible: r.not_visible,
                beta: r.beta,
                not_visible_form: match r.not_visible_form {
                    RawNotVisible::Paper => NotVisibleForm::Paper,
                    RawNotVisible::Growing => NotVisibleForm::Growing,
                },
                growth_ticks: r.growth_ticks,
                distance_floor_m: r.distance_floor_m,
            },
            t_max: self.episode.t_max,
            on_collision: self.episode.on_collision,
            obstacles,
            layout,
            start_nodes,
            family: None,
            drawn: Vec::new(),
            vehicle: None,
        })
    }
}
