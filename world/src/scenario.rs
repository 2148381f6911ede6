//! Scenarios: every setting of an arena, read from a TOML file and validated.
//!
//! Each field is documented once, in `docs/scenarios.md`. Parsing goes through
//! `Raw*` structs that mirror the file (unknown fields refused), then
//! [`Scenario::from_toml`] checks every value and builds the world's types.
//!
//! This file holds what a user of a scenario sees: [`Scenario`] and its
//! parts, [`ScenarioError`], the limits a file must keep within, and
//! [`Scenario::load`]. The rest lives beside it:
//!
//! - `scenario/raw.rs`: the TOML form, section by section (`RawScenario`);
//! - `scenario/dynamics.rs`: the optional `[dynamics]` table, its form and
//!   its checks;
//! - `scenario/validate.rs`: the checks every value passes, and the
//!   conversion of a checked file into a [`Scenario`];
//! - `scenario/derived.rs`: the road graph and the start junctions, which
//!   the checks derive once per distinct input (a family's load checks
//!   thousands of instantiations that share a handful of them);
//! - `scenario/builtin.rs`: the shipped scenarios, compiled in ([`BUILTIN`]);
//! - `scenario/family.rs`: families, whose ranges every episode draws from.

use base::input_file::{self, InputFileError};
use serde::Deserialize;

use crate::dynamics::Dynamics;
use crate::fov::Fov;
use crate::obstacles::{LayoutSpec, Obstacle};
use crate::prism::Prisms;
use crate::reward::RewardSpec;
use crate::roads::RoadGraph;
use crate::target::TargetSpec;
use crate::uav::UavSpec;

mod builtin;
mod derived;
mod dynamics;
mod family;
mod raw;
mod validate;
mod windows;
pub use builtin::BUILTIN;
pub use family::{Family, FamilyField, MAX_VEHICLES};
pub use windows::{CityWindows, MIN_WINDOW_ROADS, WINDOW_ATTEMPTS, WINDOW_PROBES};

use raw::RawScenario;
use validate::Validator;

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
    /// The rendered camera's frame size and traffic (`[camera]`).
    pub camera: crate::camera::CameraSpec,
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
    /// Buildings over polygons (`[[polygons]]`), which stand still: a real
    /// city's footprints. Shared, since every episode's world holds them.
    pub prisms: std::sync::Arc<Prisms>,
    /// Junctions where an episode may start (the UAV above them clear of every building).
    pub start_nodes: Vec<usize>,
    /// The family this scenario belongs to (a `[family]` table): every
    /// episode flies its own draw of it ([`Family::episode`]).
    pub family: Option<std::sync::Arc<Family>>,
    /// The map whose windows every episode flies (a `[city]` table): each
    /// episode flies its own ([`CityWindows::episode`]).
    pub windows: Option<std::sync::Arc<CityWindows>>,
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

/// The error of file `file` at `field`: the one spelling the family and
/// city loaders share.
fn error(file: &str, field: &str, reason: String) -> ScenarioError {
    ScenarioError {
        file: file.to_string(),
        field: field.to_string(),
        reason,
    }
}

/// Largest scenario file read, bytes: the shipped ones are under 4 KiB, and
/// an explicit road graph of [`crate::roads::MAX_ROAD_NODES`] junctions
/// fits well inside.
pub const MAX_SCENARIO_BYTES: u64 = 1 << 20;

/// Most buildings a scenario can hold, fixed (`[[obstacles]]`) or drawn
/// (`layout.n`). Every tick tests each of them against the UAV and the line
/// of sight, so this bounds a tick's cost.
pub const MAX_BUILDINGS: usize = 64;

/// Most buildings over polygons a scenario can hold (`[[polygons]]`): a
/// grid finds the few near the vehicle, so a tick's cost grows with those,
/// not with this.
pub const MAX_PRISMS: usize = 8192;

/// Fastest a building may move, metres per tick: a quarter of the paper's
/// 2 m move, so a UAV can always outrun one, and the bound the runtime's
/// shield predicts within (`runtime::motion::MAX_OBSTACLE_SPEED_M`, the same
/// number). Faster "buildings" are vehicles, which this world does not model.
pub const MAX_BUILDING_SPEED: f64 = 0.5;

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
            if table.contains_key("city") {
                return windows::load(table, file);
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

    /// The scenario episode `seed` flies when it is not this one: a
    /// family's draw or a city window (`None` otherwise).
    pub fn drawn_episode(&self, seed: u64) -> Option<Scenario> {
        if let Some(family) = &self.family {
            return Some(family.episode(seed));
        }
        self.windows.as_ref().map(|w| w.episode(seed))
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
        if let Some(w) = &self.windows {
            return w.window_m;
        }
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
