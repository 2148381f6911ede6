//! The simulated autopilot: the world model behind MAVLink 2, system 1.
//!
//! [`Vehicle`] is the protocol core: it is fed datagrams (with the sender's
//! address) and ticks, and produces datagrams, one per peer, with no socket
//! and no clock. [`serve`] runs it on a UDP socket under one of two clocks
//! ([`Clock`]).
//!
//! One tick of the vehicle is one tick of the world. Per tick it first flies
//! by its mode (offboard: one discrete move toward the pilot's setpoint, by
//! the world's rules; hold; land; return to launch), then advances its boot
//! time by `tick_ms` and sends each peer the tick's telemetry in one
//! datagram: HEARTBEAT when due (1 Hz, and at once on any change of arm
//! state or mode), SYS_STATUS, MISSION_CURRENT when due or when the fence
//! changed, the ground-station streams a PX4 sends (GLOBAL_POSITION_INT,
//! GPS_RAW_INT, ATTITUDE, EXTENDED_SYS_STATE, HOME_POSITION, SYSTEM_TIME;
//! not to the firmware), the camera's LANDING_TARGET, the `TRK_FENCE`
//! stamp, and LOCAL_POSITION_NED last. An episode starts when offboard is
//! first engaged and ends when the world says so (the vehicle then disarms)
//! or when the vehicle lands; it then resets the world with the next seed
//! and publishes the new fence.
//!
//! Every peer has its own streams, setpoint ordering, sequence numbers and
//! reply budget ([`crate::peers`]). In offboard only the peer that engaged
//! it (the pilot) flies the vehicle and answers lockstep ticks; other
//! peers' setpoints are refused and counted, so a ground station cannot
//! disturb the firmware's flight.
//!
//! Positions on the Earth come from the local frame through
//! [`runtime::link::wire::geo`] about a configurable origin (the arena's
//! south-west corner on the ground).
//!
//! The world's dynamics decide how a tick flies ([`world::dynamics`]). In
//! the discrete model (lockstep's default, for parity with `eval`) the
//! vehicle takes one move toward the setpoint and reports the tick's
//! displacement over the tick as its velocity. With a multicopter (the
//! default in real time) it hands the pilot's setpoint and velocity
//! feed-forward to [`World::fly`], and reports the body's velocity, the
//! attitude its acceleration needs, and its position estimate.
//!
//! # One file per service
//!
//! As PX4's `mavlink_receiver.cpp` routes each message to the service that
//! owns it, [`Vehicle::on_datagram`] registers the sender and `on_frame`
//! only routes; each service is an `impl Vehicle` block in its own file
//! (smoltcp's split of one type across files), and a service with state of
//! its own keeps it in its own struct, which an episode rebuilds.
//!
//! | File | What it owns |
//! |---|---|
//! | `mod.rs` | [`Vehicle`], its accessors, [`Vehicle::tick`], the router |
//! | `config.rs` | [`VehicleConfig`], [`GeoOrigin`], [`FenceFrames`], [`Clock`] |
//! | `counters.rs` | [`VehicleCounters`], one for every service |
//! | `commander.rs` | COMMAND_LONG and COMMAND_INT: acks, arming, takeoff, land, return to launch, modes, the offboard request |
//! | `offboard.rs` | setpoints, the lockstep answer, the shield reports (`ShieldReports`), the offboard-loss failsafe |
//! | `flight.rs` | [`Mode`]: flight by mode, touchdown, auto-disarm, the end of an episode |
//! | `telemetry.rs` | the message builders, HEARTBEAT to LANDING_TARGET |
//! | `streams.rs` | the per-tick scheduler, SET_MESSAGE_INTERVAL |
//! | `output.rs` | a frame out to one peer, the reply budget |
//! | `params.rs` | the parameter server |
//! | `mission.rs` | the fence over the mission protocol, and its id (`Fence`) |
//! | `handshake.rs` | AUTOPILOT_VERSION, TIMESYNC, PING, the MAVFTP refusal |
//! | `harness.rs` | the unit tests' bench (tests only) |
//!
//! The socket loop, [`serve`], is [`crate::vehicle_udp`]'s.

mod commander;
mod config;
mod counters;
mod flight;
mod handshake;
mod mission;
mod offboard;
mod output;
mod params;
mod streams;
mod telemetry;

use std::net::SocketAddr;

use runtime::link::mavlink::dialects::common::{
    MavMessage, MavSeverity, MavType, COMMAND_INT_DATA, COMMAND_LONG_DATA, HEARTBEAT_DATA,
};
use runtime::link::mavlink::MessageData;
use runtime::link::wire::{self, geo};
use runtime::link::{Frames, RawFrame};
use world::metrics::EpisodeMetrics;
use world::World;

pub use crate::peers::MAX_PEERS;
use crate::peers::{PeerKind, Peers};
pub use crate::vehicle_udp::{serve, ServeError, VehicleReport};
pub use config::{Clock, FenceFrames, GeoOrigin, VehicleConfig};
pub use counters::VehicleCounters;
pub use flight::Mode;
pub use handshake::PX4_VERSION;
use mission::Fence;
use offboard::ShieldReports;

/// Bytes of one outgoing datagram (a tick's telemetry, or a batch of replies).
pub const DATAGRAM_CAPACITY: usize = 8 * runtime::link::MAX_FRAME_LEN;

/// One outgoing datagram.
pub type Datagram = heapless::Vec<u8, DATAGRAM_CAPACITY>;

/// A tick's datagrams, one per peer.
pub type Outgoing = Vec<(SocketAddr, Datagram)>;

/// The simulated autopilot, without a socket.
#[derive(Debug)]
pub struct Vehicle {
    /// How it was set up; PARAM_SET writes its two PX4 parameters here
    /// ([`params`]).
    cfg: VehicleConfig,
    /// The local frame's origin on the Earth, for [`geo`].
    origin: geo::Origin,
    /// Whether the clock is lockstep: then LOCAL_POSITION_NED, the tick,
    /// goes to every peer every tick.
    lockstep: bool,
    /// The world it flies in, reset for each episode.
    world: World,
    /// The episode in flight (or the next), an index into the seeds.
    episode: usize,
    /// Metrics of every finished episode.
    results: Vec<EpisodeMetrics>,
    /// Vehicle boot time, milliseconds.
    time_ms: u32,
    /// Whether it is armed.
    armed: bool,
    /// Whether it is in the air.
    airborne: bool,
    /// Its flight mode.
    mode: Mode,
    /// Whether an episode is in flight: from offboard's first engagement
    /// to the world's end or a landing.
    started: bool,
    /// The tick that engaged offboard does not step the world
    /// ([`flight`]'s `fly_by_mode`).
    skip_step: bool,
    /// Offboard was engaged while the tick waited for its answer: that
    /// answer may already be the pilot's first decision (see
    /// `fly_by_mode`).
    engaged_mid_tick: bool,
    /// Whether every episode has been flown: the vehicle is powered off.
    finished: bool,
    /// The peer flying the vehicle in offboard: the last one that engaged it.
    pilot: Option<SocketAddr>,
    /// Every peer it talks to, with its own streams and setpoints
    /// ([`crate::peers`]).
    peers: Peers,
    /// Home (the episode's start), world frame east and north, metres.
    home: [f64; 2],
    /// Velocity, NED, m/s: a multicopter's, or the discrete vehicle's last
    /// displacement over the tick.
    velocity_ned: [f32; 3],
    /// Where a multicopter holds (set when a hold begins).
    hold_at: Option<[f32; 3]>,
    /// When COM_DISARM_LAND disarms it after a touchdown.
    disarm_at_ms: Option<u32>,
    /// The fence in force (its id), served by [`mission`].
    fence: Fence,
    /// The pilot's shield reports this episode ([`offboard`]).
    shield: ShieldReports,
    /// The tick the pilot's last setpoint answers.
    answer_ms: Option<u32>,
    /// The arm state or the mode may have changed: the next telemetry
    /// carries HEARTBEAT (and EXTENDED_SYS_STATE) at once.
    state_changed: bool,
    /// A STATUSTEXT for every peer with the next telemetry.
    statustext: Option<(MavSeverity, String)>,
    /// Whether the current lockstep tick has been answered ([`offboard`]).
    answered: bool,
    /// What happened, for link statistics.
    counters: VehicleCounters,
}

impl Vehicle {
    /// A vehicle on the ground, disarmed, its world reset for the first episode.
    pub fn new(cfg: VehicleConfig, lockstep: bool) -> Vehicle {
        let mut world = World::new(cfg.scenario.clone());
        if let Some(&seed) = cfg.seeds.first() {
            world.reset(seed);
        }
        let start = world.uav_position();
        let tick = cfg.tick_ms.max(1);
        Vehicle {
            origin: cfg.origin.e7(),
            lockstep,
            world,
            episode: 0,
            results: Vec::new(),
            time_ms: 0,
            armed: false,
            airborne: false,
            mode: Mode::Hold,
            started: false,
            skip_step: false,
            engaged_mid_tick: false,
            finished: cfg.seeds.is_empty(),
            pilot: None,
            peers: Peers::new(cfg.remote, tick),
            home: [start.x, start.y],
            velocity_ned: [0.0; 3],
            hold_at: None,
            disarm_at_ms: None,
            fence: Fence::new(),
            shield: ShieldReports::new(),
            answer_ms: None,
            state_changed: true,
            statustext: None,
            answered: false,
            counters: VehicleCounters::default(),
            cfg,
        }
    }

    /// Episode metrics so far, one per finished episode.
    pub fn results(&self) -> &[EpisodeMetrics] {
        &self.results
    }

    /// What happened so far.
    pub fn counters(&self) -> VehicleCounters {
        let mut c = self.counters;
        c.peers_expired = self.peers.expired;
        c.peers_evicted = self.peers.evicted;
        c
    }

    /// Whether every episode has been flown.
    pub fn finished(&self) -> bool {
        self.finished
    }

    /// Whether the current tick's telemetry has been answered (lockstep).
    pub fn answered(&self) -> bool {
        self.answered
    }

    /// Vehicle boot time, milliseconds.
    pub fn time_ms(&self) -> u32 {
        self.time_ms
    }

    /// The world it flies in.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// Whether it is in offboard.
    pub fn offboard(&self) -> bool {
        self.mode == Mode::Offboard
    }

    /// Its flight mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Whether it is armed.
    pub fn armed(&self) -> bool {
        self.armed
    }

    /// Whether it is in the air.
    pub fn airborne(&self) -> bool {
        self.airborne
    }

    /// Whether any peer has spoken (lockstep's time waits for one).
    pub fn heard_any(&self) -> bool {
        self.peers.any_heard()
    }

    /// The addresses of the peers it talks to.
    pub fn peer_addrs(&self) -> Vec<SocketAddr> {
        self.peers.iter().map(|p| p.addr).collect()
    }

    /// The peer flying it in offboard.
    pub fn pilot(&self) -> Option<SocketAddr> {
        self.pilot
    }

    /// Vehicle time per world tick, milliseconds, as configured (the socket
    /// loop paces real time by it).
    pub(crate) fn tick_ms(&self) -> u32 {
        self.cfg.tick_ms
    }

    /// The socket loop could not send a datagram.
    pub(crate) fn count_send_error(&mut self) {
        self.counters.send_errors += 1;
    }

    /// The socket loop sent a lockstep tick's telemetry again.
    pub(crate) fn count_lockstep_retransmit(&mut self) {
        self.counters.lockstep_retransmits += 1;
    }

    /// One tick: fly by the mode, advance the clock, fail safe if the
    /// pilot's setpoints stopped, then write each peer's telemetry to `out`.
    pub fn tick(&mut self, out: &mut Outgoing) {
        out.clear();
        if self.finished {
            self.heartbeats(out);
            return;
        }
        self.fly_by_mode();
        self.time_ms = self.time_ms.saturating_add(self.cfg.tick_ms.max(1));
        self.fail_safe_if_setpoints_stopped();
        self.disarm_after_landing();
        self.peers.tick(self.time_ms, self.pilot);
        self.answered = false;
        self.emit_all(out);
    }

    /// The current tick's telemetry again (lockstep's retransmission), built
    /// from the vehicle's state now, its heartbeat first: a datagram saved
    /// from the tick would repeat a heartbeat from before an arm or a mode
    /// change that happened while the vehicle waited, and the firmware would
    /// see the flight end; and a peer that lost the first heartbeat must
    /// get one.
    pub fn repeat_tick(&mut self, out: &mut Outgoing) {
        out.clear();
        self.state_changed = true;
        if !self.finished {
            self.emit_all(out);
        } else {
            self.heartbeats(out);
        }
    }

    /// A heartbeat for every peer (powering off; greeting a remote that has
    /// not spoken yet).
    pub fn heartbeats(&mut self, out: &mut Outgoing) {
        out.clear();
        let hb = self.heartbeat();
        for i in 0..self.peers.len() {
            let mut d = Datagram::new();
            self.push_to(i, &hb, &mut d);
            out.push((self.peers.get(i).addr, d));
        }
    }

    /// Handles a datagram from `from`; replies for it go to `reply`. A
    /// datagram without a single good frame registers no peer.
    pub fn on_datagram(&mut self, from: SocketAddr, bytes: &[u8], reply: &mut Datagram) {
        // The sender becomes a peer at its first good frame, and earns reply
        // budget by each one; a datagram of garbage registers nothing.
        let mut peer: Option<Option<usize>> = None;
        let mut frames = Frames::new(bytes);
        for item in frames.by_ref() {
            match item {
                Ok(frame) => {
                    self.counters.rx.frames += 1;
                    let size = frame.payload.len() + 12;
                    let known = peer.is_some() || self.peers.find(from).is_some();
                    let i = match self.peers.heard(from, size, self.time_ms, self.pilot) {
                        Ok(i) => {
                            if !known {
                                self.counters.peers_registered += 1;
                            }
                            Some(i)
                        }
                        Err(_) => {
                            if peer.is_none() {
                                self.counters.peers_refused += 1;
                            }
                            None
                        }
                    };
                    peer = Some(i);
                    match i {
                        Some(i) => self.on_frame(i, &frame, reply),
                        None => self.counters.rx.ignored += 1,
                    }
                }
                Err(e) => self.counters.rx.count(e),
            }
        }
        self.counters.rx.garbage_bytes += frames.garbage_bytes();
    }

    /// A peer's HEARTBEAT: what it says it is picks its default streams
    /// and the fence's frame ([`PeerKind`]).
    fn on_heartbeat(&mut self, peer: usize, h: &HEARTBEAT_DATA) {
        let kind = match h.mavtype {
            MavType::MAV_TYPE_GCS => PeerKind::GroundStation,
            MavType::MAV_TYPE_ONBOARD_CONTROLLER => PeerKind::Onboard,
            _ => PeerKind::Unknown,
        };
        let tick = self.cfg.tick_ms.max(1);
        self.peers.get_mut(peer).declare(kind, tick);
    }

    /// Whether a message addressed to `system` and `component` is for this
    /// autopilot (0 is a broadcast).
    fn for_me(system: u8, component: u8) -> bool {
        (system == wire::VEHICLE_SYSTEM || system == 0)
            && (component == wire::AUTOPILOT_COMPONENT || component == 0)
    }

    /// The router: each message goes to the service that owns it (the
    /// table in the module docs), and a message for another system or
    /// component, or one no service takes, is counted as ignored.
    #[allow(
        deprecated,
        reason = "PING (#4): superseded, still sent by ground stations"
    )]
    fn on_frame(&mut self, peer: usize, frame: &RawFrame<'_>, reply: &mut Datagram) {
        let msg = match frame.decode() {
            Ok(m) => m,
            Err(_)
                if matches!(
                    frame.message_id,
                    COMMAND_LONG_DATA::ID | COMMAND_INT_DATA::ID
                ) =>
            {
                // A command this dialect does not know (an unknown enum value):
                // still answered, from the raw payload.
                self.on_raw_command(peer, frame, reply);
                return;
            }
            Err(_) => {
                self.counters.rx.malformed += 1;
                return;
            }
        };
        match msg {
            MavMessage::HEARTBEAT(h) => self.on_heartbeat(peer, &h),
            MavMessage::COMMAND_LONG(c) if Self::for_me(c.target_system, c.target_component) => {
                self.on_command_long(peer, &c, frame, reply)
            }
            MavMessage::COMMAND_INT(c) if Self::for_me(c.target_system, c.target_component) => {
                self.on_command_int(peer, &c, frame, reply)
            }
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp)
                if Self::for_me(sp.target_system, sp.target_component) =>
            {
                self.on_setpoint(peer, &sp)
            }
            MavMessage::PARAM_REQUEST_LIST(p)
                if Self::for_me(p.target_system, p.target_component) =>
            {
                self.on_param_request_list(peer, reply)
            }
            MavMessage::PARAM_REQUEST_READ(p)
                if Self::for_me(p.target_system, p.target_component) =>
            {
                self.on_param_request_read(peer, &p, reply)
            }
            MavMessage::PARAM_SET(p) if Self::for_me(p.target_system, p.target_component) => {
                self.on_param_set(peer, &p, frame, reply)
            }
            MavMessage::MISSION_REQUEST_LIST(r)
                if Self::for_me(r.target_system, r.target_component) =>
            {
                self.on_mission_request_list(peer, &r, frame, reply)
            }
            MavMessage::MISSION_REQUEST_INT(r)
                if Self::for_me(r.target_system, r.target_component) =>
            {
                self.on_mission_request_int(peer, &r, frame, reply)
            }
            MavMessage::TIMESYNC(t) if t.tc1 == 0 => {
                self.on_timesync_request(peer, &t, frame, reply)
            }
            MavMessage::PING(p) if p.target_system == 0 && p.target_component == 0 => {
                self.on_ping(peer, &p, frame, reply)
            }
            MavMessage::FILE_TRANSFER_PROTOCOL(f)
                if Self::for_me(f.target_system, f.target_component) =>
            {
                self.ftp_nak(peer, &f, frame, reply);
            }
            MavMessage::NAMED_VALUE_INT(v) => self.on_shield_report(peer, &v),
            MavMessage::MISSION_ACK(_) => {}
            _ => self.counters.rx.ignored += 1,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::offboard::SHIELD_NAMES;
    use super::*;
    use runtime::link::mavlink::dialects::common::{
        MavAutopilot, MavCmd, MavFrame, MavLandedState, MavMissionType, MavParamError,
        MavParamType, MavResult, PositionTargetTypemask, AUTOPILOT_VERSION_DATA, COMMAND_LONG_DATA,
        FILE_TRANSFER_PROTOCOL_DATA, GLOBAL_POSITION_INT_DATA, HEARTBEAT_DATA, HOME_POSITION_DATA,
        LOCAL_POSITION_NED_DATA, NAMED_VALUE_INT_DATA, PARAM_REQUEST_LIST_DATA, PARAM_SET_DATA,
        SET_POSITION_TARGET_LOCAL_NED_DATA, TIMESYNC_DATA,
    };
    use runtime::link::mavlink::Message as _;
    use runtime::link::{Encoder, Outbox};
    use world::Scenario;

    const FIRMWARE: u16 = 1000;
    const GCS: u16 = 2000;

    fn addr(port: u16) -> SocketAddr {
        SocketAddr::from(([127, 0, 0, 1], port))
    }

    /// A vehicle on paper-n3 and an encoder per peer port.
    struct Bench {
        v: Vehicle,
        encoders: Vec<(u16, Encoder)>,
    }

    impl Bench {
        fn new(lockstep: bool) -> Bench {
            Bench::flying_as(Scenario::load("paper-n3").unwrap(), lockstep)
        }

        fn flying_as(scenario: Scenario, lockstep: bool) -> Bench {
            let cfg = VehicleConfig::new(scenario, vec![1, 2]);
            Bench {
                v: Vehicle::new(cfg, lockstep),
                encoders: Vec::new(),
            }
        }

        /// `msg` from the peer at `port` (component 191 for the firmware's
        /// port, 190 otherwise); the decoded replies.
        fn send<D: MessageData>(&mut self, port: u16, msg: &D) -> Vec<MavMessage> {
            let bytes = self.frame(port, msg);
            self.send_bytes(port, &bytes)
        }

        fn frame<D: MessageData>(&mut self, port: u16, msg: &D) -> Vec<u8> {
            if !self.encoders.iter().any(|(p, _)| *p == port) {
                let component = if port == FIRMWARE { 191 } else { 190 };
                self.encoders.push((port, Encoder::new(255, component)));
            }
            let enc = &mut self
                .encoders
                .iter_mut()
                .find(|(p, _)| *p == port)
                .unwrap()
                .1;
            let mut out = Outbox::new();
            enc.push(msg, &mut out).unwrap();
            out.to_vec()
        }

        fn send_bytes(&mut self, port: u16, bytes: &[u8]) -> Vec<MavMessage> {
            let mut reply = Datagram::new();
            self.v.on_datagram(addr(port), bytes, &mut reply);
            decode(&reply)
        }

        fn hello(&mut self, port: u16, mavtype: MavType) {
            let hb = HEARTBEAT_DATA {
                mavtype,
                autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                ..HEARTBEAT_DATA::default()
            };
            self.send(port, &hb);
        }

        fn command(&mut self, port: u16, command: MavCmd, params: [f32; 7]) -> Vec<MavMessage> {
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

        fn result(&mut self, port: u16, command: MavCmd, params: [f32; 7]) -> MavResult {
            match self.command(port, command, params).first() {
                Some(MavMessage::COMMAND_ACK(a)) => a.result,
                other => panic!("no ack: {other:?}"),
            }
        }

        fn setpoint(&mut self, port: u16, time_boot_ms: u32, ned: [f32; 3]) {
            let sp = SET_POSITION_TARGET_LOCAL_NED_DATA {
                time_boot_ms,
                x: ned[0],
                y: ned[1],
                z: ned[2],
                coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
                type_mask: PositionTargetTypemask::from_bits_truncate(
                    wire::POSITION_ONLY_TYPE_MASK,
                ),
                target_system: 1,
                target_component: 1,
                ..SET_POSITION_TARGET_LOCAL_NED_DATA::default()
            };
            self.send(port, &sp);
        }

        /// One tick; each peer's telemetry.
        fn tick(&mut self) -> Vec<(SocketAddr, Vec<MavMessage>)> {
            let mut out = Outgoing::new();
            self.v.tick(&mut out);
            out.iter().map(|(a, d)| (*a, decode(d))).collect()
        }

        fn here(&self) -> [f32; 3] {
            self.v.position_ned()
        }
    }

    fn decode(bytes: &[u8]) -> Vec<MavMessage> {
        Frames::new(bytes)
            .flatten()
            .filter_map(|f| f.decode().ok())
            .collect()
    }

    const ARM: [f32; 7] = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    const OFFBOARD: [f32; 7] = [1.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0];

    /// The firmware (port FIRMWARE) armed and in offboard.
    fn flying(lockstep: bool) -> Bench {
        let mut b = Bench::new(lockstep);
        b.hello(FIRMWARE, MavType::MAV_TYPE_ONBOARD_CONTROLLER);
        assert_eq!(
            b.result(FIRMWARE, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM),
            MavResult::MAV_RESULT_ACCEPTED
        );
        let here = b.here();
        b.setpoint(FIRMWARE, 0, here);
        assert_eq!(
            b.result(FIRMWARE, MavCmd::MAV_CMD_DO_SET_MODE, OFFBOARD),
            MavResult::MAV_RESULT_ACCEPTED
        );
        b
    }

    #[test]
    fn offboard_is_accepted_once_a_recent_setpoint_has_arrived() {
        let mut b = Bench::new(false);
        b.hello(FIRMWARE, MavType::MAV_TYPE_ONBOARD_CONTROLLER);
        b.result(FIRMWARE, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM);
        assert_eq!(
            b.result(FIRMWARE, MavCmd::MAV_CMD_DO_SET_MODE, OFFBOARD),
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
            "no setpoint yet"
        );
        let here = b.here();
        b.setpoint(FIRMWARE, 0, here);
        // Older than COM_OF_LOSS_T (1 s): refused again.
        for _ in 0..11 {
            b.tick();
        }
        assert_eq!(
            b.result(FIRMWARE, MavCmd::MAV_CMD_DO_SET_MODE, OFFBOARD),
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED
        );
        // One fresh setpoint is enough (PX4's rule, as MAVSDK relies on).
        b.setpoint(FIRMWARE, b.v.time_ms(), here);
        assert_eq!(
            b.result(FIRMWARE, MavCmd::MAV_CMD_DO_SET_MODE, OFFBOARD),
            MavResult::MAV_RESULT_ACCEPTED
        );
        assert_eq!(b.v.pilot(), Some(addr(FIRMWARE)));
    }

    #[test]
    fn another_peer_neither_flies_nor_blocks_nor_clocks_the_pilot() {
        let mut b = flying(true);
        b.hello(GCS, MavType::MAV_TYPE_GCS);
        b.tick();
        let t = b.v.time_ms();
        // The ground station's far-future, current and stale setpoints:
        // none flies, none answers the lockstep tick.
        b.setpoint(GCS, 0xFFFF_FFF0, [0.0, 0.0, -40.0]);
        b.setpoint(GCS, t, [0.0, 0.0, -40.0]);
        assert!(!b.v.answered());
        assert_eq!(b.v.counters().setpoints_foreign, 2);
        // The pilot's stamps are its own: the far-future one did not block them.
        let here = b.here();
        b.setpoint(FIRMWARE, t, [here[0] + 10.0, here[1], here[2]]);
        assert!(b.v.answered());
        b.tick();
        assert_eq!(
            b.here()[0],
            here[0] + 2.0,
            "one 2 m move north, toward the pilot's setpoint"
        );
    }

    #[test]
    fn message_intervals_are_per_peer() {
        let mut b = flying(false);
        b.hello(GCS, MavType::MAV_TYPE_GCS);
        let off = [
            LOCAL_POSITION_NED_DATA::ID as f32,
            -1.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ];
        assert_eq!(
            b.result(GCS, MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, off),
            MavResult::MAV_RESULT_ACCEPTED
        );
        let has = |msgs: &[MavMessage], id: u32| msgs.iter().any(|m| m.message_id() == id);
        for (to, msgs) in b.tick() {
            let lp = has(&msgs, LOCAL_POSITION_NED_DATA::ID);
            let gp = has(&msgs, GLOBAL_POSITION_INT_DATA::ID);
            if to == addr(GCS) {
                assert!(
                    !lp && gp,
                    "the ground station turned its own LOCAL_POSITION_NED off"
                );
            } else {
                assert!(
                    lp && !gp,
                    "the firmware keeps its streams, and gets no GCS streams"
                );
            }
        }
    }

    #[test]
    fn a_request_flood_is_not_amplified() {
        let mut b = Bench::new(false);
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

    #[test]
    fn garbage_registers_no_peer() {
        let mut b = Bench::new(false);
        b.send_bytes(GCS, &[0xFD, 9, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9]);
        assert!(b.v.peer_addrs().is_empty());
        assert!(!b.v.heard_any());
    }

    #[test]
    fn parameters_are_written_or_refused_clearly() {
        let mut b = Bench::new(false);
        let set = |id: &str, value: f32| PARAM_SET_DATA {
            param_value: value,
            target_system: 1,
            target_component: 1,
            param_id: id.into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        };
        let r = b.send(GCS, &set("COM_OF_LOSS_T", 2.5));
        assert!(matches!(&r[..], [MavMessage::PARAM_VALUE(v)] if v.param_value == 2.5));
        assert_eq!(b.v.cfg.offboard_loss_ms, 2500);
        let r = b.send(GCS, &set("TRK_STEP_M", 3.0));
        assert!(
            matches!(&r[..], [MavMessage::PARAM_ERROR(e), MavMessage::STATUSTEXT(_), MavMessage::PARAM_VALUE(v)]
                if e.error == MavParamError::MAV_PARAM_ERROR_READ_ONLY && v.param_value == 2.0),
            "{r:?}"
        );
        let r = b.send(GCS, &set("COM_OF_LOSS_T", f32::NAN));
        assert!(
            matches!(&r[0], MavMessage::PARAM_ERROR(e) if e.error == MavParamError::MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE)
        );
        assert_eq!(b.v.cfg.offboard_loss_ms, 2500);
    }

    #[test]
    fn version_home_and_ftp_are_answered_at_once() {
        let mut b = Bench::new(false);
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

    #[test]
    fn a_ground_station_gets_the_fence_in_latitude_and_longitude() {
        let mut b = Bench::new(false);
        b.hello(GCS, MavType::MAV_TYPE_GCS);
        b.hello(FIRMWARE, MavType::MAV_TYPE_ONBOARD_CONTROLLER);
        let req = runtime::link::mavlink::dialects::common::MISSION_REQUEST_INT_DATA {
            seq: 4,
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
        };
        let local = b.send(FIRMWARE, &req);
        let global = b.send(GCS, &req);
        let (MavMessage::MISSION_ITEM_INT(l), MavMessage::MISSION_ITEM_INT(g)) =
            (&local[0], &global[0])
        else {
            panic!("{local:?} {global:?}")
        };
        assert_eq!(l.frame, MavFrame::MAV_FRAME_LOCAL_NED);
        assert_eq!(g.frame, MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT);
        // paper-n3's first building: 50 m north and east, 45 m high.
        let [north, east] = b.v.origin.offset_m(g.x, g.y);
        assert!(
            (north - 50.0).abs() < 0.006 && (east - 50.0).abs() < 0.006,
            "{north} {east}"
        );
        assert_eq!((l.x, l.y, l.z, g.z), (500_000, 500_000, -45.0, 45.0));
    }

    #[test]
    fn land_ends_the_episode_and_disarms_after_com_disarm_land() {
        let mut b = flying(false);
        b.tick();
        assert_eq!(
            b.result(GCS, MavCmd::MAV_CMD_NAV_LAND, [0.0; 7]),
            MavResult::MAV_RESULT_ACCEPTED
        );
        let mut ticks = 0;
        while b.v.airborne() {
            b.tick();
            ticks += 1;
            assert!(ticks < 20, "still in the air");
        }
        assert_eq!(b.v.results().len(), 1, "landing ended the episode");
        assert!(b.v.armed());
        for _ in 0..20 {
            b.tick();
        }
        assert!(!b.v.armed(), "auto-disarmed 2 s after landing");
        let landed = b
            .tick()
            .into_iter()
            .flat_map(|(_, m)| m)
            .find_map(|m| match m {
                MavMessage::EXTENDED_SYS_STATE(e) => Some(e.landed_state),
                _ => None,
            });
        assert!(matches!(
            landed,
            None | Some(MavLandedState::MAV_LANDED_STATE_ON_GROUND)
        ));
    }

    #[test]
    fn a_multicopter_flies_its_setpoint_within_its_limits_then_returns_and_lands() {
        let mut scenario = Scenario::load("paper-n3").unwrap();
        scenario.dynamics = world::dynamics::Dynamics::preset("multicopter", 100).unwrap();
        let limit = scenario.dynamics.multicopter().unwrap().xy_vel_max_m_s as f32;
        let mut b = Bench::flying_as(scenario, false);
        b.hello(FIRMWARE, MavType::MAV_TYPE_ONBOARD_CONTROLLER);
        b.result(FIRMWARE, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM);
        let home = b.here();
        b.setpoint(FIRMWARE, 0, home);
        b.result(FIRMWARE, MavCmd::MAV_CMD_DO_SET_MODE, OFFBOARD);
        b.tick();
        // 30 m north (NED x), position only: no teleport, no more than the limit.
        let goal = [home[0] + 30.0, home[1], home[2]];
        let (mut fastest, mut first) = (0.0f32, None);
        for _ in 0..150 {
            b.setpoint(FIRMWARE, b.v.time_ms(), goal);
            b.tick();
            let v = b.v.local_position();
            first.get_or_insert(b.here()[0] - home[0]);
            fastest = fastest.max(v.vx.hypot(v.vy));
            assert!(v.vx.hypot(v.vy) <= limit * (1.0 + 1e-6), "{v:?}");
        }
        assert!(first.unwrap() < 0.05, "the first tick moved {first:?} m");
        assert!(
            fastest > 1.0 && (b.here()[0] - goal[0]).abs() < 0.1,
            "{:?}",
            b.here()
        );
        let tilt = b.v.attitude();
        assert!(
            tilt.roll.abs() < 1e-3,
            "flying north does not roll: {tilt:?}"
        );
        assert_eq!(
            b.result(GCS, MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, [0.0; 7]),
            MavResult::MAV_RESULT_ACCEPTED
        );
        for _ in 0..400 {
            b.tick();
        }
        assert!(!b.v.airborne());
        assert_eq!(b.v.counters().landings, 1);
    }

    #[test]
    fn return_to_launch_flies_home_then_lands() {
        let mut b = flying(false);
        let home = b.here();
        b.tick();
        b.setpoint(FIRMWARE, b.v.time_ms(), [home[0] - 8.0, home[1], home[2]]);
        for _ in 0..6 {
            b.tick();
        }
        assert_eq!(b.here()[0], home[0] - 8.0);
        assert_eq!(
            b.result(GCS, MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, [0.0; 7]),
            MavResult::MAV_RESULT_ACCEPTED
        );
        for _ in 0..30 {
            b.tick();
        }
        assert!(!b.v.airborne());
        assert_eq!(b.v.counters().landings, 1);
    }

    #[test]
    fn a_lockstep_tick_waits_for_its_shield_report_and_stale_reports_are_ignored() {
        let mut b = flying(true);
        let report = |t: u32, name: &str, value: i32| NAMED_VALUE_INT_DATA {
            time_boot_ms: t,
            value,
            name: name.into(),
        };
        let full = |b: &mut Bench, t: u32, value: i32| {
            for name in SHIELD_NAMES {
                b.send(FIRMWARE, &report(t, name, value));
            }
        };
        b.tick();
        let (t, here) = (b.v.time_ms(), b.here());
        full(&mut b, t, 3);
        b.setpoint(FIRMWARE, t, here);
        assert!(b.v.answered());
        b.tick();
        let t = b.v.time_ms();
        // The answer arrives, one of its reports does not (corrupted).
        for name in &SHIELD_NAMES[1..] {
            b.send(FIRMWARE, &report(t, name, 4));
        }
        b.setpoint(FIRMWARE, t, here);
        assert!(!b.v.answered(), "the tick waits for its TRK_SHIELD");
        b.send(FIRMWARE, &report(t, SHIELD_NAMES[0], 4));
        assert!(b.v.answered());
        // A late copy of the previous tick's, and another peer's, change nothing.
        b.send(FIRMWARE, &report(t - 100, SHIELD_NAMES[0], 3));
        b.send(GCS, &report(t, SHIELD_NAMES[0], 99));
        assert_eq!(b.v.shield.reported.shield_interventions, 4);
    }

    /// Offboard engaged while a tick waits for its answer (a retried
    /// request): an answer with the pilot's shield reports is the pilot's
    /// first decision, and the world flies it; a hold (no reports) is not
    /// flown, and the first decision is the next tick's, as when offboard
    /// comes with the tick's answer.
    #[test]
    fn offboard_engaged_mid_tick_flies_a_decision_and_skips_a_hold() {
        for decided in [true, false] {
            let mut b = Bench::new(true);
            b.hello(FIRMWARE, MavType::MAV_TYPE_ONBOARD_CONTROLLER);
            b.result(FIRMWARE, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM);
            let here = b.here();
            b.setpoint(FIRMWARE, 0, here);
            b.tick();
            let t = b.v.time_ms();
            assert!(!b.v.answered());
            assert_eq!(
                b.result(FIRMWARE, MavCmd::MAV_CMD_DO_SET_MODE, OFFBOARD),
                MavResult::MAV_RESULT_ACCEPTED
            );
            if decided {
                for name in SHIELD_NAMES {
                    b.send(
                        FIRMWARE,
                        &NAMED_VALUE_INT_DATA {
                            time_boot_ms: t,
                            value: 1,
                            name: name.into(),
                        },
                    );
                }
            }
            b.setpoint(FIRMWARE, t, here);
            assert!(b.v.answered());
            b.tick();
            assert_eq!(b.v.world().tick(), u32::from(decided), "decided: {decided}");
        }
    }

    #[test]
    fn command_int_is_acked_like_command_long() {
        let mut b = Bench::new(false);
        let c = COMMAND_INT_DATA {
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            param1: 1.0,
            target_system: 1,
            target_component: 1,
            ..COMMAND_INT_DATA::default()
        };
        let r = b.send(GCS, &c);
        assert!(matches!(&r[..], [MavMessage::COMMAND_ACK(a)]
            if a.command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM && a.result == MavResult::MAV_RESULT_ACCEPTED));
        assert!(b.v.armed());
    }
}
