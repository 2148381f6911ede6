//! The tracking firmware as a state machine over MAVLink 2.
//!
//! [`Firmware::on_datagram`] takes what arrived, [`Firmware::poll`] takes the
//! passage of time; both append what to send to an [`Outbox`] (one datagram).
//! The caller owns the socket and the clock.
//!
//! A flight goes through the [`Phase`]s in order: wait for the vehicle's
//! HEARTBEAT (which names the autopilot: PX4 and ArduPilot are flown, any
//! other is refused); read the `TRK_*` parameters (the world's motion and
//! camera rules; an autopilot without them gets the vehicle the blob was
//! trained for, the first of its envelope's, after `params_timeout_ms`); download the
//! fence (the arena as an inclusion polygon, every building as a circular
//! exclusion, in the local frame or in the global frame through the home
//! position); on ArduPilot, switch to GUIDED; arm; take off; on PX4, stream
//! hold setpoints for `offboard_stream_ms` of vehicle time and switch to
//! offboard; then track. Every set-up phase after the parameters gives up
//! after `setup_timeout_ms` ([`Phase::Failed`] says why).
//!
//! While tracking, one tick period's telemetry ([`Param::TickMs`], not the
//! telemetry rate) becomes a [`Perception`] (position, the camera's
//! LANDING_TARGET matched to it within `camera_tolerance_ms`, the map), the
//! agent decides, and the setpoint, one discrete move away and clamped to
//! the vehicle's envelope, carries the telemetry's `time_boot_ms`, which is
//! what the lockstep vehicle waits for. A vehicle that stamps every tick
//! with its camera report and fence id ([`Param::TickReports`]) gets each
//! tick decided only once all of them have arrived: a lost report is waited
//! for, never guessed. If the fence id changes (a new layout), the map is
//! downloaded again before the tick is answered; buildings that move keep
//! the fence and send their positions with each tick instead, which the
//! tick waits for too ([`crate::link::fence`]).
//!
//! A tick is answered once: a repeated tick gets the cached answer, and if
//! telemetry stops for `stale_ms` the firmware repeats that answer (which
//! holds the vehicle there and keeps it in offboard) instead of deciding
//! again. Telemetry whose time goes back by more than `reboot_backstep_ms`,
//! three samples in a row, is an autopilot reboot: the firmware forgets the
//! flight and sets up again. Values that cannot be a vehicle (non-finite, absurd) are refused
//! and counted, never flown.
//!
//! # Layout
//!
//! This file is the state machine: the [`Firmware`] type, the frame router
//! (each message goes to the service or handler that owns it, as PX4's
//! `mavlink_receiver` does) and the only code that changes the [`Phase`].
//! The services own their state and timers and report events: the
//! parameter client (`link::params`), the fence download (`link::fence`)
//! and the command sender (`link::command`), each sending through the
//! firmware's one `Port`. The handlers are split by concern: `setup.rs`
//! reads heartbeats, checks the vehicle and sends the set-up commands;
//! `answer.rs` answers the ticks. `phase.rs`, `report.rs` and `config.rs`
//! hold the types a caller sees ([`Phase`], [`FirmwareReport`],
//! [`FirmwareConfig`]); `harness.rs` is the tests' one bench.

use mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavState, MavType, HEARTBEAT_DATA,
};

use crate::agent::{Agent, Decision};
use crate::belief::{Belief, BeliefConfig};
use crate::link::command::{CommandEvent, CommandSender};
use crate::link::fence::{FenceClient, FenceEvent};
use crate::link::frame::{Encoder, Frames, RawFrame};
use crate::link::params::{ParamClient, ParamEvent};
use crate::link::signing::Verifier;
use crate::link::wire::{self, Param};
use crate::perception::VehicleSpec;
use crate::roadmap::RoadMapError;

mod answer;
mod camera;
mod config;
#[cfg(all(test, feature = "std"))]
pub(crate) mod harness;
mod phase;
mod port;
mod report;
mod roads;
mod setup;

use answer::Ticks;
use camera::Eyes;
use roads::FlashedRoads;
use setup::{Vehicle, VehicleCheck, VehicleEvent};

pub use crate::limits::{MAX_FRAMES_PER_CALL, OUTBOX_CAPACITY};
pub use answer::{clamp_to_envelope, move_target};
pub use camera::{CameraError, OnboardCamera};
pub use config::FirmwareConfig;
pub use phase::{Phase, SetupFailure, SetupStep};
pub(crate) use port::Port;
pub use report::{FirmwareCounters, FirmwareReport};
pub use roads::ROAD_MAP_SLACK_M;
pub use setup::Autopilot;

/// One outgoing datagram: frames appended by a call, sent by the caller.
pub type Outbox = heapless::Vec<u8, OUTBOX_CAPACITY>;

/// The tracking firmware: an [`Agent`] behind a MAVLink link.
#[derive(Debug)]
pub struct Firmware<'a> {
    cfg: FirmwareConfig,
    agent: Agent<'a>,
    /// Every frame sent, and every counter.
    port: Port,
    verifier: Option<Verifier>,
    phase: Phase,
    phase_since_ms: u64,
    /// While streaming: the vehicle time of the stream's first setpoint.
    /// Cleared by every phase change, like `mode_doubt_since`.
    stream_start_ms: Option<u32>,
    /// When the offboard request went out from `Stream`, until its ack or
    /// a heartbeat says how it went (see `answer.rs`).
    mode_doubt_since: Option<u64>,
    /// Streaming to take the vehicle back after a failsafe, not after the
    /// takeoff. Cleared by every phase change, like `mode_doubt_since`.
    resuming: bool,
    /// Streaming after the takeoff: a heartbeat has shown the vehicle in
    /// the takeoff or its hold. Cleared by every phase change.
    takeoff_seen: bool,
    /// Heartbeats in a row that showed somebody else's mode (see
    /// `setup.rs`). Cleared by every phase change.
    override_heartbeats: u8,
    next_heartbeat_ms: u64,
    /// What the vehicle's heartbeats said.
    vehicle: Vehicle,
    envelope_mismatch: Option<crate::format::EnvelopeMismatch>,
    params: ParamClient,
    fence: FenceClient,
    command: CommandSender,
    /// The road map flashed beside the blob, if any, and the belief on it
    /// ([`Firmware::set_road_map`]).
    roads: FlashedRoads<'a>,
    /// The camera on board, if any ([`Firmware::set_camera`]).
    eyes: Option<Eyes<'a>>,
    /// Tick answering: telemetry, camera, the answers given.
    ticks: Ticks,
    last_decision: Option<Decision>,
}

impl<'a> Firmware<'a> {
    /// A firmware flying `agent`, speaking as system 1, component 191. The
    /// agent's sweep is switched as `cfg.sweep` says.
    pub fn new(mut agent: Agent<'a>, cfg: FirmwareConfig) -> Firmware<'a> {
        agent.set_sweep(cfg.sweep);
        let belief = BeliefConfig::for_envelope(&agent.blob().metadata().envelope);
        let mut enc = Encoder::new(wire::VEHICLE_SYSTEM, wire::FIRMWARE_COMPONENT);
        if let Some(key) = cfg.signing {
            enc.sign_with(key);
        }
        Firmware {
            cfg,
            agent,
            port: Port::new(enc),
            verifier: cfg.signing.as_ref().map(Verifier::new),
            phase: Phase::WaitVehicle,
            phase_since_ms: 0,
            stream_start_ms: None,
            mode_doubt_since: None,
            resuming: false,
            takeoff_seen: false,
            override_heartbeats: 0,
            next_heartbeat_ms: 0,
            vehicle: Vehicle::new(),
            envelope_mismatch: None,
            params: ParamClient::new(),
            fence: FenceClient::new(),
            command: CommandSender::new(),
            roads: FlashedRoads::unflashed(belief),
            eyes: None,
            ticks: Ticks::new(),
            last_decision: None,
        }
    }

    /// Flies with the road map in `bytes` (`crate::roadmap`'s file form,
    /// from the policy partition): every tick then updates a belief of
    /// where the target is on the roads (`crate::belief`, set up by
    /// [`BeliefConfig::for_envelope`] from the blob), and the lost-target
    /// sweep flies to where it puts the mass instead of along its grid.
    /// The map is checked now for everything but its place, and against
    /// each fence's arena as it arrives (a map of another area fails the
    /// set-up, [`SetupFailure::RoadMapOutsideFence`]).
    pub fn set_road_map(&mut self, bytes: &'a [u8]) -> Result<(), RoadMapError> {
        self.roads.flash(bytes)
    }

    /// The belief of where the target is, when the firmware flies with a
    /// road map and a fence has placed it.
    pub fn belief(&self) -> Option<&Belief> {
        self.roads.belief()
    }

    /// The current phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// What happened so far.
    pub fn counters(&self) -> &FirmwareCounters {
        &self.port.counters
    }

    /// The agent (its shield counter, its tracker).
    pub fn agent(&self) -> &Agent<'a> {
        &self.agent
    }

    /// The autopilot family, once its heartbeat has named it.
    pub fn autopilot(&self) -> Option<Autopilot> {
        self.vehicle.autopilot
    }

    /// The last decision made, if any.
    pub fn last_decision(&self) -> Option<&Decision> {
        self.last_decision.as_ref()
    }

    /// Whether the firmware is holding because telemetry is stale.
    pub fn holding(&self) -> bool {
        self.ticks.holding
    }

    /// Whether the vehicle has powered off.
    pub fn finished(&self) -> bool {
        self.phase == Phase::Finished
    }

    /// The end-of-flight report (no serial counters: the caller owns the line).
    pub fn report(&self) -> FirmwareReport {
        FirmwareReport {
            counters: self.port.counters,
            phase: self.phase,
            serial: None,
        }
    }

    /// How the vehicle differs from the blob's training envelope, when the
    /// firmware refused it ([`Phase::WrongVehicle`]).
    pub fn envelope_mismatch(&self) -> Option<crate::format::EnvelopeMismatch> {
        self.envelope_mismatch
    }

    /// The vehicle as the firmware flies it: the `TRK_*` parameters, or
    /// for those the autopilot does not have (after `params_timeout_ms`),
    /// the blob's envelope and the documented defaults.
    pub fn vehicle_spec(&self) -> VehicleSpec {
        self.params.vehicle_spec()
    }

    /// Handles one received datagram at `now_ms`.
    pub fn on_datagram(&mut self, now_ms: u64, bytes: &[u8], out: &mut Outbox) {
        let mut frames = Frames::new(bytes);
        for item in frames.by_ref() {
            match item {
                Ok(frame) => {
                    self.port.counters.rx.frames += 1;
                    if let Some(v) = self.verifier.as_mut() {
                        match v.check(&frame) {
                            Ok(()) => self.port.enc.advance_signing_time(v.newest()),
                            Err(e) => {
                                self.port.counters.rx.count_refused(e);
                                continue;
                            }
                        }
                    }
                    self.on_frame(now_ms, &frame, out);
                }
                Err(e) => self.port.counters.rx.count(e),
            }
        }
        self.port.counters.rx.garbage_bytes += frames.garbage_bytes();
    }

    /// Lets time pass: heartbeats, retries, staleness, set-up timeouts.
    /// Call it often (every few milliseconds) and whenever a receive times
    /// out.
    pub fn poll(&mut self, now_ms: u64, out: &mut Outbox) {
        if now_ms >= self.next_heartbeat_ms {
            self.next_heartbeat_ms = now_ms + self.cfg.heartbeat_ms;
            let hb = HEARTBEAT_DATA {
                custom_mode: 0,
                mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
                autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                base_mode: MavModeFlag::empty(),
                system_status: MavState::MAV_STATE_ACTIVE,
                mavlink_version: 3,
            };
            self.port.send(&hb, out);
        }
        if !self.vehicle.known || self.phase.is_final() {
            return;
        }
        // The parameter client reads only in the Params phase, where no
        // other service has work: its timeout ends the phase, or it retries.
        let blob = self.agent.blob();
        if let Some(event) = self
            .params
            .poll(now_ms, &self.cfg, blob, &mut self.port, out)
        {
            self.on_params_event(now_ms, event, out);
            return;
        }
        if let Some(step) = self.phase.setup_step() {
            if now_ms.saturating_sub(self.phase_since_ms) >= self.cfg.setup_timeout_ms {
                self.fail(now_ms, SetupFailure::Timeout { step });
                return;
            }
        }
        self.hold_if_stale(now_ms, out);
        let retry_ms = self.cfg.retry_ms;
        self.command.poll(now_ms, retry_ms, &mut self.port, out);
        self.fence.poll(now_ms, retry_ms, &mut self.port, out);
    }

    /// The router: each message to the service or handler that owns it.
    fn on_frame(&mut self, now_ms: u64, frame: &RawFrame<'_>, out: &mut Outbox) {
        let msg = match frame.decode() {
            Ok(m) => m,
            Err(_) => {
                self.port.counters.rx.malformed += 1;
                return;
            }
        };
        if frame.system_id != wire::VEHICLE_SYSTEM {
            self.port.counters.rx.ignored += 1;
            return;
        }
        let from_autopilot = frame.component_id == wire::AUTOPILOT_COMPONENT;
        let from_camera = frame.component_id == wire::CAMERA_COMPONENT;
        match msg {
            MavMessage::HEARTBEAT(h) if from_autopilot => {
                if let Some(event) = self.on_heartbeat(&h) {
                    self.on_vehicle_event(now_ms, event, out);
                }
            }
            MavMessage::PARAM_VALUE(p) if from_autopilot => {
                let id = p.param_id.to_str().unwrap_or("");
                match Param::from_name(id.as_bytes()) {
                    Some(param) => {
                        let counters = &mut self.port.counters;
                        if let Some(event) = self.params.on_value(param, p.param_value, counters) {
                            self.on_params_event(now_ms, event, out);
                        }
                    }
                    None => self.port.counters.rx.ignored += 1,
                }
            }
            MavMessage::MISSION_COUNT(c)
                if from_autopilot && for_me(c.target_system, c.target_component) =>
            {
                let event = self.fence.on_count(now_ms, &c, &mut self.port, out);
                self.on_fence_event(now_ms, event, out);
            }
            MavMessage::MISSION_ITEM_INT(item)
                if from_autopilot && for_me(item.target_system, item.target_component) =>
            {
                let event = self.fence.on_item(now_ms, &item, &mut self.port, out);
                self.on_fence_event(now_ms, event, out);
            }
            MavMessage::MISSION_ACK(a)
                if from_autopilot && for_me(a.target_system, a.target_component) =>
            {
                self.fence.on_ack(now_ms, &a, &mut self.port, out)
            }
            MavMessage::MISSION_CURRENT(m) if from_autopilot => {
                self.ticks.vehicle_fence_id = m.fence_id
            }
            MavMessage::HOME_POSITION(h) if from_autopilot => {
                self.fence.on_home(&h, &mut self.port.counters)
            }
            MavMessage::NAMED_VALUE_INT(v)
                if from_autopilot && v.name.to_str() == Ok(wire::FENCE_VALUE_NAME) =>
            {
                self.on_fence_stamp(now_ms, &v, out)
            }
            MavMessage::DEBUG_FLOAT_ARRAY(a)
                if from_autopilot && a.name.to_str() == Ok(wire::MOVES_ARRAY_NAME) =>
            {
                self.on_moves(now_ms, &a, out)
            }
            MavMessage::COMMAND_ACK(a) if from_autopilot => {
                let counters = &mut self.port.counters;
                if let Some(event) = self.command.on_ack(a.command, a.result, counters) {
                    self.on_command_event(now_ms, event, out);
                }
            }
            MavMessage::LANDING_TARGET(lt) => self.on_landing_target(now_ms, &lt, out),
            MavMessage::DATA_TRANSMISSION_HANDSHAKE(h) if from_camera => {
                self.on_image_handshake(&h)
            }
            MavMessage::ENCAPSULATED_DATA(d) if from_camera => {
                self.on_image_packet(now_ms, &d, out)
            }
            MavMessage::LOCAL_POSITION_NED(lp) if from_autopilot => {
                self.on_telemetry(now_ms, &lp, out)
            }
            _ => self.port.counters.rx.ignored += 1,
        }
    }

    // The state machine: what each event does to the phase. Nothing else
    // writes `self.phase`.

    fn set_phase(&mut self, now_ms: u64, phase: Phase) {
        self.phase = phase;
        self.phase_since_ms = now_ms;
        // What lasts one phase only.
        self.mode_doubt_since = None;
        self.stream_start_ms = None;
        self.resuming = false;
        self.takeoff_seen = false;
        self.override_heartbeats = 0;
    }

    /// Gives up for good: no service goes on, no tick is decided.
    fn fail(&mut self, now_ms: u64, why: SetupFailure) {
        self.set_phase(now_ms, Phase::Failed(why));
        self.stop_services();
        self.ticks.pending_decision = None;
    }

    /// Ends every service's work in progress (what each has learnt stays).
    fn stop_services(&mut self) {
        self.params.cancel();
        self.fence.cancel();
        self.command.cancel();
    }

    fn enter_tracking(&mut self, now_ms: u64) {
        self.set_phase(now_ms, Phase::Tracking);
        self.vehicle.offboard = true;
        self.port.counters.offboard_engaged += 1;
    }

    fn on_vehicle_event(&mut self, now_ms: u64, event: VehicleEvent, out: &mut Outbox) {
        match event {
            VehicleEvent::Unsupported { autopilot } => {
                self.fail(now_ms, SetupFailure::UnsupportedAutopilot { autopilot })
            }
            VehicleEvent::PoweredOff => {
                self.set_phase(now_ms, Phase::Finished);
                self.stop_services();
            }
            VehicleEvent::Appeared => {
                self.set_phase(now_ms, Phase::Params);
                self.params = ParamClient::start(now_ms, &mut self.port, out);
            }
            VehicleEvent::Landed => {
                // The vehicle ended the flight (landed and disarmed): fly the
                // next one from a fresh map.
                self.port.counters.flights += 1;
                self.command.cancel();
                self.ticks.pending_decision = None;
                self.set_phase(now_ms, Phase::Fence);
                self.fence.start(now_ms, &mut self.port, out);
            }
            VehicleEvent::OffboardLost => {
                // A failsafe took the vehicle out of offboard: stream again, then ask.
                self.port.counters.offboard_lost += 1;
                self.ticks.pending_decision = None;
                self.set_phase(now_ms, Phase::Stream);
                self.resuming = true;
            }
            VehicleEvent::Overridden => {
                // Somebody else is in command: hold off until they hand
                // the vehicle back (docs/mavlink.md, "Yielding").
                self.port.counters.yielded += 1;
                self.ticks.pending_decision = None;
                self.command.cancel();
                self.set_phase(now_ms, Phase::Yielded);
            }
            VehicleEvent::OffboardEngaged => self.enter_tracking(now_ms),
        }
    }

    /// The parameters are in, read or defaulted: the vehicle is checked
    /// against the blob's envelope before anything flies.
    fn on_params_event(&mut self, now_ms: u64, _event: ParamEvent, out: &mut Outbox) {
        match self.check_vehicle() {
            VehicleCheck::Impossible => self.fail(now_ms, SetupFailure::BadVehicle),
            VehicleCheck::Untrained(m) if !self.cfg.force_envelope => {
                self.envelope_mismatch = Some(m);
                self.set_phase(now_ms, Phase::WrongVehicle);
            }
            VehicleCheck::Untrained(_) | VehicleCheck::Trained => {
                self.set_phase(now_ms, Phase::Fence);
                self.fence.start(now_ms, &mut self.port, out);
            }
        }
    }

    fn on_fence_event(&mut self, now_ms: u64, event: Option<FenceEvent>, out: &mut Outbox) {
        match event {
            Some(FenceEvent::Done { arena, bounded }) => {
                let new_flight = self.phase == Phase::Fence;
                match self.roads.on_fence(arena, bounded, new_flight) {
                    Ok(spread) => self.camera_on_fence(spread),
                    Err(node) => {
                        self.fail(now_ms, SetupFailure::RoadMapOutsideFence { node });
                        return;
                    }
                }
                match self.phase {
                    Phase::Fence => {
                        // A new flight: forget the last one (but not the
                        // answer to the newest tick, which the vehicle may
                        // still ask for).
                        self.agent.reset();
                        self.ticks.new_flight();
                        if self.vehicle.autopilot == Some(Autopilot::ArduPilot) {
                            self.set_phase(now_ms, Phase::Mode);
                            self.request_mode(now_ms, out);
                        } else {
                            self.set_phase(now_ms, Phase::Arm);
                            self.send_arm(now_ms, out);
                        }
                    }
                    Phase::Tracking => self.try_decide(now_ms, out),
                    _ => {}
                }
            }
            Some(FenceEvent::NeedsHome) if self.command.idle() => self.request_home(now_ms, out),
            Some(FenceEvent::Refused(why)) => self.fail(now_ms, why),
            // Nothing to do yet, or a command in flight (as a rule the home
            // request itself): the item's retry comes back here.
            None | Some(FenceEvent::NeedsHome) => {}
        }
    }

    fn on_command_event(&mut self, now_ms: u64, event: CommandEvent, out: &mut Outbox) {
        let (CommandEvent::Acked(command) | CommandEvent::Refused(command)) = event;
        if command == MavCmd::MAV_CMD_DO_SET_MODE {
            // Answered either way: the mode is no longer in doubt.
            self.mode_doubt_since = None;
        }
        if let CommandEvent::Refused(_) = event {
            // Still pending: the sender asks again until the set-up timeout.
            return;
        }
        match (self.phase, command) {
            (Phase::Mode, MavCmd::MAV_CMD_DO_SET_MODE) => {
                self.set_phase(now_ms, Phase::Arm);
                self.send_arm(now_ms, out);
            }
            (Phase::Arm, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM) => {
                self.vehicle.armed = true;
                self.set_phase(now_ms, Phase::Takeoff);
                self.send_takeoff(now_ms, out);
            }
            (Phase::Takeoff, MavCmd::MAV_CMD_NAV_TAKEOFF) => {
                if self.vehicle.autopilot == Some(Autopilot::ArduPilot) {
                    // Already in GUIDED: setpoints fly from now on.
                    self.enter_tracking(now_ms);
                } else {
                    self.set_phase(now_ms, Phase::Stream);
                }
            }
            (Phase::Stream, MavCmd::MAV_CMD_DO_SET_MODE) => self.enter_tracking(now_ms),
            _ => {}
        }
    }

    /// Forgets the flight after an autopilot reboot and sets up again:
    /// every service and the tick answering are rebuilt whole, so nothing
    /// learnt from the last boot survives it.
    fn rebooted(&mut self, now_ms: u64, out: &mut Outbox) {
        self.port.counters.reboots += 1;
        self.agent.reset();
        self.envelope_mismatch = None;
        self.fence.reset();
        self.command = CommandSender::new();
        self.ticks = Ticks::new();
        self.set_phase(now_ms, Phase::Params);
        self.params = ParamClient::start(now_ms, &mut self.port, out);
    }
}

/// Whether a message's target is this firmware (0 is a broadcast).
fn for_me(system: u8, component: u8) -> bool {
    (system == wire::VEHICLE_SYSTEM || system == 0)
        && (component == wire::FIRMWARE_COMPONENT || component == 0)
}

#[cfg(all(test, feature = "std"))]
mod tests {
    use mavlink::dialects::common::{MavAutopilot, MavModeFlag, MavState, MavType, HEARTBEAT_DATA};
    use proptest::prelude::*;

    use super::{Outbox, Phase};
    use crate::link::firmware::harness::{firmware, Harness};
    use crate::link::firmware::FirmwareConfig;
    use crate::link::frame::{Encoder, Frames};
    use crate::link::signing::{SigningKey, Verifier};

    /// With a key, unsigned and badly signed frames are dropped before the
    /// state machine sees them, and what the firmware sends is signed.
    #[test]
    fn with_signing_only_frames_signed_with_the_key_count() {
        let key = SigningKey {
            secret: [42; 32],
            link_id: 1,
        };
        let cfg = FirmwareConfig {
            signing: Some(key),
            ..FirmwareConfig::default()
        };
        let mut b = Harness::new(cfg);
        b.heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, 0, false);
        assert_eq!(b.fw.phase(), Phase::WaitVehicle);
        assert_eq!(b.fw.counters().rx.unsigned, 1);
        b.ap.sign_with(SigningKey {
            secret: [41; 32],
            link_id: 0,
        });
        b.heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, 0, false);
        assert_eq!(b.fw.counters().rx.bad_signatures, 1);
        assert_eq!(b.fw.phase(), Phase::WaitVehicle);
        b.ap = Encoder::new(1, 1);
        b.ap.sign_with(SigningKey { link_id: 0, ..key });
        b.ap.advance_signing_time(1_000_000);
        let sent = {
            let mut frame = Outbox::new();
            b.ap.push(
                &HEARTBEAT_DATA {
                    custom_mode: 0,
                    mavtype: MavType::MAV_TYPE_QUADROTOR,
                    autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
                    base_mode: MavModeFlag::empty(),
                    system_status: MavState::MAV_STATE_ACTIVE,
                    mavlink_version: 3,
                },
                &mut frame,
            )
            .unwrap();
            let mut out = Outbox::new();
            b.fw.on_datagram(0, &frame, &mut out);
            out
        };
        assert_eq!(b.fw.phase(), Phase::Params);
        // The answer is signed with the key, after the vehicle's timestamp.
        let mut v = Verifier::new(&key);
        let answer = Frames::new(&sent).next().unwrap().unwrap();
        assert_eq!(v.check(&answer), Ok(()));
        assert!(answer.signature.unwrap().timestamp > 1_000_000);
    }

    proptest! {
        #[test]
        fn garbage_never_panics_or_moves_the_phase(bytes in proptest::collection::vec(any::<u8>(), 0..400), now in 0u64..10_000) {
            let mut fw = firmware();
            let mut out = Outbox::new();
            fw.on_datagram(now, &bytes, &mut out);
            fw.poll(now, &mut out);
            prop_assert_eq!(fw.phase(), Phase::WaitVehicle);
        }
    }
}
