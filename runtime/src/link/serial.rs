//! MAVLink over a serial line: a byte stream cut into frames.
//!
//! A UART has no datagrams. Bytes arrive one at a time, a frame may be split
//! anywhere, and noise may sit between frames. [`SerialFramer`] collects
//! bytes until the candidate frame at the front is as long as its header
//! says, checks it exactly as [`Frames`](super::Frames) checks a datagram
//! (length, dialect, checksum with CRC_EXTRA), and hands each good frame on
//! by itself: one frame is one datagram for
//! [`Firmware::on_datagram`](super::Firmware::on_datagram), or for a UDP
//! socket on the far side of a serial-to-UDP bridge.
//!
//! After a bad candidate it resumes one byte later, so a good frame that
//! starts inside a false start (a noise byte that looked like a start
//! marker) is still found once its bytes have arrived. The buffer holds one
//! largest frame ([`MAX_FRAME_LEN`]): a candidate is decided the moment it
//! is complete, so it never needs more.

use crate::link::frame::{candidate, declared_len, RxCounters, MAX_FRAME_LEN, STX_V1, STX_V2};

/// Bytes needed before a candidate's total length is known: the start
/// marker, the payload length and (MAVLink 2) the incompatibility flags.
const LENGTH_KNOWN: usize = 3;

/// Cuts a received byte stream into checked MAVLink frames.
#[derive(Clone, Debug)]
pub struct SerialFramer {
    buf: [u8; MAX_FRAME_LEN],
    len: usize,
    /// Bytes at the front that still belong to the last bad candidate's
    /// declared span: a start marker there is counted as garbage, not as
    /// another bad frame (as [`Frames`](super::Frames) does).
    bad_left: usize,
    rx: RxCounters,
}

impl Default for SerialFramer {
    fn default() -> SerialFramer {
        SerialFramer::new()
    }
}

impl SerialFramer {
    /// An empty framer.
    pub const fn new() -> SerialFramer {
        SerialFramer {
            buf: [0; MAX_FRAME_LEN],
            len: 0,
            bad_left: 0,
            rx: RxCounters {
                frames: 0,
                crc_errors: 0,
                unknown_messages: 0,
                unsupported_flags: 0,
                truncated: 0,
                garbage_bytes: 0,
                malformed: 0,
                ignored: 0,
                unsigned: 0,
                bad_signatures: 0,
                replayed: 0,
            },
        }
    }

    /// What the line carried so far: good frames, dropped candidates by
    /// reason, and bytes that belonged to no good frame. Frames are never
    /// truncated here: a partial frame simply waits for its bytes.
    pub fn counters(&self) -> &RxCounters {
        &self.rx
    }

    /// Bytes waiting for the rest of their frame.
    pub fn pending(&self) -> usize {
        self.len
    }

    /// Takes one received byte; calls `frame` with every frame it completes
    /// (none, usually one, and more only after a false start held good
    /// frames back).
    pub fn push(&mut self, byte: u8, mut frame: impl FnMut(&[u8])) {
        if self.len == 0 && byte != STX_V2 && byte != STX_V1 {
            // Between frames: noise. The common case, kept short.
            self.rx.garbage_bytes = self.rx.garbage_bytes.saturating_add(1);
            return;
        }
        match self.buf.get_mut(self.len) {
            Some(slot) => {
                *slot = byte;
                self.len += 1;
            }
            None => {
                // Unreachable (a candidate is decided when it is complete,
                // and none is longer than the buffer), but a byte stream
                // must never panic: drop what is held and start over.
                self.rx.garbage_bytes = self.rx.garbage_bytes.saturating_add(self.len as u64);
                self.len = 0;
                self.bad_left = 0;
                return;
            }
        }
        self.settle(&mut frame);
    }

    /// [`push`](Self::push) for each byte of `bytes`.
    pub fn feed(&mut self, bytes: &[u8], mut frame: impl FnMut(&[u8])) {
        for &b in bytes {
            self.push(b, &mut frame);
        }
    }

    /// Decides every complete candidate at the front of the buffer.
    fn settle(&mut self, frame: &mut impl FnMut(&[u8])) {
        loop {
            let start = self.buf[..self.len]
                .iter()
                .position(|&b| b == STX_V2 || b == STX_V1)
                .unwrap_or(self.len);
            self.rx.garbage_bytes = self.rx.garbage_bytes.saturating_add(start as u64);
            self.drop_front(start);
            if self.len < LENGTH_KNOWN {
                return;
            }
            let total = declared_len(&self.buf[..self.len]);
            let Some(held) = self.buf.get(..total).filter(|_| total <= self.len) else {
                return;
            };
            match candidate(held) {
                Ok(_) => {
                    self.rx.frames = self.rx.frames.saturating_add(1);
                    frame(held);
                    self.drop_front(total);
                }
                Err(e) => {
                    if self.bad_left == 0 {
                        self.rx.count(e);
                        self.bad_left = total;
                    }
                    self.rx.garbage_bytes = self.rx.garbage_bytes.saturating_add(1);
                    self.drop_front(1);
                }
            }
        }
    }

    fn drop_front(&mut self, n: usize) {
        let n = n.min(self.len);
        self.buf.copy_within(n..self.len, 0);
        self.len -= n;
        self.bad_left = self.bad_left.saturating_sub(n);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::frame::{Encoder, Frames};
    use crate::link::Outbox;
    use mavlink::dialects::common::{
        MavAutopilot, MavModeFlag, MavState, MavType, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA,
    };
    use proptest::prelude::*;

    fn heartbeat() -> HEARTBEAT_DATA {
        HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_STANDBY,
            mavlink_version: 3,
        }
    }

    fn position(t: u32) -> LOCAL_POSITION_NED_DATA {
        LOCAL_POSITION_NED_DATA {
            time_boot_ms: t,
            x: 1.5,
            y: -2.0,
            z: -30.0,
            ..Default::default()
        }
    }

    /// `n` encoded frames, alternating heartbeat and position, and where each one ends.
    fn stream(n: usize) -> (std::vec::Vec<u8>, std::vec::Vec<std::vec::Vec<u8>>) {
        let mut enc = Encoder::new(1, 1);
        let mut all = std::vec::Vec::new();
        let mut frames = std::vec::Vec::new();
        for k in 0..n {
            let mut out = Outbox::new();
            if k % 2 == 0 {
                enc.push(&heartbeat(), &mut out).unwrap();
            } else {
                enc.push(&position(k as u32), &mut out).unwrap();
            }
            all.extend_from_slice(&out);
            frames.push(out.to_vec());
        }
        (all, frames)
    }

    fn collect(framer: &mut SerialFramer, bytes: &[u8]) -> std::vec::Vec<std::vec::Vec<u8>> {
        let mut got = std::vec::Vec::new();
        framer.feed(bytes, |f| got.push(f.to_vec()));
        got
    }

    #[test]
    fn frames_split_byte_by_byte_come_out_whole_and_checked() {
        let (bytes, frames) = stream(6);
        let mut framer = SerialFramer::new();
        let got = collect(&mut framer, &bytes);
        assert_eq!(got, frames);
        for f in &got {
            assert!(matches!(Frames::new(f).next(), Some(Ok(_))));
        }
        assert_eq!(framer.counters().frames, 6);
        assert_eq!(framer.counters().garbage_bytes, 0);
        assert_eq!(framer.pending(), 0);
    }

    #[test]
    fn noise_between_frames_is_counted_and_dropped() {
        let (_, frames) = stream(2);
        let mut bytes = b"hello".to_vec();
        bytes.extend_from_slice(&frames[0]);
        bytes.extend_from_slice(&[0u8; 7]);
        bytes.extend_from_slice(&frames[1]);
        let mut framer = SerialFramer::new();
        assert_eq!(collect(&mut framer, &bytes), frames);
        assert_eq!(framer.counters().garbage_bytes, 12);
        assert_eq!(framer.counters().dropped(), 0);
    }

    /// A noise byte that looks like a start marker claims the good frame
    /// behind it; once the false candidate is complete and fails its
    /// checksum, the good frame inside it is found.
    #[test]
    fn a_false_start_does_not_swallow_the_frame_behind_it() {
        let (_, frames) = stream(3);
        let mut bytes = vec![STX_V2, 40, 0];
        for f in &frames {
            bytes.extend_from_slice(f);
        }
        let mut framer = SerialFramer::new();
        let got = collect(&mut framer, &bytes);
        assert_eq!(got, frames);
        assert_eq!(
            framer.counters().crc_errors + framer.counters().unknown_messages,
            1
        );
        assert_eq!(framer.counters().garbage_bytes, 3);
    }

    #[test]
    fn a_corrupted_frame_is_refused_and_the_next_one_kept() {
        let (_, frames) = stream(2);
        let mut bad = frames[0].clone();
        bad[12] ^= 0x40;
        let mut bytes = bad.clone();
        bytes.extend_from_slice(&frames[1]);
        let mut framer = SerialFramer::new();
        assert_eq!(collect(&mut framer, &bytes), vec![frames[1].clone()]);
        assert_eq!(framer.counters().crc_errors, 1);
        assert_eq!(framer.counters().garbage_bytes, bad.len() as u64);
    }

    #[test]
    fn a_partial_frame_waits_for_its_bytes() {
        let (bytes, frames) = stream(1);
        let mut framer = SerialFramer::new();
        let (head, tail) = bytes.split_at(bytes.len() - 1);
        assert!(collect(&mut framer, head).is_empty());
        assert_eq!(framer.pending(), head.len());
        assert_eq!(collect(&mut framer, tail), frames);
    }

    proptest! {
        /// Good frames with noise around them (noise without start markers,
        /// so none of it can begin a candidate) all come out, in order, at
        /// any split of the stream; every noise byte is counted.
        #[test]
        fn every_frame_survives_any_noise_and_any_split(
            n in 1usize..12,
            noise in proptest::collection::vec(
                proptest::collection::vec(any::<u8>().prop_filter("no start marker", |b| *b != STX_V1 && *b != STX_V2), 0..20),
                12,
            ),
            chunk in 1usize..64,
        ) {
            let (_, frames) = stream(n);
            let mut bytes = std::vec::Vec::new();
            let mut noise_bytes = 0;
            for (f, junk) in frames.iter().zip(&noise) {
                bytes.extend_from_slice(junk);
                noise_bytes += junk.len();
                bytes.extend_from_slice(f);
            }
            let mut framer = SerialFramer::new();
            let mut got = std::vec::Vec::new();
            for piece in bytes.chunks(chunk) {
                framer.feed(piece, |f| got.push(f.to_vec()));
            }
            prop_assert_eq!(got, frames);
            prop_assert_eq!(framer.counters().garbage_bytes, noise_bytes as u64);
        }

        /// Whatever arrives, the framer never panics, never holds more than
        /// one frame's worth, and only hands on frames that check.
        #[test]
        fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..2000)) {
            let mut framer = SerialFramer::new();
            let mut bad = 0;
            framer.feed(&bytes, |f| {
                if !matches!(Frames::new(f).next(), Some(Ok(_))) {
                    bad += 1;
                }
            });
            prop_assert_eq!(bad, 0);
            prop_assert!(framer.pending() <= MAX_FRAME_LEN);
        }
    }
}
