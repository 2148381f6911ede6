//! MAVLink 2 message signing: a 48-bit SHA-256 signature of each frame
//! under a shared 32-byte secret, with a timestamp that must grow on every
//! stream, so a frame cannot be forged or replayed.
//!
//! The signature is the first six bytes of SHA-256 over the secret, the
//! frame from its start marker through its checksum, the link id and the
//! 48-bit timestamp (units of 10 µs since 2015-01-01), as the MAVLink 2
//! signing specification and rust-mavlink's `signing` feature compute it
//! (checked against pymavlink in `tests/pymavlink.rs`). SHA-256 is
//! the `sha2` crate, without `std`.
//!
//! The firmware has no real-time clock: its own timestamps start at 0 and
//! move to just above the newest timestamp it has verified from the
//! vehicle, so a peer's "no new stream more than a minute older than the
//! newest" rule accepts them once the vehicle has spoken signed.

use sha2::{Digest, Sha256};

use crate::limits::MAX_SIGNING_STREAMS;
use crate::link::frame::RawFrame;

/// A frame's signature block: link id, timestamp, signature.
pub const SIGNATURE_LEN: usize = 13;
/// Bytes of the signature value.
pub const SIGNATURE_VALUE_LEN: usize = 6;
/// A new stream may start at most this far (10 µs units: one minute) below
/// the newest timestamp seen, as the specification asks.
const NEW_STREAM_WINDOW: u64 = 60 * 100_000;

/// The shared secret and this end's link id (from the firmware's
/// configuration: `tfdqn sitl firmware --signing-key-file`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct SigningKey {
    /// The 32-byte secret both ends hold.
    pub secret: [u8; 32],
    /// The link id this end signs with.
    pub link_id: u8,
}

/// The signature block of a received signed frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Signature<'a> {
    /// The sender's link id.
    pub link_id: u8,
    /// The sender's timestamp, 10 µs units since 2015-01-01.
    pub timestamp: u64,
    /// The signature as received.
    pub value: [u8; SIGNATURE_VALUE_LEN],
    /// What it signs: the frame from its start marker through the
    /// timestamp (everything but the value).
    pub signed_bytes: &'a [u8],
}

/// The signature of `signed_bytes` (a frame through its timestamp) under `secret`.
pub fn signature(secret: &[u8; 32], signed_bytes: &[u8]) -> [u8; SIGNATURE_VALUE_LEN] {
    let mut h = Sha256::new();
    h.update(secret);
    h.update(signed_bytes);
    let digest = h.finalize();
    let mut value = [0u8; SIGNATURE_VALUE_LEN];
    value.copy_from_slice(&digest[..SIGNATURE_VALUE_LEN]);
    value
}

/// Why a frame was refused when signing is on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SignatureError {
    /// The frame is not signed (or is MAVLink 1, which cannot be).
    Unsigned,
    /// The signature does not match the secret.
    Bad,
    /// The timestamp is not newer than the stream's last one (a replay),
    /// or a new stream starts more than a minute in the past.
    Replayed,
    /// More streams than [`MAX_SIGNING_STREAMS`] (link, system, component).
    TooManyStreams,
}

/// Checks received frames: signature, then the stream's timestamp.
#[derive(Clone, Debug)]
pub struct Verifier {
    secret: [u8; 32],
    /// Newest timestamp per (link id, system, component).
    streams: heapless::Vec<((u8, u8, u8), u64), MAX_SIGNING_STREAMS>,
    newest: u64,
}

impl Verifier {
    /// A verifier for `key`'s secret.
    pub fn new(key: &SigningKey) -> Verifier {
        Verifier {
            secret: key.secret,
            streams: heapless::Vec::new(),
            newest: 0,
        }
    }

    /// The newest timestamp verified so far.
    pub fn newest(&self) -> u64 {
        self.newest
    }

    /// Accepts `frame` if it is signed with the secret and newer than its
    /// stream's last frame; only then is the stream's timestamp advanced.
    pub fn check(&mut self, frame: &RawFrame<'_>) -> Result<(), SignatureError> {
        let sig = frame.signature.ok_or(SignatureError::Unsigned)?;
        if signature(&self.secret, sig.signed_bytes) != sig.value {
            return Err(SignatureError::Bad);
        }
        let key = (sig.link_id, frame.system_id, frame.component_id);
        match self.streams.iter_mut().find(|(k, _)| *k == key) {
            Some((_, last)) if sig.timestamp <= *last => return Err(SignatureError::Replayed),
            Some((_, last)) => *last = sig.timestamp,
            None if sig.timestamp.saturating_add(NEW_STREAM_WINDOW) < self.newest => {
                return Err(SignatureError::Replayed)
            }
            None => self
                .streams
                .push((key, sig.timestamp))
                .map_err(|_| SignatureError::TooManyStreams)?,
        }
        self.newest = self.newest.max(sig.timestamp);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::frame::{Encoder, Frames};
    use crate::link::Outbox;
    use mavlink::dialects::common::{MavAutopilot, MavModeFlag, MavState, MavType, HEARTBEAT_DATA};

    const KEY: SigningKey = SigningKey {
        secret: [7; 32],
        link_id: 3,
    };

    fn heartbeat(enc: &mut Encoder) -> Outbox {
        let mut out = Outbox::new();
        let hb = HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_STANDBY,
            mavlink_version: 3,
        };
        enc.push(&hb, &mut out).unwrap();
        out
    }

    fn check(v: &mut Verifier, bytes: &[u8]) -> Result<(), SignatureError> {
        let frame = Frames::new(bytes).next().unwrap().unwrap();
        v.check(&frame)
    }

    #[test]
    fn signed_frames_verify_once_and_in_order() {
        let mut enc = Encoder::new(1, 1);
        enc.sign_with(KEY);
        let (a, b) = (heartbeat(&mut enc), heartbeat(&mut enc));
        let mut v = Verifier::new(&KEY);
        assert_eq!(check(&mut v, &a), Ok(()));
        assert_eq!(check(&mut v, &a), Err(SignatureError::Replayed), "a replay");
        assert_eq!(check(&mut v, &b), Ok(()));
        assert_eq!(v.newest(), 2);
        assert_eq!(enc.signing_time(), Some(2));
        assert_eq!(Encoder::new(1, 1).signing_time(), None);
    }

    #[test]
    fn unsigned_forged_and_foreign_key_frames_are_refused() {
        let mut v = Verifier::new(&KEY);
        assert_eq!(
            check(&mut v, &heartbeat(&mut Encoder::new(1, 1))),
            Err(SignatureError::Unsigned)
        );
        let mut other = Encoder::new(1, 1);
        other.sign_with(SigningKey {
            secret: [8; 32],
            link_id: 3,
        });
        assert_eq!(
            check(&mut v, &heartbeat(&mut other)),
            Err(SignatureError::Bad)
        );
        // The signature is outside the checksum: a flipped byte there still
        // passes the frame check and must fail here.
        let mut enc = Encoder::new(1, 1);
        enc.sign_with(KEY);
        let mut forged = heartbeat(&mut enc);
        let last = forged.len() - 1;
        forged[last] ^= 1;
        assert_eq!(check(&mut v, &forged), Err(SignatureError::Bad));
    }

    #[test]
    fn a_new_stream_from_more_than_a_minute_ago_is_refused() {
        let mut v = Verifier::new(&KEY);
        let mut late = Encoder::new(1, 1);
        late.sign_with(KEY);
        late.advance_signing_time(NEW_STREAM_WINDOW * 3);
        assert_eq!(check(&mut v, &heartbeat(&mut late)), Ok(()));
        let mut old = Encoder::new(1, 2);
        old.sign_with(KEY);
        assert_eq!(
            check(&mut v, &heartbeat(&mut old)),
            Err(SignatureError::Replayed)
        );
    }
}
