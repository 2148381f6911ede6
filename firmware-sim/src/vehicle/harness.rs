//! The unit tests' one bench, shared by every service's tests (as smoltcp
//! keeps one harness for its per-concern tests): a vehicle on paper-n3, an
//! encoder per peer port (unsigned unless [`Harness::sign_as`]), a vehicle
//! that signs ([`Harness::signed`]), and the firmware armed and in offboard.

use std::net::SocketAddr;

use runtime::link::mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavFrame, MavMessage, MavResult, MavType, PositionTargetTypemask,
    COMMAND_LONG_DATA, HEARTBEAT_DATA, SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use runtime::link::mavlink::MessageData;
use runtime::link::{wire, Encoder, Frames, Outbox, SigningKey};
use world::Scenario;

use super::{Datagram, Outgoing, Vehicle, VehicleConfig};

pub(super) const FIRMWARE: u16 = 1000;
pub(super) const GCS: u16 = 2000;

/// The signing key of the tests' vehicle and of the peers that hold it.
pub(super) const KEY: SigningKey = SigningKey {
    secret: [0x3c; 32],
    link_id: 0,
};

/// The tests' signing epoch, as the socket loop would read it from the
/// wall clock: 2025-01-01 00:00 UTC, in 10 µs units since 2015-01-01.
pub(super) const EPOCH: u64 = 315_619_200 * 100_000;

pub(super) fn addr(port: u16) -> SocketAddr {
    SocketAddr::from(([127, 0, 0, 1], port))
}

/// A vehicle on paper-n3 and an encoder per peer port.
pub(super) struct Harness {
    pub(super) v: Vehicle,
    encoders: Vec<(u16, Encoder)>,
}

impl Harness {
    pub(super) fn new(lockstep: bool) -> Harness {
        Harness::flying_as(Scenario::load("paper-n3").unwrap(), lockstep)
    }

    pub(super) fn flying_as(scenario: Scenario, lockstep: bool) -> Harness {
        let cfg = VehicleConfig::new(scenario, vec![1, 2]);
        Harness {
            v: Vehicle::new(cfg, lockstep),
            encoders: Vec::new(),
        }
    }

    /// A vehicle on paper-n3 that signs with `key` from [`EPOCH`] and
    /// refuses what is not signed with it.
    pub(super) fn signed(key: SigningKey, lockstep: bool) -> Harness {
        let mut cfg = VehicleConfig::new(Scenario::load("paper-n3").unwrap(), vec![1, 2]);
        cfg.signing = Some(key);
        let mut v = Vehicle::new(cfg, lockstep);
        v.set_signing_epoch(EPOCH);
        Harness {
            v,
            encoders: Vec::new(),
        }
    }

    /// The encoder of the peer at `port` (component 191 for the firmware's
    /// port, 190 otherwise).
    pub(super) fn encoder(&mut self, port: u16) -> &mut Encoder {
        if !self.encoders.iter().any(|(p, _)| *p == port) {
            let component = if port == FIRMWARE { 191 } else { 190 };
            self.encoders.push((port, Encoder::new(255, component)));
        }
        &mut self
            .encoders
            .iter_mut()
            .find(|(p, _)| *p == port)
            .unwrap()
            .1
    }

    /// From now on the peer at `port` signs with `key`, its timestamps
    /// from 1 up (as the firmware's do).
    pub(super) fn sign_as(&mut self, port: u16, key: SigningKey) {
        self.encoder(port).sign_with(key);
    }

    /// `msg` from the peer at `port` (component 191 for the firmware's
    /// port, 190 otherwise); the decoded replies.
    pub(super) fn send<D: MessageData>(&mut self, port: u16, msg: &D) -> Vec<MavMessage> {
        let bytes = self.frame(port, msg);
        self.send_bytes(port, &bytes)
    }

    pub(super) fn frame<D: MessageData>(&mut self, port: u16, msg: &D) -> Vec<u8> {
        let mut out = Outbox::new();
        self.encoder(port).push(msg, &mut out).unwrap();
        out.to_vec()
    }

    pub(super) fn send_bytes(&mut self, port: u16, bytes: &[u8]) -> Vec<MavMessage> {
        decode(&self.reply_to(port, bytes))
    }

    /// The reply datagram to `bytes` from the peer at `port`, undecoded.
    pub(super) fn reply_to(&mut self, port: u16, bytes: &[u8]) -> Datagram {
        let mut reply = Datagram::new();
        self.v.on_datagram(addr(port), bytes, &mut reply);
        reply
    }

    pub(super) fn hello(&mut self, port: u16, mavtype: MavType) {
        let hb = HEARTBEAT_DATA {
            mavtype,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            ..HEARTBEAT_DATA::default()
        };
        self.send(port, &hb);
    }

    pub(super) fn command(
        &mut self,
        port: u16,
        command: MavCmd,
        params: [f32; 7],
    ) -> Vec<MavMessage> {
        let [param1, param2, param3, param4, param5, param6, param7] = params;
        let c = COMMAND_LONG_DATA {
            param1,
            param2,
            param3,
            param4,
            param5,
            param6,
            param7,
            command,
            target_system: 1,
            target_component: 1,
            confirmation: 0,
        };
        self.send(port, &c)
    }

    pub(super) fn result(&mut self, port: u16, command: MavCmd, params: [f32; 7]) -> MavResult {
        match self.command(port, command, params).first() {
            Some(MavMessage::COMMAND_ACK(a)) => a.result,
            other => panic!("no ack: {other:?}"),
        }
    }

    pub(super) fn setpoint(&mut self, port: u16, time_boot_ms: u32, ned: [f32; 3]) {
        let sp = SET_POSITION_TARGET_LOCAL_NED_DATA {
            time_boot_ms,
            x: ned[0],
            y: ned[1],
            z: ned[2],
            coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
            type_mask: PositionTargetTypemask::from_bits_truncate(wire::POSITION_ONLY_TYPE_MASK),
            target_system: 1,
            target_component: 1,
            ..SET_POSITION_TARGET_LOCAL_NED_DATA::default()
        };
        self.send(port, &sp);
    }

    /// One tick; each peer's telemetry.
    pub(super) fn tick(&mut self) -> Vec<(SocketAddr, Vec<MavMessage>)> {
        let out = self.tick_bytes();
        out.iter().map(|(a, d)| (*a, decode(d))).collect()
    }

    /// One tick; each peer's telemetry, undecoded.
    pub(super) fn tick_bytes(&mut self) -> Outgoing {
        let mut out = Outgoing::new();
        self.v.tick(&mut out);
        out
    }

    pub(super) fn here(&self) -> [f32; 3] {
        self.v.position_ned()
    }

    /// A takeoff from `port`, ticked until its climb is over (each tick
    /// answered with a hold, as the firmware streams them).
    pub(super) fn take_off(&mut self, port: u16) {
        assert_eq!(
            self.result(port, MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0; 7]),
            MavResult::MAV_RESULT_ACCEPTED
        );
        for _ in 0..1000 {
            if self.v.mode() != super::Mode::Takeoff {
                return;
            }
            let (t, here) = (self.v.time_ms(), self.here());
            self.setpoint(port, t, here);
            self.tick();
        }
        panic!("the takeoff's climb never ended");
    }
}

pub(super) fn decode(bytes: &[u8]) -> Vec<MavMessage> {
    Frames::new(bytes)
        .flatten()
        .filter_map(|f| f.decode().ok())
        .collect()
}

pub(super) const ARM: [f32; 7] = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
pub(super) const OFFBOARD: [f32; 7] = [1.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0];

/// The firmware (port FIRMWARE) armed, taken off (the climb flown) and in
/// offboard, as the firmware flies a PX4.
pub(super) fn flying(lockstep: bool) -> Harness {
    let mut b = Harness::new(lockstep);
    b.hello(FIRMWARE, MavType::MAV_TYPE_ONBOARD_CONTROLLER);
    assert_eq!(
        b.result(FIRMWARE, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM),
        MavResult::MAV_RESULT_ACCEPTED
    );
    b.take_off(FIRMWARE);
    let here = b.here();
    b.setpoint(FIRMWARE, 0, here);
    assert_eq!(
        b.result(FIRMWARE, MavCmd::MAV_CMD_DO_SET_MODE, OFFBOARD),
        MavResult::MAV_RESULT_ACCEPTED
    );
    b
}
