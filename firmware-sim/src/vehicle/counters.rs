//! What the vehicle did, counted once and serialised whole (`sitl run
//! --json`): every service adds to the one [`VehicleCounters`].

use runtime::link::RxCounters;

/// What the vehicle did, for link statistics.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct VehicleCounters {
    /// Received frames by fate.
    #[serde(rename = "received")]
    pub rx: RxCounters,
    /// Frames sent.
    pub frames_sent: u64,
    /// Bytes sent to onboard peers (the tracking firmware): what its
    /// telemetry radio would carry.
    pub bytes_to_firmware: u64,
    /// Frames that did not fit in a datagram.
    pub tx_overflow: u64,
    /// Datagrams that could not be sent (socket errors).
    pub send_errors: u64,
    /// World ticks flown.
    pub ticks: u64,
    /// Frames of an onboard peer (the tracker) forwarded to the ground
    /// stations, as a PX4 forwards its companion computer's.
    pub frames_forwarded: u64,
    /// Of those, frames that did not fit the tick's forwarding budget.
    pub forward_dropped: u64,
    /// Setpoints accepted.
    pub setpoints: u64,
    /// Setpoints refused (wrong frame, type mask, target, non-finite
    /// values, or older than the sender's last).
    pub setpoints_rejected: u64,
    /// Setpoints refused because another peer flies the vehicle in offboard.
    pub setpoints_foreign: u64,
    /// Commands accepted.
    pub commands_accepted: u64,
    /// Commands refused (denied or temporarily rejected).
    pub commands_refused: u64,
    /// Commands answered MAV_RESULT_UNSUPPORTED.
    pub commands_unsupported: u64,
    /// Parameters changed by PARAM_SET.
    pub params_set: u64,
    /// PARAM_SET refused (read-only, out of range, unknown).
    pub params_refused: u64,
    /// Times offboard was lost for want of setpoints (failsafe to hold).
    pub failsafe_events: u64,
    /// Landings (land or return to launch completed).
    pub landings: u64,
    /// Fence items served.
    pub fence_items_served: u64,
    /// Lockstep ticks whose telemetry had to be sent again.
    pub lockstep_retransmits: u64,
    /// Peers registered.
    pub peers_registered: u64,
    /// Peers forgotten after [`crate::peers::PEER_TIMEOUT_MS`] of silence.
    pub peers_expired: u64,
    /// Peers evicted to make room for a new one.
    pub peers_evicted: u64,
    /// Datagrams from a new peer dropped because no slot could be freed.
    pub peers_refused: u64,
    /// Reply frames not sent because the asker had used its reply budget.
    pub replies_limited: u64,
    /// Camera frames sent to onboard peers (`--sensor camera`), each over
    /// the image transmission protocol.
    pub frames_to_firmware: u64,
}

/// Counts of several runs (sessions) added up, field by field.
impl core::ops::AddAssign for VehicleCounters {
    fn add_assign(&mut self, other: VehicleCounters) {
        // Every field by name, so that a new one cannot be left out.
        let VehicleCounters {
            rx,
            frames_sent,
            bytes_to_firmware,
            tx_overflow,
            send_errors,
            ticks,
            frames_forwarded,
            forward_dropped,
            setpoints,
            setpoints_rejected,
            setpoints_foreign,
            commands_accepted,
            commands_refused,
            commands_unsupported,
            params_set,
            params_refused,
            failsafe_events,
            landings,
            fence_items_served,
            lockstep_retransmits,
            peers_registered,
            peers_expired,
            peers_evicted,
            peers_refused,
            replies_limited,
            frames_to_firmware,
        } = other;
        self.rx += rx;
        self.frames_sent += frames_sent;
        self.bytes_to_firmware += bytes_to_firmware;
        self.tx_overflow += tx_overflow;
        self.send_errors += send_errors;
        self.ticks += ticks;
        self.frames_forwarded += frames_forwarded;
        self.forward_dropped += forward_dropped;
        self.setpoints += setpoints;
        self.setpoints_rejected += setpoints_rejected;
        self.setpoints_foreign += setpoints_foreign;
        self.commands_accepted += commands_accepted;
        self.commands_refused += commands_refused;
        self.commands_unsupported += commands_unsupported;
        self.params_set += params_set;
        self.params_refused += params_refused;
        self.failsafe_events += failsafe_events;
        self.landings += landings;
        self.fence_items_served += fence_items_served;
        self.lockstep_retransmits += lockstep_retransmits;
        self.peers_registered += peers_registered;
        self.peers_expired += peers_expired;
        self.peers_evicted += peers_evicted;
        self.peers_refused += peers_refused;
        self.replies_limited += replies_limited;
        self.frames_to_firmware += frames_to_firmware;
    }
}
