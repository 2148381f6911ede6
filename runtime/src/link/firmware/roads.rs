//! The road map flashed beside the blob, and the belief of where the target
//! is on it ([`crate::belief`]), which the lost-target sweep searches.
//!
//! The map's bytes stay in flash. [`FlashedRoads::flash`] checks them at boot
//! for everything but where the junctions lie (the fence says where the
//! arena is); each completed fence download checks them again against its
//! arena ([`FlashedRoads::on_fence`]), and a map of another area is refused
//! there, so the firmware never flies a belief on roads it is not over.
//! Each tick the belief is updated with what the camera saw or did not see,
//! and gives the sweep its goal (and a v2 blob its belief features) before
//! the agent decides, exactly as the host's `eval --belief-sweep`
//! does (`perception::BlobPolicy`), from the same settings
//! ([`BeliefConfig::for_envelope`]) and seed.

use crate::belief::{Belief, BeliefConfig};
use crate::observation::BeliefSummary;
use crate::perception::{Arena, Perception};
use crate::roadmap::{RoadMap, RoadMapError};

/// How far outside the fence's arena a junction may lie, metres: the fence
/// comes as `f32` local coordinates or as 1e-7° latitudes and longitudes
/// (about 1 cm), the map's junctions on the fence's 0.1 mm grid, and a
/// junction on the arena's edge must not be refused for their rounding.
pub const ROAD_MAP_SLACK_M: f32 = 1.0;

/// The flashed road map, if any, and the belief on it. The belief's
/// storage is the firmware's from boot and is spread in place at each
/// flight: two beliefs at once would not fit a small flight controller's
/// stack.
#[derive(Clone, Debug)]
pub(super) struct FlashedRoads<'a> {
    /// Checked at boot for everything but the arena.
    map: Option<RoadMap<'a>>,
    /// Whether the last completed fence's arena holds every junction of
    /// the flashed map (never without one).
    placed: bool,
    belief: Belief,
}

impl<'a> FlashedRoads<'a> {
    /// No map yet, and the storage of a belief set up by `cfg`.
    pub(super) fn unflashed(cfg: BeliefConfig) -> FlashedRoads<'a> {
        FlashedRoads {
            map: None,
            placed: false,
            belief: Belief::unplaced(cfg),
        }
    }

    /// Flies with the map in `bytes`, checked for everything but the arena
    /// (magic, version, CRC, capacity, every road between two junctions of
    /// the map, the incidence lists).
    pub(super) fn flash(&mut self, bytes: &'a [u8]) -> Result<(), RoadMapError> {
        let anywhere = Arena {
            min_m: [f32::MIN; 2],
            max_m: [f32::MAX; 2],
        };
        self.map = Some(RoadMap::load(bytes, &anywhere)?);
        self.placed = false;
        Ok(())
    }

    /// A fence download completed: the map checked against its arena
    /// (within [`ROAD_MAP_SLACK_M`]; an unbounded fence bounds nothing)
    /// and, for a new flight or the first placing, the belief spread over
    /// it afresh (then `Ok(true)`). The error is the first junction
    /// outside.
    pub(super) fn on_fence(
        &mut self,
        arena: Arena,
        bounded: bool,
        new_flight: bool,
    ) -> Result<bool, u16> {
        let Some(map) = self.map else {
            return Ok(false);
        };
        let around = Arena {
            min_m: arena.min_m.map(|v| v - ROAD_MAP_SLACK_M),
            max_m: arena.max_m.map(|v| v + ROAD_MAP_SLACK_M),
        };
        let stray = bounded.then(|| map.first_node_outside(&around)).flatten();
        let was_placed = self.placed;
        self.placed = stray.is_none();
        if let Some(node) = stray {
            // MAX_MAP_NODES fits a u16 (limits.rs checks it).
            return Err(node as u16);
        }
        let spread = new_flight || !was_placed;
        if spread {
            self.belief.reset(&map);
        }
        Ok(spread)
    }

    /// Whether a road map is flashed.
    pub(super) fn flashed(&self) -> bool {
        self.map.is_some()
    }

    /// The flashed map, once a fence has placed it.
    pub(super) fn placed_map(&self) -> Option<RoadMap<'a>> {
        self.map.filter(|_| self.placed)
    }

    /// The belief updated with `p`, and what it says this tick: with
    /// `summary`, all that contract v2 encodes ([`Belief::summary`]), else
    /// only the search goal ([`Belief::search_goal`], which a v1 blob's
    /// sweep flies to). `None` without a map placed by a fence.
    pub(super) fn update(&mut self, p: &Perception, summary: bool) -> Option<BeliefSummary> {
        let map = self.map.filter(|_| self.placed)?;
        self.belief.update(&map, p);
        Some(if summary {
            self.belief.summary(&map, p)
        } else {
            BeliefSummary {
                goal_m: self.belief.search_goal(&map, p),
                ..BeliefSummary::default()
            }
        })
    }

    /// The belief, once a fence has placed a flashed map.
    pub(super) fn belief(&self) -> Option<&Belief> {
        self.placed.then_some(&self.belief)
    }
}

#[cfg(all(test, feature = "std"))]
mod tests {
    use mavlink::dialects::common::{MavAutopilot, MavCmd, MavFrame};

    use crate::fence_grid::fence_from_m;
    use crate::link::firmware::harness::Harness;
    use crate::link::firmware::{FirmwareConfig, Phase, SetupFailure};
    use crate::roadmap::{lattice_map, RoadMapError};

    /// A firmware with the road map `map` (leaked for the test), set up to
    /// its fence download, which brings the square arena `[0, side_m]`.
    fn fenced(map: Vec<u8>, side_m: f64) -> Harness {
        let mut b = Harness::new(FirmwareConfig::default());
        b.fw.set_road_map(Box::leak(map.into_boxed_slice()))
            .unwrap();
        assert!(
            b.fw.belief().is_none(),
            "no belief before a fence places the map"
        );
        b.heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, 0, false);
        b.poll(FirmwareConfig::default().params_timeout_ms);
        assert_eq!(b.fw.phase(), Phase::Fence);
        b.fence_count(4);
        let vertex = MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION;
        let corners = [[0.0, 0.0], [side_m, 0.0], [side_m, side_m], [0.0, side_m]];
        for (seq, [east, north]) in corners.into_iter().enumerate() {
            // Local NED: x north, y east.
            let (x, y) = (fence_from_m(north), fence_from_m(east));
            b.fence_item(
                seq as u16,
                MavFrame::MAV_FRAME_LOCAL_NED,
                vertex,
                x,
                y,
                0.0,
                0.0,
            );
        }
        b
    }

    /// A map inside the fenced arena (its edge junctions on the arena's
    /// edge) is placed and a belief is spread over it; the flight goes on.
    #[test]
    fn a_road_map_inside_the_fence_gets_a_belief_and_the_flight_goes_on() {
        let b = fenced(lattice_map(100.0, 5), 100.0);
        assert_eq!(b.fw.phase(), Phase::Arm);
        let belief =
            b.fw.belief()
                .expect("a belief once the fence placed the map");
        assert_eq!(belief.particles().len(), crate::limits::MAX_PARTICLES);
    }

    /// A map of another area: its first junction outside the fence is
    /// named, and the firmware never arms.
    #[test]
    fn a_road_map_outside_the_fence_fails_the_set_up_naming_the_junction() {
        // Junctions every 25 m; the first beyond 50 m (plus the slack) is
        // the fourth of the first row.
        let b = fenced(lattice_map(100.0, 5), 50.0);
        let why = SetupFailure::RoadMapOutsideFence { node: 3 };
        assert_eq!(b.fw.phase(), Phase::Failed(why));
        let text = why.to_string();
        assert!(
            text.contains("nodes[3]") && text.contains("another area"),
            "{text}"
        );
    }

    /// A map whose bytes are broken is refused at boot with the loader's
    /// error, before anything flies.
    #[test]
    fn a_corrupt_road_map_is_refused_at_boot() {
        let mut map = lattice_map(100.0, 5);
        let k = map.len() / 2;
        map[k] ^= 0x01;
        let mut b = Harness::new(FirmwareConfig::default());
        let e =
            b.fw.set_road_map(Box::leak(map.into_boxed_slice()))
                .unwrap_err();
        assert!(matches!(e, RoadMapError::BadCrc { .. }), "{e:?}");
    }
}
