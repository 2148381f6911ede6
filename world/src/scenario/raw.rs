//! The TOML form of a scenario file: one `Raw*` struct per section, each
//! field as the file spells it and unknown fields refused. Nothing here is
//! checked; `validate.rs` checks every value and builds the [`Scenario`]
//! (`[dynamics]`, the one optional table with defaults of its own, has its
//! form and checks in `dynamics.rs`).
//!
//! [`Scenario`]: super::Scenario

use serde::Deserialize;

use super::dynamics::RawDynamics;
use super::CollisionMode;

/// A TOML array of exactly two elements. serde's own `[T; 2]` reads the
/// first two and drops the rest (`hold_ticks = [3, 8, 9]` would load as
/// `[3, 8]`); this refuses any other length, and toml's error names the line.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Pair<T>(pub(super) [T; 2]);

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
pub(super) struct RawScenario {
    pub(super) name: String,
    pub(super) description: String,
    pub(super) arena: RawArena,
    pub(super) roads: RawRoads,
    pub(super) target: RawTarget,
    pub(super) uav: RawUav,
    pub(super) sensor: RawSensor,
    pub(super) reward: RawReward,
    pub(super) episode: RawEpisode,
    #[serde(default)]
    pub(super) obstacles: Vec<RawObstacle>,
    #[serde(default)]
    pub(super) polygons: Vec<RawPolygon>,
    pub(super) layout: Option<RawLayout>,
    pub(super) dynamics: Option<RawDynamics>,
    pub(super) camera: Option<RawCameraSection>,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawArena {
    pub(super) side_m: f64,
    pub(super) uav_margin_m: f64,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawRoads {
    pub(super) lattice_spacing_m: Option<f64>,
    pub(super) nodes: Option<Vec<Pair<f64>>>,
    pub(super) edges: Option<Vec<Pair<usize>>>,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawTarget {
    pub(super) speed_min: f64,
    pub(super) speed_max: f64,
    pub(super) hold_ticks: Pair<u32>,
    pub(super) stop_probability: f64,
    pub(super) start_node: Option<usize>,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawUav {
    pub(super) step_m: f64,
    pub(super) h_min_m: f64,
    pub(super) h_max_m: f64,
    pub(super) n_levels: u32,
    pub(super) start_level: u32,
    pub(super) hold_action: bool,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "lowercase")]
pub(super) enum RawFootprint {
    Square,
    Disk,
}

/// `[camera]`: the rendered camera (`world::camera`).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawCameraSection {
    pub(super) pixels: Option<u32>,
    pub(super) traffic: Option<u32>,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSensor {
    pub(super) fov_half_angle_deg: f64,
    pub(super) footprint: RawFootprint,
    pub(super) noise_std_m: f64,
    pub(super) miss_probability: f64,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "lowercase")]
pub(super) enum RawNotVisible {
    Paper,
    Growing,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawReward {
    pub(super) collision: f64,
    pub(super) occlusion: f64,
    pub(super) visible_distance: f64,
    pub(super) visible_height: f64,
    pub(super) not_visible: f64,
    pub(super) beta: f64,
    pub(super) not_visible_form: RawNotVisible,
    pub(super) growth_ticks: f64,
    pub(super) distance_floor_m: f64,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawEpisode {
    pub(super) t_max: u32,
    pub(super) on_collision: CollisionMode,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawObstacle {
    pub(super) center: Pair<f64>,
    pub(super) radius_m: f64,
    pub(super) height_m: f64,
    pub(super) moves_to: Option<Pair<f64>>,
    pub(super) speed: Option<f64>,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawPolygon {
    pub(super) outline: Vec<Pair<f64>>,
    pub(super) height_m: f64,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawLayout {
    pub(super) n: usize,
    pub(super) radius_m: Pair<f64>,
    pub(super) height_m: Pair<f64>,
    pub(super) keep_out_m: f64,
    pub(super) min_gap_m: f64,
    pub(super) dynamic_fraction: f64,
    pub(super) dynamic_speed: f64,
    pub(super) dynamic_track_m: f64,
}
