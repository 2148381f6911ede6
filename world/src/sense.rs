//! What a real vehicle knows at a tick. Policies see only this, never the truth.

use nalgebra::Vector3;

use crate::fov::Fov;
use crate::geometry::Cylinder;
use crate::prism::Prisms;
use crate::roads::RoadGraph;
use crate::uav::UavSpec;

/// The vehicle's view of the world at one tick, returned by [`crate::World::sense`].
#[derive(Clone, Debug)]
pub struct Sensed<'a> {
    /// Ticks since the episode began (0 before the first step).
    pub tick: u32,
    /// Episode length `t_max`, ticks.
    pub t_max: u32,
    /// Own position in the world frame (x east, y north, z altitude), metres.
    pub uav: Vector3<f64>,
    /// Own height level.
    pub level: u32,
    /// The target detection, `target - uav` in the world frame, metres; `None`
    /// unless the target is visible and the detector did not miss. May carry
    /// the scenario's detection noise.
    pub target_from_uav: Option<Vector3<f64>>,
    /// The obstacle map: every cylindrical building at its current position.
    pub obstacles: &'a [Cylinder],
    /// The buildings over polygons, from the map (they stand still).
    pub prisms: &'a Prisms,
    /// Side of the square arena, metres; the arena is `[0, side] x [0, side]`.
    pub side_m: f64,
    /// The UAV's motion rules.
    pub uav_spec: &'a UavSpec,
    /// The camera.
    pub fov: &'a Fov,
    /// The road map: the roads the target drives on, which a real UAV has
    /// from its map data (OpenStreetMap); never where the target is.
    pub roads: &'a RoadGraph,
}
