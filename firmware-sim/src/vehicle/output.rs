//! How a frame leaves for one peer: with the peer's own sequence numbers
//! ([`crate::peers::Peer::autopilot`]), signed on the vehicle's clock when
//! it has a key (`signing.rs`), counted, and, for a reply, within the
//! peer's reply budget, so that a flood of requests is not amplified.

use runtime::link::mavlink::MessageData;
use runtime::link::{Encoder, OutboxFull};

use super::{Datagram, Vehicle};

/// Which of the vehicle's components a frame is from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Sender {
    /// The autopilot, component 1.
    Autopilot,
    /// The camera, component 100.
    Camera,
}

impl Vehicle {
    /// Appends to `out` the frame `write` makes with `peer`'s encoder for
    /// `from`: the one way a frame leaves, signed on the vehicle's clock
    /// when it has a key, counted as sent (or as an overflow when the
    /// datagram is full).
    pub(super) fn send_frame(
        &mut self,
        peer: usize,
        from: Sender,
        out: &mut Datagram,
        write: impl FnOnce(&mut Encoder, &mut Datagram) -> Result<(), OutboxFull>,
    ) {
        let p = self.peers.get_mut(peer);
        let enc = match from {
            Sender::Autopilot => &mut p.autopilot,
            Sender::Camera => &mut p.camera,
        };
        if let Some(s) = self.signing.as_ref() {
            s.stamp(self.time_ms, enc);
        }
        let written = write(enc, out);
        if let Some(s) = self.signing.as_mut() {
            s.signed(enc);
        }
        match written {
            Ok(()) => self.counters.frames_sent += 1,
            Err(OutboxFull) => self.counters.tx_overflow += 1,
        }
    }

    /// Appends `msg` to `out` as the autopilot's frame to `peer`.
    pub(super) fn push_to<D: MessageData>(&mut self, peer: usize, msg: &D, out: &mut Datagram) {
        self.send_frame(peer, Sender::Autopilot, out, |enc, out| enc.push(msg, out));
    }

    /// A reply to `peer`, within its reply budget: past it the frame is
    /// dropped and counted, so a request flood is not amplified.
    pub(super) fn reply_to<D: MessageData>(&mut self, peer: usize, msg: &D, out: &mut Datagram) {
        let before = out.len();
        self.push_to(peer, msg, out);
        self.charge(peer, before, out);
    }

    /// Charges what `out` grew by since `before` to `peer`'s reply budget;
    /// past it the frame is taken back out and counted.
    pub(super) fn charge(&mut self, peer: usize, before: usize, out: &mut Datagram) {
        let n = u32::try_from(out.len().saturating_sub(before)).unwrap_or(u32::MAX);
        let p = self.peers.get_mut(peer);
        if n > p.credit {
            out.truncate(before);
            self.counters.frames_sent = self.counters.frames_sent.saturating_sub(1);
            self.counters.replies_limited += 1;
        } else {
            p.credit -= n;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::harness::*;
    use runtime::link::mavlink::dialects::common::PARAM_REQUEST_LIST_DATA;

    #[test]
    fn a_request_flood_is_not_amplified() {
        let mut b = Harness::new(false);
        let list = PARAM_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
        };
        let one = b.frame(GCS, &list);
        let (mut sent_in, mut sent_out) = (0usize, 0usize);
        for _ in 0..2000 {
            let mut reply = Datagram::new();
            b.v.on_datagram(addr(GCS), &one, &mut reply);
            sent_in += one.len();
            sent_out += reply.len();
        }
        // Unlimited, each request would get 11 PARAM_VALUEs (~30x).
        let bound = REPLY_BYTES_PER_BYTE_IN_FOR_TESTS * sent_in + 4096;
        assert!(sent_out <= bound, "{sent_out} bytes out for {sent_in} in");
        assert!(b.v.counters().replies_limited > 0);
    }

    const REPLY_BYTES_PER_BYTE_IN_FOR_TESTS: usize = crate::peers::REPLY_BYTES_PER_BYTE_IN as usize;
}
