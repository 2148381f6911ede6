//! The simulated autopilot: the world model behind MAVLink 2, system 1.
//!
//! [`Vehicle`] is the protocol core: it is fed datagrams (with the sender's
//! address) and ticks, and produces datagrams, one per peer, with no socket
//! and no clock. [`serve`] runs it on a UDP socket under one of two clocks
//! ([`Clock`]).
//!
//! One tick of the vehicle is one tick of the world. Per tick it first flies
//! by its mode (offboard: one discrete move toward the controller's setpoint, by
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
//! it (the controller) flies the vehicle and answers lockstep ticks; other
//! peers' setpoints are refused and counted, so a ground station cannot
//! disturb the firmware's flight.
//!
//! With a signing key ([`VehicleConfig::signing`]) every frame it sends is
//! signed (MAVLink 2 signing, timestamps from an epoch the socket loop
//! hands it plus its boot time), and every frame it receives must be signed
//! with the key: an unsigned, badly signed or replayed frame is counted and
//! dropped before the router, whatever its message.
//!
//! Positions on the Earth come from the local frame through
//! [`runtime::link::wire::geo`] about a configurable origin (the arena's
//! south-west corner on the ground).
//!
//! The world's dynamics decide how a tick flies ([`world::dynamics`]). In
//! the discrete model (lockstep's default, for parity with `eval`) the
//! vehicle takes one move toward the setpoint and reports the tick's
//! displacement over the tick as its velocity. With a multicopter (the
//! default in real time) it hands the controller's setpoint and velocity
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
//! | `commander.rs` | COMMAND_LONG and COMMAND_INT: acks, arming, takeoff, land, return to launch, a reposition, modes, the offboard request |
//! | `offboard.rs` | setpoints (PX4's frames, positions, velocities and accelerations), the lockstep answer, the shield reports (`ShieldReports`), the offboard-loss failsafe |
//! | `flight.rs` | [`Mode`]: flight by mode, touchdown, auto-disarm, the end of an episode |
//! | `ground.rs` | the ground phase the world lacks: on the ground, the takeoff's climb, the landing's last descent |
//! | `telemetry.rs` | the message builders, HEARTBEAT to LANDING_TARGET; the simulated battery |
//! | `camera.rs` | the downward camera's frames for the tracker over the image transmission protocol (`--sensor camera`) |
//! | `streams.rs` | the per-tick scheduler, SET_MESSAGE_INTERVAL, forwarding the tracker's broadcasts |
//! | `output.rs` | a frame out to one peer (signed with a key), the reply budget |
//! | `params.rs` | the parameter server |
//! | `mission.rs` | the mission protocol both ways: the fence and its id (`Fence`), uploads (`Missions`) |
//! | `handshake.rs` | AUTOPILOT_VERSION, TIMESYNC, PING, the MAVFTP refusal |
//! | `signing.rs` | MAVLink 2 signing: what is refused unsigned (everything), the signing clock |
//! | `harness.rs` | the unit tests' bench (tests only) |
//!
//! The socket loop, [`serve`], is [`crate::vehicle_udp`]'s.

mod camera;
mod commander;
mod config;
mod counters;
mod flight;
mod ground;
mod handshake;
mod mission;
mod offboard;
mod output;
mod params;
mod signing;
mod streams;
mod telemetry;

#[cfg(test)]
mod harness;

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
pub use config::{Clock, FenceFrames, GeoOrigin, LossAction, VehicleConfig};
pub use counters::VehicleCounters;
pub use flight::Mode;
use ground::Ground;
pub use handshake::PX4_VERSION;
use mission::{Fence, Missions};
use offboard::ShieldReports;
use signing::Signing;

/// Bytes of one outgoing datagram (a tick's telemetry, or a batch of replies).
pub const DATAGRAM_CAPACITY: usize = 8 * runtime::link::MAX_FRAME_LEN;

/// One outgoing datagram.
pub type Datagram = heapless::Vec<u8, DATAGRAM_CAPACITY>;

/// The messages of an onboard peer (the tracker) forwarded to the ground
/// stations: the ones it broadcasts, addressed to nobody (HEARTBEAT,
/// STATUSTEXT, NAMED_VALUE_FLOAT and _INT, DEBUG_FLOAT_ARRAY). What it
/// addresses to the autopilot (setpoints, commands, requests) is the
/// autopilot's; the setpoint the vehicle flies goes to ground stations as
/// its own POSITION_TARGET_LOCAL_NED, as PX4 reports it.
pub const FORWARDED_MESSAGES: [u32; 5] = [0, 253, 251, 252, 350];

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
    /// The mode is the offboard-loss failsafe's, not one anybody asked
    /// for: HEARTBEAT says MAV_STATE_CRITICAL until the next mode change.
    failsafe: bool,
    /// Whether an episode is in flight: from offboard's first engagement
    /// to the world's end or a landing.
    started: bool,
    /// The tick that engaged offboard does not step the world
    /// ([`flight`]'s `fly_by_mode`).
    skip_step: bool,
    /// Offboard was engaged while the tick waited for its answer: that
    /// answer may already be the controller's first decision (see
    /// `fly_by_mode`).
    engaged_mid_tick: bool,
    /// The controller's setpoints stamped with the current tick: its
    /// answers to it, counted for the tick that engaged offboard
    /// (`offboard`'s `check_answered`), each frame once: a duplicated
    /// datagram repeats its frames' sequence numbers.
    tick_answers: u32,
    /// The sequence number of the last answer counted in `tick_answers`.
    last_answer_seq: Option<u8>,
    /// Whether every episode has been flown: the vehicle is powered off.
    finished: bool,
    /// The peer flying the vehicle in offboard: the last one that engaged it.
    controller: Option<SocketAddr>,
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
    /// A velocity setpoint's goal, local NED: where the vehicle would be
    /// had it flown the velocity since it began ([`Vehicle::offboard_goal`]).
    velocity_goal: Option<[f32; 3]>,
    /// An acceleration setpoint's velocity, local NED: what the vehicle's
    /// velocity had been when it began, plus the acceleration flown since
    /// ([`Vehicle::offboard_goal`]).
    accel_velocity: Option<[f32; 3]>,
    /// Where it is while the world does not fly it: on the ground, climbing
    /// to the world's start level, or descending from the band's floor
    /// ([`ground`]).
    ground: Ground,
    /// The last reason a setpoint was refused, said once in a STATUSTEXT.
    setpoint_refusal: Option<&'static str>,
    /// Vehicle time spent armed, milliseconds: what the simulated battery
    /// has given ([`Vehicle::battery_percent`]).
    armed_ms: u64,
    /// When COM_DISARM_LAND disarms it after a touchdown.
    disarm_at_ms: Option<u32>,
    /// The fence in force (its id), served by [`mission`].
    fence: Fence,
    /// The mission uploaded and the upload in progress ([`mission`]).
    missions: Missions,
    /// Frames of onboard peers to forward to the ground stations with the
    /// next tick: at most one datagram's worth a tick.
    forward: Datagram,
    /// The controller's shield reports this episode ([`offboard`]).
    shield: ShieldReports,
    /// The tick the controller's last setpoint answers.
    answer_ms: Option<u32>,
    /// The arm state or the mode may have changed: the next telemetry
    /// carries HEARTBEAT (and EXTENDED_SYS_STATE) at once.
    state_changed: bool,
    /// A STATUSTEXT for every peer with the next telemetry.
    statustext: Option<(MavSeverity, String)>,
    /// Whether the current lockstep tick has been answered ([`offboard`]).
    answered: bool,
    /// MAVLink 2 signing, with a key ([`signing`]).
    signing: Option<Signing>,
    /// What happened, for link statistics.
    counters: VehicleCounters,
    /// The camera whose frames onboard peers get, if it sends them
    /// ([`VehicleConfig::camera`]).
    camera: Option<camera::CameraFeed>,
}

impl Vehicle {
    /// A vehicle on the ground, disarmed, its world reset for the first episode.
    pub fn new(cfg: VehicleConfig, lockstep: bool) -> Vehicle {
        let mut world = World::new(cfg.scenario.clone());
        if let Some(&seed) = cfg.seeds.first() {
            world.reset(seed);
        }
        let seed = cfg.seeds.first().copied().unwrap_or(0);
        let camera = Vehicle::camera_for(cfg.camera, &world, seed);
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
            failsafe: false,
            started: false,
            skip_step: false,
            engaged_mid_tick: false,
            tick_answers: 0,
            last_answer_seq: None,
            finished: cfg.seeds.is_empty(),
            controller: None,
            peers: Peers::new(cfg.remote, tick, cfg.signing),
            home: [start.x, start.y],
            velocity_ned: [0.0; 3],
            hold_at: None,
            velocity_goal: None,
            accel_velocity: None,
            ground: Ground::Landed,
            setpoint_refusal: None,
            armed_ms: 0,
            disarm_at_ms: None,
            fence: Fence::new(),
            missions: Missions::default(),
            forward: Datagram::new(),
            shield: ShieldReports::new(),
            answer_ms: None,
            state_changed: true,
            statustext: None,
            answered: false,
            signing: cfg.signing.as_ref().map(Signing::new),
            counters: VehicleCounters::default(),
            camera,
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
    pub fn controller(&self) -> Option<SocketAddr> {
        self.controller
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

    /// The socket loop sent `len` bytes to `to`: counted when `to` is an
    /// onboard peer (the tracking firmware), the link budget that
    /// `sitl run` reports per tick.
    pub(crate) fn count_sent(&mut self, to: SocketAddr, len: usize) {
        let onboard = self.peers.find(to).map(|i| self.peers.get(i).kind);
        if onboard == Some(PeerKind::Onboard) {
            self.counters.bytes_to_firmware += len as u64;
        }
    }

    /// The socket loop sent a lockstep tick's telemetry again.
    pub(crate) fn count_lockstep_retransmit(&mut self) {
        self.counters.lockstep_retransmits += 1;
    }

    /// One tick: fly by the mode, advance the clock, fail safe if the
    /// controller's setpoints stopped, disarm after a landing, then write each
    /// peer's telemetry to `out`.
    pub fn tick(&mut self, out: &mut Outgoing) {
        out.clear();
        if self.finished {
            self.heartbeats(out);
            return;
        }
        self.fly_by_mode();
        self.time_ms = self.time_ms.saturating_add(self.cfg.tick_ms.max(1));
        if self.armed {
            self.armed_ms = self
                .armed_ms
                .saturating_add(u64::from(self.cfg.tick_ms.max(1)));
        }
        self.fail_safe_if_setpoints_stopped();
        self.disarm_after_landing();
        self.peers.tick(self.time_ms, self.controller);
        self.answered = false;
        self.tick_answers = 0;
        self.last_answer_seq = None;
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
    /// datagram without a single good frame registers no peer; with a
    /// signing key, neither does one without a frame signed with it.
    pub fn on_datagram(&mut self, from: SocketAddr, bytes: &[u8], reply: &mut Datagram) {
        // The sender becomes a peer at its first good frame, and earns reply
        // budget by each one; a datagram of garbage registers nothing, nor
        // does a frame signing refuses (`signing.rs`).
        let mut peer: Option<Option<usize>> = None;
        let mut frames = Frames::new(bytes);
        for item in frames.by_ref() {
            match item {
                Ok(frame) => {
                    self.counters.rx.frames += 1;
                    if !self.verified(&frame) {
                        continue;
                    }
                    let size = frame.payload.len() + 12;
                    let known = peer.is_some() || self.peers.find(from).is_some();
                    let i = match self.peers.heard(from, size, self.time_ms, self.controller) {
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
                        Some(i) => {
                            // After its service: a first HEARTBEAT has
                            // said what the peer is.
                            self.on_frame(i, &frame, reply);
                            self.forward_if_broadcast(i, &frame);
                        }
                        None => self.counters.rx.ignored += 1,
                    }
                }
                Err(e) => self.counters.rx.count(e),
            }
        }
        self.counters.rx.garbage_bytes += frames.garbage_bytes();
    }

    /// An onboard peer's broadcast ([`FORWARDED_MESSAGES`]), kept to go to
    /// the ground stations with the next tick, byte for byte (its system
    /// and component ids, sequence and signature as they came).
    fn forward_if_broadcast(&mut self, peer: usize, frame: &RawFrame<'_>) {
        if self.peers.get(peer).kind != PeerKind::Onboard
            || !FORWARDED_MESSAGES.contains(&frame.message_id)
        {
            return;
        }
        self.counters.frames_forwarded += 1;
        if self.forward.extend_from_slice(frame.bytes).is_err() {
            self.counters.forward_dropped += 1;
        }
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
        reason = "PING (#4) and MISSION_ITEM (#39): superseded, still sent by ground stations"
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
                self.on_setpoint(peer, &sp, frame.sequence)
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
            MavMessage::MISSION_COUNT(c) if Self::for_me(c.target_system, c.target_component) => {
                self.on_mission_count(peer, &c, frame, reply)
            }
            MavMessage::MISSION_ITEM_INT(i)
                if Self::for_me(i.target_system, i.target_component) =>
            {
                self.on_mission_item_int(peer, &i, frame, reply)
            }
            MavMessage::MISSION_ITEM(i) if Self::for_me(i.target_system, i.target_component) => {
                self.on_mission_item(peer, &i, frame, reply)
            }
            MavMessage::MISSION_CLEAR_ALL(c)
                if Self::for_me(c.target_system, c.target_component) =>
            {
                self.on_mission_clear_all(peer, &c, frame, reply)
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
            MavMessage::DEBUG_FLOAT_ARRAY(a) if a.name.to_str() == Ok(wire::SHIELD_ARRAY_NAME) => {
                self.on_shield_report(peer, &a)
            }
            MavMessage::MISSION_ACK(_) => {}
            _ => self.counters.rx.ignored += 1,
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::vehicle::harness::*;

    #[test]
    fn garbage_registers_no_peer() {
        let mut b = Harness::new(false);
        b.send_bytes(GCS, &[0xFD, 9, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9]);
        assert!(b.v.peer_addrs().is_empty());
        assert!(!b.v.heard_any());
    }
}
