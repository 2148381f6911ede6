//! MAVLink framing: a checked scanner for received bytes and an encoder for
//! frames to send.
//!
//! The scanner follows smoltcp's split between checking and using: every
//! length is checked before a byte is read, the checksum (with the message's
//! CRC_EXTRA) is verified before the payload is handed on, and nothing in
//! here can panic on received bytes. Payloads are decoded by the `mavlink`
//! crate's generated code, which pads MAVLink 2's truncated trailing zeros.
//!
//! UDP carries whole datagrams, and one datagram may hold several frames (the
//! vehicle batches a tick's telemetry), so the scanner walks a datagram and
//! resynchronises on the next start marker after anything it cannot use.

use mavlink::dialects::common::MavMessage;
use mavlink::error::ParserError;
use mavlink::{calculate_crc, MavlinkVersion, Message, MessageData};

use crate::link::signing::{
    self, Signature, SignatureError, SigningKey, SIGNATURE_LEN, SIGNATURE_VALUE_LEN,
};

/// Largest MAVLink payload, bytes.
pub const MAX_PAYLOAD_LEN: usize = 255;
/// MAVLink 2 header length including the start marker, bytes.
const V2_HEADER_LEN: usize = 10;
/// MAVLink 1 header length including the start marker, bytes.
const V1_HEADER_LEN: usize = 6;
/// Checksum length, bytes.
const CRC_LEN: usize = 2;
/// Largest frame on the wire: a signed MAVLink 2 frame with a full payload.
pub use crate::limits::MAX_FRAME_LEN;
const _: () = assert!(MAX_FRAME_LEN == V2_HEADER_LEN + MAX_PAYLOAD_LEN + CRC_LEN + SIGNATURE_LEN);

pub(crate) const STX_V2: u8 = 0xFD;
pub(crate) const STX_V1: u8 = 0xFE;
/// MAVLink 2 incompatibility flag: the frame carries a signature.
const IFLAG_SIGNED: u8 = 0x01;

/// A frame whose checksum matched, not yet decoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RawFrame<'a> {
    /// MAVLink 1 or 2.
    pub version: MavlinkVersion,
    /// Sender's sequence number.
    pub sequence: u8,
    /// Sender's system id.
    pub system_id: u8,
    /// Sender's component id.
    pub component_id: u8,
    /// Message id.
    pub message_id: u32,
    /// Payload as sent (MAVLink 2 may have truncated trailing zeros).
    pub payload: &'a [u8],
    /// The signature block of a signed MAVLink 2 frame, not yet checked
    /// ([`Verifier`](crate::link::signing::Verifier) does that).
    pub signature: Option<Signature<'a>>,
    /// The whole frame as received, start marker to signature: what a
    /// router forwards unchanged.
    pub bytes: &'a [u8],
}

impl RawFrame<'_> {
    /// Decodes the payload with the common dialect.
    ///
    /// An enum value the dialect does not know is an error here; callers that
    /// must answer such a message (an unknown command) read the raw payload.
    pub fn decode(&self) -> Result<MavMessage, ParserError> {
        MavMessage::parse(self.version, self.message_id, self.payload)
    }
}

/// Why a candidate frame was dropped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum FrameError {
    /// The checksum did not match (corrupted bytes, or a CRC_EXTRA mismatch).
    BadCrc {
        /// The message id in the (untrusted) header.
        message_id: u32,
    },
    /// The message id is not in the common dialect, so its checksum cannot be checked.
    UnknownMessage {
        /// The message id in the header.
        message_id: u32,
    },
    /// A MAVLink 2 incompatibility flag this link does not understand.
    UnsupportedFlags {
        /// The flags byte.
        flags: u8,
    },
    /// The datagram ended inside a frame.
    Truncated {
        /// Bytes the header asked for.
        needed: usize,
        /// Bytes that were left.
        available: usize,
    },
}

impl core::fmt::Display for FrameError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            FrameError::BadCrc { message_id } => {
                write!(f, "bad checksum (message id {message_id})")
            }
            FrameError::UnknownMessage { message_id } => {
                write!(f, "message id {message_id} is not in the common dialect")
            }
            FrameError::UnsupportedFlags { flags } => {
                write!(f, "unsupported incompatibility flags {flags:#04x}")
            }
            FrameError::Truncated { needed, available } => {
                write!(f, "frame needs {needed} bytes, {available} left")
            }
        }
    }
}

impl core::error::Error for FrameError {}

/// Counters of what arrived, by fate.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct RxCounters {
    /// Frames with a good checksum.
    pub frames: u64,
    /// Candidate frames whose checksum failed.
    pub crc_errors: u64,
    /// Frames with a message id outside the common dialect.
    pub unknown_messages: u64,
    /// Frames with incompatibility flags this link does not understand.
    pub unsupported_flags: u64,
    /// Datagrams that ended inside a frame.
    pub truncated: u64,
    /// Bytes that belonged to no good frame (noise, and the insides of bad frames).
    pub garbage_bytes: u64,
    /// Good frames whose payload the dialect could not decode (an unknown enum value, a bad length).
    pub malformed: u64,
    /// Good, decoded frames this side does not act on (not addressed to it, or not its business).
    pub ignored: u64,
    /// Frames refused because signing is on and they are not signed.
    #[serde(default)]
    pub unsigned: u64,
    /// Frames refused because signing is on and their signature is wrong
    /// (another secret, a forged or damaged frame) or from a stream too many.
    #[serde(default)]
    pub bad_signatures: u64,
    /// Frames refused because signing is on and, though signed with the
    /// secret, they are not newer than their stream's last (a replay), or
    /// start a new stream more than a minute before the newest timestamp.
    #[serde(default)]
    pub replayed: u64,
}

/// Counts of several runs (sessions) added up, field by field.
impl core::ops::AddAssign for RxCounters {
    fn add_assign(&mut self, other: RxCounters) {
        // Every field by name, so that a new one cannot be left out.
        let RxCounters {
            frames,
            crc_errors,
            unknown_messages,
            unsupported_flags,
            truncated,
            garbage_bytes,
            malformed,
            ignored,
            unsigned,
            bad_signatures,
            replayed,
        } = other;
        self.frames += frames;
        self.crc_errors += crc_errors;
        self.unknown_messages += unknown_messages;
        self.unsupported_flags += unsupported_flags;
        self.truncated += truncated;
        self.garbage_bytes += garbage_bytes;
        self.malformed += malformed;
        self.ignored += ignored;
        self.unsigned += unsigned;
        self.bad_signatures += bad_signatures;
        self.replayed += replayed;
    }
}

impl RxCounters {
    /// Counts one dropped candidate.
    pub fn count(&mut self, e: FrameError) {
        let n = match e {
            FrameError::BadCrc { .. } => &mut self.crc_errors,
            FrameError::UnknownMessage { .. } => &mut self.unknown_messages,
            FrameError::UnsupportedFlags { .. } => &mut self.unsupported_flags,
            FrameError::Truncated { .. } => &mut self.truncated,
        };
        *n = n.saturating_add(1);
    }

    /// Counts one frame that signing refused
    /// ([`Verifier::check`](crate::link::signing::Verifier::check)'s error).
    pub fn count_refused(&mut self, e: SignatureError) {
        let n = match e {
            SignatureError::Unsigned => &mut self.unsigned,
            SignatureError::Bad | SignatureError::TooManyStreams => &mut self.bad_signatures,
            SignatureError::Replayed => &mut self.replayed,
        };
        *n = n.saturating_add(1);
    }

    /// Frames dropped before they were acted on: every error counter but garbage bytes.
    pub fn dropped(&self) -> u64 {
        self.crc_errors
            .saturating_add(self.unknown_messages)
            .saturating_add(self.unsupported_flags)
            .saturating_add(self.truncated)
            .saturating_add(self.malformed)
            .saturating_add(self.unsigned)
            .saturating_add(self.bad_signatures)
            .saturating_add(self.replayed)
    }
}

/// Walks a datagram, yielding good frames and the reasons others were dropped.
///
/// After a bad candidate it resumes one byte later, so a good frame right
/// behind a corrupted one is still found; start markers inside a bad
/// candidate's span count as garbage, not as more errors.
#[derive(Clone, Debug)]
pub struct Frames<'a> {
    buf: &'a [u8],
    pos: usize,
    bad_until: usize,
    garbage_bytes: u64,
}

impl<'a> Frames<'a> {
    /// A scanner over one received datagram.
    pub fn new(buf: &'a [u8]) -> Frames<'a> {
        Frames {
            buf,
            pos: 0,
            bad_until: 0,
            garbage_bytes: 0,
        }
    }

    /// Bytes skipped so far that belonged to no good frame.
    pub fn garbage_bytes(&self) -> u64 {
        self.garbage_bytes
    }
}

impl<'a> Iterator for Frames<'a> {
    type Item = Result<RawFrame<'a>, FrameError>;

    fn next(&mut self) -> Option<Self::Item> {
        while let Some(rest) = self.buf.get(self.pos..) {
            let first = *rest.first()?;
            if first != STX_V2 && first != STX_V1 {
                self.garbage_bytes += 1;
                self.pos += 1;
                continue;
            }
            match candidate(rest) {
                Ok((frame, len)) => {
                    self.pos += len;
                    return Some(Ok(frame));
                }
                Err(e @ FrameError::Truncated { .. }) => {
                    let inside_bad = self.pos < self.bad_until;
                    self.garbage_bytes += rest.len() as u64;
                    self.pos = self.buf.len();
                    if !inside_bad {
                        return Some(Err(e));
                    }
                }
                Err(e) => {
                    let span = declared_len(rest);
                    let inside_bad = self.pos < self.bad_until;
                    self.garbage_bytes += 1;
                    self.pos += 1;
                    if !inside_bad {
                        self.bad_until = self.pos - 1 + span;
                        return Some(Err(e));
                    }
                }
            }
        }
        None
    }
}

/// The total length the header of the candidate at `buf[0]` claims (at least 1).
pub(crate) fn declared_len(buf: &[u8]) -> usize {
    let payload = usize::from(buf.get(1).copied().unwrap_or(0));
    match buf.first() {
        Some(&STX_V2) => {
            let signed = buf.get(2).is_some_and(|f| f & IFLAG_SIGNED != 0);
            V2_HEADER_LEN + payload + CRC_LEN + if signed { SIGNATURE_LEN } else { 0 }
        }
        _ => V1_HEADER_LEN + payload + CRC_LEN,
    }
}

/// Whether `id` is a message of the common dialect.
pub fn is_known_message(id: u32) -> bool {
    MavMessage::extra_crc(id) != 0 || MavMessage::default_message_from_id(id).is_some()
}

/// Checks the candidate frame at the start of `buf`, whose first byte is a start marker.
pub(crate) fn candidate(buf: &[u8]) -> Result<(RawFrame<'_>, usize), FrameError> {
    let v2 = buf.first() == Some(&STX_V2);
    let header_len = if v2 { V2_HEADER_LEN } else { V1_HEADER_LEN };
    let truncated = |needed: usize| FrameError::Truncated {
        needed,
        available: buf.len(),
    };
    let header = buf.get(..header_len).ok_or(truncated(header_len))?;
    let payload_len = usize::from(header[1]);
    let total = declared_len(buf);
    let frame = buf.get(..total).ok_or(truncated(total))?;
    let (sequence, system_id, component_id, message_id) = if v2 {
        let id = u32::from_le_bytes([header[7], header[8], header[9], 0]);
        (header[4], header[5], header[6], id)
    } else {
        (header[2], header[3], header[4], u32::from(header[5]))
    };
    if !is_known_message(message_id) {
        return Err(FrameError::UnknownMessage { message_id });
    }
    let crc_end = header_len + payload_len;
    let stored = u16::from_le_bytes([frame[crc_end], frame[crc_end + 1]]);
    if calculate_crc(&frame[1..crc_end], MavMessage::extra_crc(message_id)) != stored {
        return Err(FrameError::BadCrc { message_id });
    }
    if v2 && header[2] & !IFLAG_SIGNED != 0 {
        return Err(FrameError::UnsupportedFlags { flags: header[2] });
    }
    let signature = (v2 && header[2] & IFLAG_SIGNED != 0).then(|| {
        let block = &frame[crc_end + CRC_LEN..];
        let mut ts = [0u8; 8];
        ts[..6].copy_from_slice(&block[1..7]);
        let mut value = [0u8; SIGNATURE_VALUE_LEN];
        value.copy_from_slice(&block[7..]);
        Signature {
            link_id: block[0],
            timestamp: u64::from_le_bytes(ts),
            value,
            signed_bytes: &frame[..total - SIGNATURE_VALUE_LEN],
        }
    });
    let frame = RawFrame {
        version: if v2 {
            MavlinkVersion::V2
        } else {
            MavlinkVersion::V1
        },
        sequence,
        system_id,
        component_id,
        message_id,
        payload: &frame[header_len..crc_end],
        signature,
        bytes: frame,
    };
    Ok((frame, total))
}

/// The output buffer was full; the frame was not added.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct OutboxFull;

impl core::fmt::Display for OutboxFull {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("the outgoing datagram is full")
    }
}

impl core::error::Error for OutboxFull {}

/// Writes MAVLink 2 frames for one component, numbering them, and signing
/// them once [`Encoder::sign_with`] gave it a key.
#[derive(Clone, Debug)]
pub struct Encoder {
    system_id: u8,
    component_id: u8,
    sequence: u8,
    signing: Option<(SigningKey, u64)>,
}

impl Encoder {
    /// An encoder that signs its frames as `system_id`/`component_id`.
    pub const fn new(system_id: u8, component_id: u8) -> Encoder {
        Encoder {
            system_id,
            component_id,
            sequence: 0,
            signing: None,
        }
    }

    /// Signs every frame from now on with `key`, timestamps from 1 up.
    pub fn sign_with(&mut self, key: SigningKey) {
        self.signing = Some((key, 0));
    }

    /// Moves the signing timestamp up to at least `timestamp` (10 µs units
    /// since 2015): the firmware follows the newest one it has verified.
    pub fn advance_signing_time(&mut self, timestamp: u64) {
        if let Some((_, ts)) = self.signing.as_mut() {
            *ts = (*ts).max(timestamp);
        }
    }

    /// The timestamp of the last frame it signed (0 before the first), or
    /// `None` when it does not sign.
    pub fn signing_time(&self) -> Option<u64> {
        self.signing.map(|(_, ts)| ts)
    }

    /// The component id it writes.
    pub fn component_id(&self) -> u8 {
        self.component_id
    }

    /// Appends `msg` as one MAVLink 2 frame to `out`.
    pub fn push<D: MessageData, const N: usize>(
        &mut self,
        msg: &D,
        out: &mut heapless::Vec<u8, N>,
    ) -> Result<(), OutboxFull> {
        let mut payload = [0u8; MAX_PAYLOAD_LEN];
        // `ser` panics on a buffer shorter than the message; none is longer than 255.
        let len = msg.ser(MavlinkVersion::V2, &mut payload);
        self.push_raw(D::ID, D::EXTRA_CRC, &payload[..len], out)
    }

    /// Appends a frame for an already serialised payload (for fields the
    /// typed messages cannot hold, such as an unknown command id in COMMAND_ACK).
    pub fn push_raw<const N: usize>(
        &mut self,
        message_id: u32,
        extra_crc: u8,
        payload: &[u8],
        out: &mut heapless::Vec<u8, N>,
    ) -> Result<(), OutboxFull> {
        let mut len = payload.len().min(MAX_PAYLOAD_LEN);
        // MAVLink 2 drops trailing zeros, keeping at least one byte.
        while len > 1 && payload[len - 1] == 0 {
            len -= 1;
        }
        let payload = &payload[..len];
        let signed = self.signing.is_some();
        let total = V2_HEADER_LEN + len + CRC_LEN + if signed { SIGNATURE_LEN } else { 0 };
        if out.capacity() - out.len() < total {
            return Err(OutboxFull);
        }
        let id = message_id.to_le_bytes();
        let header = [
            STX_V2,
            len as u8,
            if signed { IFLAG_SIGNED } else { 0 },
            0,
            self.sequence,
            self.system_id,
            self.component_id,
            id[0],
            id[1],
            id[2],
        ];
        let start = out.len();
        // Capacity was checked above, so neither extend can fail.
        out.extend_from_slice(&header).map_err(|_| OutboxFull)?;
        out.extend_from_slice(payload).map_err(|_| OutboxFull)?;
        let crc = calculate_crc(&out[start + 1..], extra_crc);
        out.extend_from_slice(&crc.to_le_bytes())
            .map_err(|_| OutboxFull)?;
        if let Some((key, ts)) = self.signing.as_mut() {
            // A new timestamp for every frame: the stream must grow.
            *ts = ts.saturating_add(1).min((1 << 48) - 1);
            out.push(key.link_id).map_err(|_| OutboxFull)?;
            out.extend_from_slice(&ts.to_le_bytes()[..6])
                .map_err(|_| OutboxFull)?;
            let value = signing::signature(&key.secret, &out[start..]);
            out.extend_from_slice(&value).map_err(|_| OutboxFull)?;
        }
        self.sequence = self.sequence.wrapping_add(1);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{MavAutopilot, MavModeFlag, MavState, MavType, HEARTBEAT_DATA};
    use proptest::prelude::*;

    fn heartbeat() -> HEARTBEAT_DATA {
        HEARTBEAT_DATA {
            custom_mode: 0x0006_0000,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            system_status: MavState::MAV_STATE_STANDBY,
            mavlink_version: 3,
        }
    }

    fn frames(buf: &[u8]) -> (heapless::Vec<u32, 16>, RxCounters) {
        let mut ids = heapless::Vec::new();
        let mut rx = RxCounters::default();
        let mut it = Frames::new(buf);
        for f in it.by_ref() {
            match f {
                Ok(f) => {
                    rx.frames += 1;
                    let _ = ids.push(f.message_id);
                }
                Err(e) => rx.count(e),
            }
        }
        rx.garbage_bytes = it.garbage_bytes();
        (ids, rx)
    }

    #[test]
    fn heartbeat_bytes_are_exact() {
        let mut out = heapless::Vec::<u8, 64>::new();
        Encoder::new(1, 1).push(&heartbeat(), &mut out).unwrap();
        // pymavlink 2.4.50's encoding of the same heartbeat, checksum included:
        // MAVLink_heartbeat_message(2, 12, 1, 0x60000, 3, 3).pack(MAVLink(None, 1, 1)).
        let expected: [u8; 21] = [
            0xFD, 9, 0, 0, 0, 1, 1, 0, 0, 0, 0, 0, 6, 0, 2, 12, 1, 3, 3, 185, 48,
        ];
        assert_eq!(out.as_slice(), &expected);
        let f = Frames::new(&out).next().unwrap().unwrap();
        assert_eq!((f.system_id, f.component_id, f.message_id), (1, 1, 0));
        match f.decode().unwrap() {
            MavMessage::HEARTBEAT(h) => assert_eq!(h, heartbeat()),
            other => panic!("decoded {other:?}"),
        }
    }

    #[test]
    fn trailing_zeros_are_truncated_and_restored() {
        let mut hb = heartbeat();
        hb.mavlink_version = 0;
        hb.system_status = MavState::MAV_STATE_UNINIT;
        let mut out = heapless::Vec::<u8, 64>::new();
        Encoder::new(1, 1).push(&hb, &mut out).unwrap();
        assert_eq!(out[1], 7, "two trailing zero bytes dropped");
        match Frames::new(&out).next().unwrap().unwrap().decode().unwrap() {
            MavMessage::HEARTBEAT(h) => assert_eq!(h, hb),
            other => panic!("decoded {other:?}"),
        }
    }

    #[test]
    fn a_corrupted_frame_is_one_crc_error_and_its_neighbour_survives() {
        let mut out = heapless::Vec::<u8, 128>::new();
        let mut enc = Encoder::new(1, 1);
        enc.push(&heartbeat(), &mut out).unwrap();
        enc.push(&heartbeat(), &mut out).unwrap();
        out[12] ^= 0x40;
        let (ids, rx) = frames(&out);
        assert_eq!(ids.len(), 1);
        assert_eq!(rx.crc_errors, 1);
        assert_eq!(rx.garbage_bytes, 21);
    }

    #[test]
    fn unknown_ids_truncation_and_noise_are_counted() {
        let mut out = heapless::Vec::<u8, 64>::new();
        Encoder::new(1, 1)
            .push_raw(0xABCDE, 0, &[1, 2, 3], &mut out)
            .unwrap();
        let (ids, rx) = frames(&out);
        assert!(ids.is_empty());
        assert_eq!(rx.unknown_messages, 1);

        let mut out = heapless::Vec::<u8, 64>::new();
        Encoder::new(1, 1).push(&heartbeat(), &mut out).unwrap();
        let (ids, rx) = frames(&out[..15]);
        assert!(ids.is_empty());
        assert_eq!(rx.truncated, 1);

        let (ids, rx) = frames(&[0, 1, 2, 3]);
        assert!(ids.is_empty());
        assert_eq!(rx.garbage_bytes, 4);
    }

    #[test]
    fn full_outbox_hands_back_an_error() {
        let mut out = heapless::Vec::<u8, 20>::new();
        assert_eq!(
            Encoder::new(1, 1).push(&heartbeat(), &mut out),
            Err(OutboxFull)
        );
        assert!(out.is_empty());
    }

    #[test]
    fn signing_refusals_are_counted_by_cause_and_dropped() {
        let mut rx = RxCounters::default();
        for e in [
            SignatureError::Unsigned,
            SignatureError::Bad,
            SignatureError::TooManyStreams,
            SignatureError::Replayed,
            SignatureError::Replayed,
        ] {
            rx.count_refused(e);
        }
        assert_eq!((rx.unsigned, rx.bad_signatures, rx.replayed), (1, 2, 2));
        assert_eq!(rx.dropped(), 5);
    }

    proptest! {
        #[test]
        fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
            let (_, rx) = frames(&bytes);
            prop_assert!(rx.garbage_bytes <= bytes.len() as u64);
        }

        #[test]
        fn mutated_frames_never_panic(flips in proptest::collection::vec((0usize..42, any::<u8>()), 1..6)) {
            let mut out = heapless::Vec::<u8, 64>::new();
            let mut enc = Encoder::new(1, 1);
            enc.push(&heartbeat(), &mut out).unwrap();
            enc.push(&heartbeat(), &mut out).unwrap();
            for (i, b) in flips {
                if let Some(x) = out.get_mut(i) {
                    *x ^= b;
                }
            }
            for f in Frames::new(&out).flatten() {
                let _ = f.decode();
            }
        }
    }
}
