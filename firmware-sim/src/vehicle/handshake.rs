//! What a client asks of an autopilot it has just found, answered at once
//! and without state: AUTOPILOT_VERSION (which PX4 it follows and what it
//! can do), TIMESYNC and PING (its clock and the link's round trip), and
//! MAVFTP, refused at once because there is no file system, so that a
//! client falls back to the parameter protocol instead of waiting out its
//! timeouts.

// PING (#4) is superseded in the dialect, but ground stations still send
// it and PX4 still answers it.
#[allow(deprecated)]
use runtime::link::mavlink::dialects::common::{
    MavProtocolCapability, AUTOPILOT_VERSION_DATA, FILE_TRANSFER_PROTOCOL_DATA, PING_DATA,
    TIMESYNC_DATA,
};
use runtime::link::RawFrame;

use super::{Datagram, Vehicle};

/// The PX4 release whose protocol surface the vehicle follows, as
/// AUTOPILOT_VERSION reports it (major, minor, patch; release build).
pub const PX4_VERSION: (u8, u8, u8) = (1, 15, 0);

/// MAVFTP (FILE_TRANSFER_PROTOCOL #110) payload layout, and the codes of
/// its NAK: the vehicle has no file system, and says so at once.
mod ftp {
    use core::ops::Range;
    pub const SEQ: Range<usize> = 0..2;
    pub const SESSION: usize = 2;
    pub const OPCODE: usize = 3;
    pub const SIZE: usize = 4;
    pub const REQ_OPCODE: usize = 5;
    pub const DATA: usize = 12;
    /// Opcode of a NAK reply.
    pub const NAK: u8 = 129;
    /// Opcode of an ACK reply.
    pub const ACK: u8 = 128;
    /// Error code: the file or directory does not exist.
    pub const ERR_FILE_NOT_FOUND: u8 = 10;
}

impl Vehicle {
    /// AUTOPILOT_VERSION (#148): [`PX4_VERSION`] in PX4's encoding, and the
    /// protocol capabilities the vehicle has.
    pub(super) fn autopilot_version(&self) -> AUTOPILOT_VERSION_DATA {
        let (major, minor, patch) = PX4_VERSION;
        let mut custom = [0u8; 8];
        custom[..5].copy_from_slice(b"tfdqn");
        AUTOPILOT_VERSION_DATA {
            capabilities: MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
                | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_FENCE,
            uid: 0x7466_6471_6e00_0001,
            // PX4's encoding: major, minor, patch, then 255 for a release.
            flight_sw_version: u32::from_be_bytes([major, minor, patch, 255]),
            middleware_sw_version: 0,
            os_sw_version: 0,
            board_version: 0,
            vendor_id: 0,
            product_id: 0,
            flight_custom_version: custom,
            middleware_custom_version: [0; 8],
            os_custom_version: [0; 8],
            uid2: [0; 18],
        }
    }

    /// MAVFTP: no file system here; every request gets a NAK at once
    /// (FileNotFound), so a client falls back to the parameter protocol
    /// instead of waiting out its timeouts.
    pub(super) fn ftp_nak(
        &mut self,
        peer: usize,
        req: &FILE_TRANSFER_PROTOCOL_DATA,
        frame: &RawFrame<'_>,
        reply: &mut Datagram,
    ) {
        let p = &req.payload;
        if p[ftp::OPCODE] == ftp::NAK || p[ftp::OPCODE] == ftp::ACK {
            // An ACK or NAK is a reply, not a request.
            self.counters.rx.ignored += 1;
            return;
        }
        let seq = u16::from_le_bytes([p[ftp::SEQ.start], p[ftp::SEQ.start + 1]]).wrapping_add(1);
        let mut payload = [0u8; 251];
        payload[ftp::SEQ].copy_from_slice(&seq.to_le_bytes());
        payload[ftp::SESSION] = p[ftp::SESSION];
        payload[ftp::OPCODE] = ftp::NAK;
        payload[ftp::SIZE] = 1;
        payload[ftp::REQ_OPCODE] = p[ftp::OPCODE];
        payload[ftp::DATA] = ftp::ERR_FILE_NOT_FOUND;
        let nak = FILE_TRANSFER_PROTOCOL_DATA {
            target_network: 0,
            target_system: frame.system_id,
            target_component: frame.component_id,
            payload,
        };
        self.reply_to(peer, &nak, reply);
    }

    /// TIMESYNC request (`tc1` 0): answered with the vehicle's time,
    /// nanoseconds (MAVLink #111).
    pub(super) fn on_timesync_request(
        &mut self,
        peer: usize,
        t: &TIMESYNC_DATA,
        frame: &RawFrame<'_>,
        reply: &mut Datagram,
    ) {
        let ts = TIMESYNC_DATA {
            tc1: i64::from(self.time_ms) * 1_000_000,
            ts1: t.ts1,
            target_system: frame.system_id,
            target_component: frame.component_id,
        };
        self.reply_to(peer, &ts, reply);
    }

    /// PING to everyone: answered to the sender (MAVLink #4).
    #[allow(
        deprecated,
        reason = "PING (#4): superseded, still sent by ground stations"
    )]
    pub(super) fn on_ping(
        &mut self,
        peer: usize,
        p: &PING_DATA,
        frame: &RawFrame<'_>,
        reply: &mut Datagram,
    ) {
        let pong = PING_DATA {
            time_usec: p.time_usec,
            seq: p.seq,
            target_system: frame.system_id,
            target_component: frame.component_id,
        };
        self.reply_to(peer, &pong, reply);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::harness::*;
    use runtime::link::mavlink::dialects::common::{
        MavCmd, MavMessage, MavResult, HOME_POSITION_DATA,
    };
    use runtime::link::mavlink::MessageData;

    #[test]
    fn version_home_and_ftp_are_answered_at_once() {
        let mut b = Harness::new(false);
        let version = [
            AUTOPILOT_VERSION_DATA::ID as f32,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ];
        let r = b.command(GCS, MavCmd::MAV_CMD_REQUEST_MESSAGE, version);
        assert!(
            matches!(&r[..], [MavMessage::COMMAND_ACK(a), MavMessage::AUTOPILOT_VERSION(v)]
            if a.result == MavResult::MAV_RESULT_ACCEPTED && v.flight_sw_version == 0x010F_00FF)
        );
        #[allow(deprecated, reason = "the legacy request is what is tested")]
        let legacy = MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES;
        let r = b.command(GCS, legacy, ARM);
        assert!(matches!(&r[..], [_, MavMessage::AUTOPILOT_VERSION(_)]));
        let home = [HOME_POSITION_DATA::ID as f32, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let r = b.command(GCS, MavCmd::MAV_CMD_REQUEST_MESSAGE, home);
        let MavMessage::HOME_POSITION(h) = &r[1] else {
            panic!("{r:?}")
        };
        // Home, through the same projection the firmware uses, is where it says.
        let [north, east] = b.v.origin.offset_m(h.latitude, h.longitude);
        assert!((north - f64::from(h.x)).abs() < 0.006 && (east - f64::from(h.y)).abs() < 0.006);
        let mut payload = [0u8; 251];
        payload[0] = 7; // seq
        payload[3] = 4; // OpenFileRO
        let ftp = FILE_TRANSFER_PROTOCOL_DATA {
            target_network: 0,
            target_system: 1,
            target_component: 1,
            payload,
        };
        let r = b.send(GCS, &ftp);
        assert!(matches!(&r[..], [MavMessage::FILE_TRANSFER_PROTOCOL(f)]
            if f.payload[0] == 8 && f.payload[3] == 129 && f.payload[5] == 4 && f.payload[12] == 10));
        let ts = TIMESYNC_DATA {
            tc1: 0,
            ts1: 42,
            target_system: 1,
            target_component: 1,
        };
        let r = b.send(GCS, &ts);
        assert!(matches!(&r[..], [MavMessage::TIMESYNC(t)] if t.ts1 == 42 && t.tc1 == 0));
    }
}
