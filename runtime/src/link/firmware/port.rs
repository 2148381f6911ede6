//! The firmware's sending side ([`Port`]): the one route that every frame
//! out and every count takes.
//!
//! The firmware's services (the parameter client, the fence download, the
//! command sender) each take `&mut Port` and the call's [`Outbox`]. They
//! send their own messages and count their own work in the firmware's one
//! [`FirmwareCounters`], and they never borrow the firmware that holds
//! them, so the firmware can hand a service its port field beside it.

use mavlink::MessageData;

use super::{FirmwareCounters, Outbox};
use crate::link::frame::Encoder;

/// The encoder every frame goes out through, and the counters everything
/// the firmware does is counted in.
#[derive(Clone, Debug)]
pub(crate) struct Port {
    /// The firmware's own system and component: it numbers every frame and,
    /// with a key, signs it.
    pub(crate) enc: Encoder,
    /// What happened so far.
    pub(crate) counters: FirmwareCounters,
}

impl Port {
    /// A port sending through `enc`, nothing counted yet.
    pub(crate) fn new(enc: Encoder) -> Port {
        Port {
            enc,
            counters: FirmwareCounters::default(),
        }
    }

    /// Appends `msg` to `out`, counted as sent, or as an overflow when the
    /// outbox has no room for it (the frame is then dropped, not sent late).
    pub(crate) fn send<D: MessageData>(&mut self, msg: &D, out: &mut Outbox) {
        match self.enc.push(msg, out) {
            Ok(()) => self.counters.frames_sent += 1,
            Err(_) => self.counters.tx_overflow += 1,
        }
    }
}
