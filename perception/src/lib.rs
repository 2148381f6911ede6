//! The simulator's [`Sensed`] as the runtime's [`Perception`]: the one place
//! where world types (f64, nalgebra) become flight types (f32, fixed buffers).
//!
//! The trainer, `tfdqn eval`, the SITL bridge and the Python package all convert through
//! [`perceive`], so the network sees the same numbers in each. Obstacle
//! centres are rounded to the fence's 0.1 mm grid
//! (`runtime::fence_grid::quantize_m`), the grid the SITL fence carries
//! them on, so `tfdqn eval` and `tfdqn sitl run` feed the runtime the same
//! bits on every layout; multiples of 0.5 m, as in every fixed layout we
//! ship, pass through unchanged.
//!
//! [`blob_policy::BlobPolicy`] flies a `.tfdqn` blob in the world through
//! [`perceive`] and the runtime's integer path: it lives here, beside the
//! conversion it uses, so that `tfdqn eval` and the SITL parity tests fly
//! blobs without the trainer (and candle).

pub mod blob_policy;
pub mod camera_sensor;
pub mod episode_belief;
pub mod planner;

pub use blob_policy::{BlobPolicy, Search};
pub use camera_sensor::CameraSensor;
pub use episode_belief::EpisodeBelief;
pub use planner::{BeliefPlanner, PlannerConfig};

use runtime::fence_grid::quantize_m;
use runtime::format::Footprint;
use runtime::{keep_nearest, Arena, Obstacle, Perception, VehicleSpec, MAX_OBSTACLES};
use world::fov::{FootprintShape, Fov};
use world::geometry::Cylinder;
use world::roads::RoadGraph;
use world::uav::UavSpec;
use world::{Scenario, Sensed};

/// The vehicle's rules from the scenario's UAV and camera.
pub fn vehicle_spec(s: &Sensed<'_>) -> VehicleSpec {
    spec_of(s.uav_spec, s.fov)
}

/// The vehicle's rules of a scenario that flies one vehicle (a family's
/// `Scenario::vehicle_scenarios` each), as [`vehicle_spec`] gives them in
/// flight: what a blob's envelope is checked against.
pub fn scenario_vehicle_spec(scenario: &Scenario) -> VehicleSpec {
    spec_of(&scenario.uav, &scenario.fov)
}

/// The footprint shape a scenario's camera has, as a blob's envelope
/// stores it: the one conversion the export and the envelope check share.
pub fn scenario_footprint(scenario: &Scenario) -> Footprint {
    match scenario.fov.shape() {
        FootprintShape::Square => Footprint::Square,
        FootprintShape::Disk => Footprint::Disk,
    }
}

fn spec_of(uav: &UavSpec, fov: &Fov) -> VehicleSpec {
    VehicleSpec {
        step_m: uav.step_m as f32,
        h_min_m: uav.h_min_m as f32,
        h_max_m: uav.h_max_m as f32,
        n_levels: u16::try_from(uav.n_levels).unwrap_or(u16::MAX),
        fov_half_angle_rad: fov.half_angle_rad() as f32,
        margin_m: uav.margin_m as f32,
        hold_enabled: uav.hold_enabled,
    }
}

/// A world building as the runtime knows it: the centre on the fence's
/// 0.1 mm grid, everything in `f32`. The shield's wall margin
/// (`runtime::shield::WALL_CLEARANCE_M`) is what makes this copy safe to
/// judge collisions with.
pub fn obstacle_of(c: &Cylinder) -> Obstacle {
    Obstacle::new(
        quantize_m(c.center.x),
        quantize_m(c.center.y),
        c.radius_m as f32,
        c.height_m as f32,
    )
}

/// A road graph (a scenario's, `Scenario::roads`, or an episode's,
/// `Sensed::roads`) as the vehicle's road map (`runtime::roadmap`, in its
/// file form): junctions on the fence's 0.1 mm grid as the buildings are,
/// so eval and SITL give the runtime the same bits. Load it with
/// `RoadMap::load`, which refuses a graph over the runtime's capacity.
pub fn road_map_of(roads: &RoadGraph) -> Vec<u8> {
    let nodes: Vec<[f32; 2]> = roads
        .nodes()
        .iter()
        .map(|p| [quantize_m(p.x), quantize_m(p.y)])
        .collect();
    // The world holds at most 10,000 junctions, so every index fits a u16.
    let index = |n: usize| u16::try_from(n).unwrap_or(u16::MAX);
    let edges: Vec<[u16; 2]> = roads
        .edges()
        .iter()
        .map(|e| [index(e.a), index(e.b)])
        .collect();
    runtime::roadmap::write_road_map(&nodes, &edges)
}

/// Why a scenario's roads cannot be flashed as one road map
/// ([`flashed_road_map`]).
#[derive(Clone, Debug, PartialEq)]
pub enum FlashedMapError {
    /// No episodes to fly.
    NoEpisodes,
    /// Episode `episode` drives other roads than the first (a family that
    /// draws its roads): a flight controller holds the map of one area.
    RoadsVary {
        /// The episode, counted from 0.
        episode: usize,
    },
    /// The runtime refuses the map of episode `episode`.
    Refused {
        /// The episode, counted from 0.
        episode: usize,
        /// Why.
        error: runtime::roadmap::RoadMapError,
    },
}

impl std::fmt::Display for FlashedMapError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FlashedMapError::NoEpisodes => write!(f, "no episodes, so no road map to flash"),
            FlashedMapError::RoadsVary { episode } => write!(
                f,
                "episode {episode} drives other roads than episode 0 (the scenario draws its \
                 roads per episode), and a flight controller holds the road map of one area: \
                 fly a scenario whose roads are fixed"
            ),
            FlashedMapError::Refused { episode, error } => {
                write!(f, "the road map of episode {episode} is refused: {error}")
            }
        }
    }
}

impl std::error::Error for FlashedMapError {}

/// The one road map that every episode of `scenario` with `seeds` (as
/// `world::eval::eval_episode_seed` derives them) flies over, in file form:
/// what a vehicle flashes beside its blob for `tfdqn sitl --belief-sweep`.
/// Checked as the runtime checks it, against each episode's arena.
pub fn flashed_road_map(scenario: &Scenario, seeds: &[u64]) -> Result<Vec<u8>, FlashedMapError> {
    let mut first: Option<Vec<u8>> = None;
    for (episode, &seed) in seeds.iter().enumerate() {
        let flown = match scenario.drawn_episode(seed) {
            Some(drawn) => std::borrow::Cow::Owned(drawn),
            // Every episode of a scenario without a family is this one.
            None if episode > 0 => break,
            None => std::borrow::Cow::Borrowed(scenario),
        };
        let bytes = road_map_of(&flown.roads);
        if let Some(first) = &first {
            if *first != bytes {
                return Err(FlashedMapError::RoadsVary { episode });
            }
        }
        runtime::roadmap::RoadMap::load(&bytes, &Arena::square(flown.side_m as f32))
            .map_err(|error| FlashedMapError::Refused { episode, error })?;
        first.get_or_insert(bytes);
    }
    first.ok_or(FlashedMapError::NoEpisodes)
}

/// The runtime's perception of what the world says the vehicle senses.
///
/// A perception holds at most [`MAX_OBSTACLES`] obstacles. When the world has
/// more, the nearest ones are kept (`runtime::keep_nearest`, by horizontal
/// clearance from the vehicle, ties to the lower index), as the firmware
/// keeps them of its fence: they are the ones the encoder describes and
/// the shield can hit, and the choice is deterministic.
pub fn perceive(s: &Sensed<'_>) -> Perception {
    let uav_m = [s.uav.x as f32, s.uav.y as f32, s.uav.z as f32];
    let mut p = Perception::new(
        s.tick,
        uav_m,
        Arena::square(s.side_m as f32),
        vehicle_spec(s),
    );
    p.target_from_uav_m = s
        .target_from_uav
        .map(|v| [v.x as f32, v.y as f32, v.z as f32]);
    // A building over a polygon is seen as its enclosing cylinder (after
    // the cylinders, in the scenario's order), which the firmware builds
    // alike from the fence's polygon: observation contract v1 and the
    // shield know only cylinders. Conservative: clear of the cylinder is
    // clear of the building.
    let known = s.obstacles.iter().chain(s.prisms.enclosing());
    if s.obstacles.len() + s.prisms.len() <= MAX_OBSTACLES {
        for c in known {
            // Cannot fail: there are at most MAX_OBSTACLES.
            let _ = p.push_obstacle(obstacle_of(c));
        }
    } else {
        let all: Vec<Obstacle> = known.map(obstacle_of).collect();
        p.obstacles = keep_nearest(&all, [uav_m[0], uav_m[1]]);
    }
    p
}

#[cfg(test)]
mod tests {
    use super::*;

    use world::{Scenario, World};

    #[test]
    fn converts_and_keeps_the_nearest_obstacles() {
        let mut w = World::new(Scenario::load("paper-n3").unwrap());
        w.reset(3);
        let sensed = w.sense();
        let p = perceive(&sensed);
        assert_eq!(p.tick, sensed.tick);
        assert_eq!(
            p.uav_m,
            [
                sensed.uav.x as f32,
                sensed.uav.y as f32,
                sensed.uav.z as f32
            ]
        );
        assert_eq!(
            p.target_from_uav_m.is_some(),
            sensed.target_from_uav.is_some()
        );
        assert_eq!(p.arena, Arena::square(sensed.side_m as f32));
        assert_eq!(u32::from(p.vehicle.n_levels), sensed.uav_spec.n_levels);
        assert_eq!(p.obstacles.len(), sensed.obstacles.len());

        // Obstacle i stands 10 + i metres east of the vehicle, listed
        // farthest first; the farthest four are dropped.
        let (ux, uy) = (sensed.uav.x, sensed.uav.y);
        let many: Vec<Cylinder> = (0..MAX_OBSTACLES + 4)
            .rev()
            .map(|i| Cylinder::new(ux + 10.0 + i as f64, uy, 1.0, 20.0))
            .collect();
        let p = perceive(&Sensed {
            obstacles: &many,
            ..sensed
        });
        assert_eq!(p.obstacles.len(), MAX_OBSTACLES);
        let farthest = p
            .obstacles
            .iter()
            .map(|o| o.center_m[0])
            .fold(f32::MIN, f32::max);
        assert_eq!(farthest, (ux + 10.0 + (MAX_OBSTACLES - 1) as f64) as f32);
    }

    /// The world keeps outlines on the fence's grid, and the firmware's
    /// cylinder for a fence polygon is the one `perceive` gives: every
    /// building of a real city, bit for bit.
    #[test]
    fn a_fence_polygon_is_seen_as_the_world_sees_it() {
        use runtime::fence_grid::{fence_from_m, FENCE_UNITS_PER_M};
        assert_eq!(world::prism::OUTLINE_UNITS_PER_M, FENCE_UNITS_PER_M);
        let scenario = Scenario::load("helsinki-south").unwrap();
        assert!(scenario.prisms.len() > MAX_OBSTACLES);
        for (prism, cylinder) in scenario
            .prisms
            .as_slice()
            .iter()
            .zip(scenario.prisms.enclosing())
        {
            // The vertices as a local-frame fence carries them, and back.
            let units: Vec<[i32; 2]> = prism
                .outline()
                .iter()
                .map(|v| [fence_from_m(v.x), fence_from_m(v.y)])
                .collect();
            let back = units
                .iter()
                .map(|u| u.map(|u| f64::from(u) / FENCE_UNITS_PER_M));
            for (v, b) in prism.outline().iter().zip(back.clone()) {
                assert_eq!([v.x, v.y], b);
            }
            let fenced = Obstacle::enclosing(back, prism.height_m() as f32).unwrap();
            assert_eq!(fenced, obstacle_of(cylinder));
        }
    }
}
