//! How the vehicle is set up: the world and its seeds, the tick, PX4's
//! offboard-loss and auto-disarm times, the local frame's place on the
//! Earth, the remote it greets, the fence's frame, the signing key, and
//! the clock that drives its ticks.

use std::net::SocketAddr;

use runtime::link::wire::geo;
use runtime::link::SigningKey;
use world::Scenario;

/// What drives the vehicle's ticks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Clock {
    /// The world advances one tick each time the controller has answered the
    /// last one (a SET_POSITION_TARGET_LOCAL_NED carrying the telemetry's
    /// `time_boot_ms`); an unanswered tick is sent again after
    /// `retransmit_ms` of wall time. Deterministic at any speed.
    Lockstep {
        /// Wall time before an unanswered tick's telemetry is sent again.
        retransmit_ms: u64,
    },
    /// Ticks at `rate_hz * speed` per wall second, answered or not (PX4's
    /// `PX4_SIM_SPEED_FACTOR`).
    RealTime {
        /// Speed factor: 2 runs twice as fast as real time.
        speed: f64,
    },
}

/// Where the local frame's origin (the arena's south-west corner, on the
/// ground) is on the Earth.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GeoOrigin {
    /// Latitude, degrees.
    pub lat_deg: f64,
    /// Longitude, degrees.
    pub lon_deg: f64,
    /// Altitude above mean sea level, metres.
    pub alt_m: f64,
}

impl GeoOrigin {
    /// PX4 SITL's default home (Zurich, 488 m).
    pub const PX4_SITL: GeoOrigin = GeoOrigin {
        lat_deg: 47.397_742,
        lon_deg: 8.545_594,
        alt_m: 488.0,
    };

    /// Whether it is a place on the Earth.
    pub fn valid(&self) -> bool {
        self.lat_deg.is_finite()
            && self.lon_deg.is_finite()
            && self.alt_m.is_finite()
            && self.lat_deg.abs() < 89.0
            && self.lon_deg.abs() <= 180.0
            && self.alt_m.abs() < 1e6
    }

    pub(super) fn e7(&self) -> geo::Origin {
        let e7 = |d: f64| (d * 1e7).round().clamp(-1.8e9, 1.8e9) as i32;
        geo::Origin {
            lat_e7: e7(self.lat_deg),
            lon_e7: e7(self.lon_deg),
        }
    }
}

/// In which frame fence items are served.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FenceFrames {
    /// Local NED (exact, on the 0.1 mm grid) to onboard peers (HEARTBEAT
    /// type ONBOARD_CONTROLLER: the firmware); latitude and longitude to
    /// everyone else, a peer not yet heard from included.
    ByPeer,
    /// Latitude and longitude to everyone (the firmware then places them
    /// through HOME_POSITION).
    Global,
}

/// How the vehicle is set up.
#[derive(Clone, Debug)]
pub struct VehicleConfig {
    /// The world it flies in.
    pub scenario: Scenario,
    /// One seed per episode; after the last episode the vehicle powers off.
    pub seeds: Vec<u64>,
    /// Vehicle time per world tick, milliseconds (100 for a 10 Hz tick rate).
    pub tick_ms: u32,
    /// Setpoints older than this in offboard make the vehicle fail safe to
    /// hold, and offboard is only accepted from a peer whose last setpoint
    /// is at most this old (PX4's COM_OF_LOSS_T), vehicle milliseconds.
    pub offboard_loss_ms: u32,
    /// Disarm this long after landing (PX4's COM_DISARM_LAND), vehicle
    /// milliseconds; `None`: never by itself.
    pub disarm_after_land_ms: Option<u32>,
    /// What the offboard-loss failsafe does (PX4's COM_OBL_RC_ACT).
    pub offboard_loss_action: LossAction,
    /// The takeoff's height above home, metres (PX4's MIS_TAKEOFF_ALT);
    /// `None`: the world's start level, where the UAV begins each episode.
    pub takeoff_alt_m: Option<f32>,
    /// The local frame's place on the Earth.
    pub origin: GeoOrigin,
    /// Sent to from the first tick, before it speaks (PX4's `-o` remote
    /// port), so a ground station that only listens connects.
    pub remote: Option<SocketAddr>,
    /// The fence's frame.
    pub fence_frames: FenceFrames,
    /// MAVLink 2 signing (`--signing-key-file`): with a key every frame
    /// sent is signed, and a received frame is acted on only when it is
    /// signed with the key and newer than its stream's last; nothing
    /// passes unsigned (`signing.rs`).
    pub signing: Option<SigningKey>,
    /// The downward camera's pictures for onboard peers, drawn as this
    /// spec says (its traffic included): then the firmware detects the
    /// target itself and LANDING_TARGET carries no position (`camera.rs`).
    /// `None`: LANDING_TARGET reports what the world's sensor saw.
    pub camera: Option<world::camera::CameraSpec>,
}

/// The offboard-loss failsafe's action: PX4's COM_OBL_RC_ACT values that
/// need no RC (its default, 0, "position mode", is a pilot's stick mode,
/// which this vehicle has not: it holds, as PX4 does without RC).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LossAction {
    /// Return to launch (3).
    ReturnToLaunch,
    /// Land (4).
    Land,
    /// Hold (5).
    Hold,
}

impl LossAction {
    /// Its COM_OBL_RC_ACT value.
    pub fn value(self) -> i32 {
        match self {
            LossAction::ReturnToLaunch => 3,
            LossAction::Land => 4,
            LossAction::Hold => 5,
        }
    }

    /// The action of a COM_OBL_RC_ACT value, if this vehicle flies it.
    pub fn of_value(v: i32) -> Option<LossAction> {
        match v {
            3 => Some(LossAction::ReturnToLaunch),
            4 => Some(LossAction::Land),
            5 => Some(LossAction::Hold),
            _ => None,
        }
    }
}

impl VehicleConfig {
    /// Defaults: 10 Hz ticks, 1 s offboard-loss timeout, disarm 2 s after
    /// landing (PX4's defaults), PX4 SITL's origin, no remote, no signing,
    /// the world's sensor in LANDING_TARGET.
    pub fn new(scenario: Scenario, seeds: Vec<u64>) -> VehicleConfig {
        VehicleConfig {
            scenario,
            seeds,
            tick_ms: 100,
            offboard_loss_ms: 1000,
            disarm_after_land_ms: Some(2000),
            offboard_loss_action: LossAction::Hold,
            takeoff_alt_m: None,
            origin: GeoOrigin::PX4_SITL,
            remote: None,
            fence_frames: FenceFrames::ByPeer,
            signing: None,
            camera: None,
        }
    }
}
