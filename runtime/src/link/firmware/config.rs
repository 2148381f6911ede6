//! The firmware's timing and set-up ([`FirmwareConfig`]), read from the
//! policy partition on a flight controller.

use crate::link::signing::SigningKey;

/// Timing and set-up of the firmware. All times are milliseconds of the
/// caller's clock, except `offboard_stream_ms`, `camera_tolerance_ms`,
/// `default_tick_ms` and `reboot_backstep_ms`, which are vehicle time
/// (telemetry timestamps). Serializable: a flight controller reads it from
/// its policy partition ([`Partition`](crate::link::Partition)).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct FirmwareConfig {
    /// Resend an unanswered request or command after this long.
    pub retry_ms: u64,
    /// Telemetry older than this is stale: stop deciding and hold.
    pub stale_ms: u64,
    /// Interval of the firmware's own HEARTBEAT.
    pub heartbeat_ms: u64,
    /// The held answer is repeated this often while telemetry is stale.
    pub hold_resend_ms: u64,
    /// Vehicle time to stream setpoints before asking for offboard (PX4
    /// wants more than one second).
    pub offboard_stream_ms: u32,
    /// Whether the agent's lost-target sweep flies (on by default; off only
    /// to compare with the network alone).
    pub sweep: bool,
    /// Fly even when the vehicle's `TRK_*` parameters are not the vehicle
    /// the blob was trained for (off by default: the firmware then stops in
    /// [`Phase::WrongVehicle`](super::Phase::WrongVehicle) and never arms).
    pub force_envelope: bool,
    /// How long to wait for the `TRK_*` parameters before flying the
    /// vehicle of the blob's envelope (an autopilot that has none).
    pub params_timeout_ms: u64,
    /// How long each later set-up phase (fence, mode, arm, take-off,
    /// offboard) may take before the firmware gives up.
    pub setup_timeout_ms: u64,
    /// A camera report belongs to the position sample within this much
    /// vehicle time of it (cameras and autopilots stamp on their own clocks).
    pub camera_tolerance_ms: u32,
    /// The decision period when the autopilot has no `TRK_TICK_MS` (the
    /// paper's 10 Hz).
    pub default_tick_ms: u32,
    /// Telemetry going back in time by more than this is an autopilot
    /// reboot, not a reordered datagram.
    pub reboot_backstep_ms: u32,
    /// MAVLink 2 signing: with a key, every frame sent is signed and every
    /// frame received must be signed with it, newer than its stream's last
    /// (unsigned, forged and replayed frames are counted and dropped).
    pub signing: Option<SigningKey>,
}

impl Default for FirmwareConfig {
    fn default() -> FirmwareConfig {
        FirmwareConfig {
            retry_ms: 200,
            stale_ms: 500,
            heartbeat_ms: 1000,
            hold_resend_ms: 100,
            offboard_stream_ms: 1100,
            sweep: true,
            force_envelope: false,
            params_timeout_ms: 3000,
            setup_timeout_ms: 60_000,
            camera_tolerance_ms: 20,
            default_tick_ms: 100,
            reboot_backstep_ms: 1000,
            signing: None,
        }
    }
}
