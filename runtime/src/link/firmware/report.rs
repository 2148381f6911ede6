//! What the firmware reports: its counters ([`FirmwareCounters`]), kept
//! whole and added up whole, and the end-of-flight [`FirmwareReport`].

use super::Phase;
use crate::link::frame::RxCounters;
use crate::link::image::ImageCounters;

/// What the firmware did, for link statistics.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct FirmwareCounters {
    /// Received frames by fate.
    #[serde(rename = "received")]
    pub rx: RxCounters,
    /// Frames sent.
    pub frames_sent: u64,
    /// Frames that did not fit in the outbox.
    pub tx_overflow: u64,
    /// Decisions made (setpoints one move away).
    pub decisions: u64,
    /// Setpoints sent that hold position.
    pub hold_setpoints: u64,
    /// Telemetry frames older than the newest one (reordered or duplicated).
    pub stale_telemetry: u64,
    /// Newest telemetry times forgotten because, `stale_ms` later, the
    /// vehicle still sent older ones: a timestamp from the future its clock
    /// never reached.
    pub forward_jumps: u64,
    /// Heartbeats from system 1 naming another autopilot than the vehicle's
    /// first (forged, or a second system): counted and ignored.
    pub foreign_heartbeats: u64,
    /// Telemetry samples whose time went back by more than
    /// `reboot_backstep_ms`: a reboot once three come in a row, a counted
    /// anomaly otherwise.
    pub clock_backsteps: u64,
    /// Ticks left unanswered after the offboard request, until its ack or
    /// a heartbeat told whether the vehicle was in offboard for them.
    pub ticks_awaiting_mode: u64,
    /// Times telemetry went stale and the firmware started holding.
    pub stale_events: u64,
    /// Times the vehicle left offboard under the firmware (a failsafe).
    pub offboard_lost: u64,
    /// Times a pilot or ground station took the vehicle out of offboard
    /// (or out of the takeoff before it) and the firmware yielded.
    pub yielded: u64,
    /// Times offboard was engaged.
    pub offboard_engaged: u64,
    /// Requests and commands sent again for want of an answer.
    pub retries: u64,
    /// Fence downloads completed.
    pub fence_downloads: u64,
    /// Commands the vehicle refused.
    pub commands_refused: u64,
    /// Flights completed (armed, tracked, disarmed by the vehicle).
    pub flights: u64,
    /// Position samples refused: a coordinate non-finite or beyond 1e6 m.
    pub rejected_telemetry: u64,
    /// Moving-building positions refused (a centre that cannot be a place).
    pub rejected_moves: u64,
    /// Parameter values refused ([`Param::accepts`](crate::link::wire::Param::accepts)), or sent after set-up.
    pub rejected_params: u64,
    /// Camera reports refused: non-finite, or older than the newest.
    pub rejected_camera: u64,
    /// Camera reports that matched no decided tick within the tolerance.
    pub camera_unmatched: u64,
    /// Ticks left unanswered because a newer one arrived first (real time:
    /// a report of theirs was lost).
    pub ticks_unanswered: u64,
    /// Position samples between decisions (telemetry faster than the tick).
    pub telemetry_between_decisions: u64,
    /// Setpoints pulled back inside the vehicle's envelope before sending.
    pub setpoints_clamped: u64,
    /// Autopilot reboots seen (telemetry time going back), each followed by
    /// a new set-up.
    pub reboots: u64,
    /// MISSION_ACK errors from the vehicle during a fence download (each
    /// restarts it).
    pub mission_errors: u64,
    /// `TRK_*` parameters the autopilot did not have, taken from the blob's
    /// envelope or the documented defaults.
    pub params_defaulted: u64,
    /// The camera's frames, with a camera on board
    /// ([`Firmware::set_camera`](super::Firmware::set_camera)).
    pub images: ImageCounters,
}

/// Counts of several runs (sessions) added up, field by field.
impl core::ops::AddAssign for FirmwareCounters {
    fn add_assign(&mut self, other: FirmwareCounters) {
        // Every field by name, so that a new one cannot be left out.
        let FirmwareCounters {
            rx,
            frames_sent,
            tx_overflow,
            decisions,
            hold_setpoints,
            stale_telemetry,
            forward_jumps,
            foreign_heartbeats,
            clock_backsteps,
            ticks_awaiting_mode,
            stale_events,
            offboard_lost,
            yielded,
            offboard_engaged,
            retries,
            fence_downloads,
            commands_refused,
            flights,
            rejected_telemetry,
            rejected_moves,
            rejected_params,
            rejected_camera,
            camera_unmatched,
            ticks_unanswered,
            telemetry_between_decisions,
            setpoints_clamped,
            reboots,
            mission_errors,
            params_defaulted,
            images,
        } = other;
        self.rx += rx;
        self.frames_sent += frames_sent;
        self.tx_overflow += tx_overflow;
        self.decisions += decisions;
        self.hold_setpoints += hold_setpoints;
        self.stale_telemetry += stale_telemetry;
        self.forward_jumps += forward_jumps;
        self.foreign_heartbeats += foreign_heartbeats;
        self.clock_backsteps += clock_backsteps;
        self.ticks_awaiting_mode += ticks_awaiting_mode;
        self.stale_events += stale_events;
        self.offboard_lost += offboard_lost;
        self.yielded += yielded;
        self.offboard_engaged += offboard_engaged;
        self.retries += retries;
        self.fence_downloads += fence_downloads;
        self.commands_refused += commands_refused;
        self.flights += flights;
        self.rejected_telemetry += rejected_telemetry;
        self.rejected_moves += rejected_moves;
        self.rejected_params += rejected_params;
        self.rejected_camera += rejected_camera;
        self.camera_unmatched += camera_unmatched;
        self.ticks_unanswered += ticks_unanswered;
        self.telemetry_between_decisions += telemetry_between_decisions;
        self.setpoints_clamped += setpoints_clamped;
        self.reboots += reboots;
        self.mission_errors += mission_errors;
        self.params_defaulted += params_defaulted;
        self.images += images;
    }
}

/// What a flight's firmware hands back at the end: its counters, where it
/// stopped, and the shield's work. Serializable, so a firmware on another
/// processor (the QEMU Cortex-M4F of `tfdqn sitl run --firmware qemu`)
/// reports exactly what the one on the host would.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct FirmwareReport {
    /// Link and decision statistics.
    pub counters: FirmwareCounters,
    /// The phase it stopped in.
    pub phase: Phase,
    /// The serial line's framing counters ([`SerialFramer`](crate::link::SerialFramer)),
    /// when the link is a byte stream (a UART) rather than datagrams.
    pub serial: Option<RxCounters>,
}
