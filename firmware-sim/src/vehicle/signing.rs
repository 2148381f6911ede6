//! MAVLink 2 signing on the vehicle's side ([`VehicleConfig::signing`]):
//! with a key every frame the vehicle sends is signed with it, and a
//! received frame reaches the router only when it is signed with the key
//! and newer than its stream's last (the runtime's [`Verifier`], the one
//! the firmware checks with).
//!
//! # Nothing passes unsigned
//!
//! PX4 and ArduPilot let RADIO_STATUS through unsigned (a SiK radio injects
//! it without the key). This vehicle acts on no RADIO_STATUS, and a frame
//! let through would still register its sender as a peer (telemetry sent
//! to it, a slot in the table, reply budget), so with a key every frame,
//! HEARTBEAT included, must be signed: commands (COMMAND_LONG, COMMAND_INT,
//! DO_SET_MODE among them), parameters, setpoints, the fence download,
//! TIMESYNC, PING and shield reports alike. A refused frame has no effect:
//! it registers no peer, earns no reply budget, keeps no peer from
//! expiring, is never answered, and is only counted, by cause
//! ([`RxCounters::count_refused`]: `received.unsigned`,
//! `received.bad_signatures`, `received.replayed`).
//!
//! # Timestamps
//!
//! The core reads no clock. The socket loop hands it an epoch once, before
//! the first frame ([`Vehicle::set_signing_epoch`]: the wall clock in
//! MAVLink's units, 10 µs since 2015-01-01 UTC; tests pass a fixed one),
//! and each frame is stamped one above the largest of
//!
//! - the epoch plus the vehicle's boot time ([`Vehicle::time_ms`]),
//! - the last timestamp it signed with (one clock for every peer and both
//!   components, so each peer's stream grows even across its expiry and
//!   return), and
//! - the newest timestamp it has verified, as pymavlink and the MAVLink C
//!   library do: a peer whose clock is ahead, or that arrives after a
//!   lockstep vehicle has waited with its time standing still, then never
//!   sees the vehicle's first frame as a stream from more than a minute ago.
//!
//! The firmware's own rule (it starts at 0 and follows the newest timestamp
//! it has verified, `runtime::link::signing`) works against this: the
//! verifier holds a new stream only to the newest timestamp it has seen, so
//! the firmware's first frames pass while no peer with a clock of its own
//! has spoken, and from the vehicle's first frame on its timestamps are the
//! vehicle's.
//!
//! [`VehicleConfig::signing`]: super::VehicleConfig::signing
//! [`RxCounters::count_refused`]: runtime::link::RxCounters::count_refused

use runtime::link::{Encoder, RawFrame, SigningKey, Verifier};

use super::Vehicle;

/// Signing timestamps per millisecond (their unit is 10 µs).
const STAMPS_PER_MS: u64 = 100;

/// The vehicle's signing state: the verifier of received frames and the
/// clock of sent ones.
#[derive(Clone, Debug)]
pub(super) struct Signing {
    verifier: Verifier,
    /// The vehicle's boot, 10 µs units since 2015-01-01.
    epoch: u64,
    /// The newest timestamp it has signed with.
    last: u64,
}

impl Signing {
    pub(super) fn new(key: &SigningKey) -> Signing {
        Signing {
            verifier: Verifier::new(key),
            epoch: 0,
            last: 0,
        }
    }

    /// The next frame's timestamp at boot time `time_ms` is one above this.
    fn floor(&self, time_ms: u32) -> u64 {
        let now = self
            .epoch
            .saturating_add(u64::from(time_ms) * STAMPS_PER_MS);
        now.max(self.last).max(self.verifier.newest())
    }

    /// Before `enc` writes a frame at boot time `time_ms`: its timestamp
    /// moves up to the vehicle's clock.
    pub(super) fn stamp(&self, time_ms: u32, enc: &mut Encoder) {
        enc.advance_signing_time(self.floor(time_ms));
    }

    /// After `enc` wrote a frame: the clock moves to the timestamp it used.
    pub(super) fn signed(&mut self, enc: &Encoder) {
        if let Some(t) = enc.signing_time() {
            self.last = self.last.max(t);
        }
    }
}

impl Vehicle {
    /// Starts the signing clock at `epoch` (10 µs units since 2015-01-01
    /// UTC, the vehicle's boot): the socket loop's wall clock, once, before
    /// the first frame. Timestamps never go back, so a later call only
    /// moves them up. Without a key it does nothing.
    pub fn set_signing_epoch(&mut self, epoch: u64) {
        if let Some(s) = self.signing.as_mut() {
            s.epoch = s.epoch.max(epoch);
        }
    }

    /// Whether `frame` may be acted on: always without a key; with one,
    /// only when it is signed with the key and newer than its stream's
    /// last. A refused frame is counted by cause.
    pub(super) fn verified(&mut self, frame: &RawFrame<'_>) -> bool {
        let Some(s) = self.signing.as_mut() else {
            return true;
        };
        match s.verifier.check(frame) {
            Ok(()) => true,
            Err(e) => {
                self.counters.rx.count_refused(e);
                false
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::harness::*;
    use runtime::link::mavlink::dialects::common::{
        MavCmd, MavMessage, MavParamType, MavResult, MavType, PARAM_SET_DATA,
    };
    use runtime::link::Frames;

    const OTHER_KEY: SigningKey = SigningKey {
        secret: [0x3d; 32],
        link_id: 0,
    };

    fn param_set(value: f32) -> PARAM_SET_DATA {
        PARAM_SET_DATA {
            param_value: value,
            target_system: 1,
            target_component: 1,
            param_id: "COM_OF_LOSS_T".into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        }
    }

    /// Each frame of `datagram` verifies under [`KEY`]: its timestamps.
    fn verified_stamps(v: &mut Verifier, datagram: &[u8]) -> Vec<u64> {
        Frames::new(datagram)
            .map(|f| {
                let f = f.unwrap();
                assert_eq!(v.check(&f), Ok(()), "message {}", f.message_id);
                f.signature.unwrap().timestamp
            })
            .collect()
    }

    /// With a key, what a stranger without it sends does nothing: no ACK, no
    /// arming, no mode, no parameter, no setpoint, no peer; the same frames
    /// signed with the key fly the vehicle, and every reply is signed.
    #[test]
    fn unsigned_commands_parameters_and_setpoints_are_refused_signed_ones_accepted() {
        let mut b = Harness::signed(KEY, false);
        b.hello(FIRMWARE, MavType::MAV_TYPE_ONBOARD_CONTROLLER);
        let arm = b.command(FIRMWARE, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM);
        let param = b.send(FIRMWARE, &param_set(2.5));
        let here = b.here();
        b.setpoint(FIRMWARE, 0, here);
        let mode = b.command(FIRMWARE, MavCmd::MAV_CMD_DO_SET_MODE, OFFBOARD);
        assert!(arm.is_empty() && param.is_empty() && mode.is_empty());
        assert!(!b.v.armed() && !b.v.offboard());
        assert_eq!(b.v.cfg.offboard_loss_ms, 1000);
        assert!(
            b.v.peer_addrs().is_empty(),
            "a refused frame registers no peer"
        );
        assert!(b.tick().is_empty(), "so no telemetry goes to it");
        let c = b.v.counters();
        assert_eq!((c.rx.frames, c.rx.unsigned, c.rx.dropped()), (5, 5, 5));
        assert_eq!(
            c.commands_accepted + c.commands_refused + c.params_set + c.params_refused,
            0
        );
        assert_eq!(c.setpoints + c.setpoints_rejected, 0);

        b.sign_as(FIRMWARE, KEY);
        b.hello(FIRMWARE, MavType::MAV_TYPE_ONBOARD_CONTROLLER);
        let arm = b.frame(
            FIRMWARE,
            &runtime::link::mavlink::dialects::common::COMMAND_LONG_DATA {
                command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                param1: 1.0,
                target_system: 1,
                target_component: 1,
                ..Default::default()
            },
        );
        let ack = b.reply_to(FIRMWARE, &arm);
        let mut v = Verifier::new(&KEY);
        assert_eq!(verified_stamps(&mut v, &ack).len(), 1, "one signed ACK");
        assert!(b.v.armed());
        let param = b.send(FIRMWARE, &param_set(2.5));
        assert!(matches!(&param[..], [MavMessage::PARAM_VALUE(p)] if p.param_value == 2.5));
        assert_eq!(b.v.cfg.offboard_loss_ms, 2500);
        b.setpoint(FIRMWARE, 0, here);
        assert_eq!(
            b.result(FIRMWARE, MavCmd::MAV_CMD_DO_SET_MODE, OFFBOARD),
            MavResult::MAV_RESULT_ACCEPTED
        );
        assert!(b.v.offboard());
        let c = b.v.counters();
        assert_eq!((c.setpoints, c.rx.unsigned, c.rx.dropped()), (1, 5, 5));
        for (_, d) in b.tick_bytes() {
            assert!(!verified_stamps(&mut v, &d).is_empty());
        }
    }

    /// A frame signed with another secret, and a good frame sent again
    /// after a newer one, are refused and counted by cause.
    #[test]
    fn a_wrong_key_and_a_replay_are_refused() {
        let mut b = Harness::signed(KEY, false);
        b.sign_as(GCS, OTHER_KEY);
        assert!(b
            .command(GCS, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM)
            .is_empty());
        assert!(!b.v.armed());
        assert_eq!(b.v.counters().rx.bad_signatures, 1);

        b.sign_as(GCS, KEY);
        let arm = b.frame(
            GCS,
            &runtime::link::mavlink::dialects::common::COMMAND_LONG_DATA {
                command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                param1: 1.0,
                target_system: 1,
                target_component: 1,
                ..Default::default()
            },
        );
        assert!(
            matches!(&b.send_bytes(GCS, &arm)[..], [MavMessage::COMMAND_ACK(a)]
            if a.result == MavResult::MAV_RESULT_ACCEPTED)
        );
        assert_eq!(
            b.result(GCS, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [0.0; 7]),
            MavResult::MAV_RESULT_ACCEPTED
        );
        assert!(!b.v.armed());
        // The recorded arm command again: older than the stream's last.
        assert!(b.send_bytes(GCS, &arm).is_empty(), "no ACK to a replay");
        assert!(!b.v.armed());
        let c = b.v.counters();
        assert_eq!(
            (c.rx.bad_signatures, c.rx.replayed, c.rx.unsigned),
            (1, 1, 0)
        );
        assert_eq!(c.commands_accepted, 2);
    }

    /// The vehicle's timestamps start at the epoch, move with its boot time
    /// and grow with every frame, to every peer; a peer whose clock is
    /// ahead pulls them up. The firmware's own rule (from 1, then the
    /// vehicle's) passes while no peer with a clock has spoken.
    #[test]
    fn signing_timestamps_follow_the_epoch_the_boot_time_and_the_newest_verified() {
        let mut b = Harness::signed(KEY, false);
        // The firmware's first frame is stamped 1: a new stream, accepted.
        b.sign_as(FIRMWARE, KEY);
        b.hello(FIRMWARE, MavType::MAV_TYPE_ONBOARD_CONTROLLER);
        assert_eq!(b.v.peer_addrs(), [addr(FIRMWARE)]);
        let mut v = Verifier::new(&KEY);
        let mut last = EPOCH;
        for _ in 0..3 {
            for (_, d) in b.tick_bytes() {
                let now = EPOCH + u64::from(b.v.time_ms()) * STAMPS_PER_MS;
                for t in verified_stamps(&mut v, &d) {
                    assert!(t > last.max(now), "{t} after {last}, at {now}");
                    last = t;
                }
            }
        }
        // The epoch plus the boot time, and one step per frame of the tick.
        let boot = EPOCH + 300 * STAMPS_PER_MS;
        assert!((boot + 1..boot + 20).contains(&last), "{last} at {boot}");

        // A ground station an hour ahead: its first frame is a new stream,
        // and from it on the vehicle's timestamps are above its clock.
        let ahead = EPOCH + 3600 * 1000 * STAMPS_PER_MS;
        b.sign_as(GCS, KEY);
        b.encoder(GCS).advance_signing_time(ahead);
        b.hello(GCS, MavType::MAV_TYPE_GCS);
        for (_, d) in b.tick_bytes() {
            for t in verified_stamps(&mut v, &d) {
                assert!(t > ahead.max(last));
                last = t;
            }
        }
        // A firmware starting from 1 only now would be a stream from long
        // before the newest timestamp: refused, as the specification asks.
        b.sign_as(3000, KEY);
        b.hello(3000, MavType::MAV_TYPE_ONBOARD_CONTROLLER);
        assert_eq!(b.v.counters().rx.replayed, 1);
    }
}
