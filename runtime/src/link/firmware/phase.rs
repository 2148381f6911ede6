//! Where the firmware is in a flight ([`Phase`]), and why it stopped when
//! it gave up ([`SetupFailure`], naming the [`SetupStep`] that timed out).
//!
//! Only the state machine in [`super`] moves from one phase to the next;
//! the services it runs report events, never phases.

/// A set-up step that can time out.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum SetupStep {
    /// Downloading the fence.
    Fence,
    /// Switching to ArduPilot's GUIDED mode.
    Mode,
    /// Arming.
    Arm,
    /// Taking off.
    Takeoff,
    /// Streaming setpoints and switching to offboard.
    Offboard,
}

/// Why the firmware gave up before flying ([`Phase::Failed`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum SetupFailure {
    /// HEARTBEAT.autopilot is neither PX4 (12) nor ArduPilot (3).
    UnsupportedAutopilot {
        /// The MAV_AUTOPILOT value.
        autopilot: u8,
    },
    /// A set-up step took longer than `setup_timeout_ms`.
    Timeout {
        /// Which one.
        step: SetupStep,
    },
    /// The fence has more items than the firmware holds.
    FenceTooLarge {
        /// Items in MISSION_COUNT.
        count: u16,
        /// [`MAX_FENCE_ITEMS`](crate::limits::MAX_FENCE_ITEMS).
        max: u16,
    },
    /// A fence item in a frame the firmware cannot place (not local NED,
    /// not global).
    FenceFrame {
        /// The item.
        seq: u16,
        /// Its MAV_FRAME.
        frame: u8,
    },
    /// A fence item whose values cannot be a fence (a non-finite or
    /// negative radius, a circle wider than 10 km, `MAX_FENCE_RADIUS_M`).
    FenceItem {
        /// The item.
        seq: u16,
    },
    /// An exclusion polygon that cannot be one: a vertex count (`param1`)
    /// other than a whole 3 to
    /// [`MAX_FENCE_POLYGON_VERTICES`](crate::limits::MAX_FENCE_POLYGON_VERTICES)
    /// or not the polygon's, a height not the polygon's or not finite, or
    /// another item (or the fence's end) before its last vertex.
    FencePolygon {
        /// The item.
        seq: u16,
    },
    /// More buildings than the map holds.
    FenceBuildings {
        /// [`MAX_FENCE_OBSTACLES`](crate::limits::MAX_FENCE_OBSTACLES).
        max: u16,
    },
    /// The parameters describe no vehicle (the lowest level above the highest).
    BadVehicle,
    /// A junction of the flashed road map lies outside the fence's arena
    /// (by more than [`ROAD_MAP_SLACK_M`](super::ROAD_MAP_SLACK_M)): the map
    /// is of another area.
    RoadMapOutsideFence {
        /// The junction (`nodes[node]` of the map).
        node: u16,
    },
}

impl core::fmt::Display for SetupFailure {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            SetupFailure::UnsupportedAutopilot { autopilot } => write!(
                f,
                "autopilot type {autopilot} is neither PX4 (12) nor ArduPilot (3)"
            ),
            SetupFailure::Timeout { step } => write!(f, "set-up step {step:?} timed out"),
            SetupFailure::FenceTooLarge { count, max } => {
                write!(f, "the fence has {count} items, the firmware holds {max}")
            }
            SetupFailure::FenceFrame { seq, frame } => write!(
                f,
                "fence item {seq} is in frame {frame}, neither local NED (1) nor global"
            ),
            SetupFailure::FenceItem { seq } => {
                write!(f, "fence item {seq} has a radius that cannot be a fence")
            }
            SetupFailure::FencePolygon { seq } => write!(
                f,
                "fence item {seq} breaks its exclusion polygon (a vertex count of 3 to \
                 {} that every vertex repeats, one height, and its vertices together)",
                crate::limits::MAX_FENCE_POLYGON_VERTICES
            ),
            SetupFailure::FenceBuildings { max } => {
                write!(
                    f,
                    "the fence has more buildings than the firmware holds ({max})"
                )
            }
            SetupFailure::BadVehicle => write!(
                f,
                "the vehicle's parameters describe no vehicle (lowest level not below the highest)"
            ),
            SetupFailure::RoadMapOutsideFence { node } => write!(
                f,
                "road map `nodes[{node}]` lies outside the fence's arena: the flashed road map is \
                 of another area"
            ),
        }
    }
}

/// Where the firmware is in a flight.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Phase {
    /// No vehicle heartbeat yet.
    WaitVehicle,
    /// Reading the `TRK_*` parameters.
    Params,
    /// Downloading the fence before the flight.
    Fence,
    /// Waiting for ArduPilot to accept GUIDED mode.
    Mode,
    /// Waiting for MAV_CMD_COMPONENT_ARM_DISARM to be accepted.
    Arm,
    /// Waiting for MAV_CMD_NAV_TAKEOFF to be accepted.
    Takeoff,
    /// Streaming setpoints, then asking for offboard.
    Stream,
    /// In offboard: one decision per tick period.
    Tracking,
    /// A pilot or ground station took the vehicle out of offboard (LAND,
    /// RTL, Hold, a manual mode; not a failsafe): the firmware streams hold
    /// setpoints and never asks for offboard. It tracks again only when
    /// somebody puts the vehicle back in offboard (the explicit request),
    /// and sets up the next flight once the vehicle has landed.
    Yielded,
    /// The vehicle powered off (its episodes are over).
    Finished,
    /// The vehicle's parameters are not the vehicle the blob was trained
    /// for ([`Firmware::envelope_mismatch`](super::Firmware::envelope_mismatch) says how): the firmware never
    /// arms it.
    WrongVehicle,
    /// The firmware gave up setting up, and never arms.
    Failed(SetupFailure),
}

impl Phase {
    /// Whether the firmware has stopped for good (the vehicle powered off,
    /// or the firmware refused it).
    pub fn is_final(self) -> bool {
        matches!(
            self,
            Phase::Finished | Phase::WrongVehicle | Phase::Failed(_)
        )
    }

    /// The set-up step this phase is, if it can time out.
    pub(super) fn setup_step(self) -> Option<SetupStep> {
        match self {
            Phase::Fence => Some(SetupStep::Fence),
            Phase::Mode => Some(SetupStep::Mode),
            Phase::Arm => Some(SetupStep::Arm),
            Phase::Takeoff => Some(SetupStep::Takeoff),
            Phase::Stream => Some(SetupStep::Offboard),
            _ => None,
        }
    }
}
