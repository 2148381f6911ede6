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
//! for, never guessed. If the fence id changes (moving buildings, a new
//! layout), the map is downloaded again before the tick is answered.
//!
//! A tick is answered once: a repeated tick gets the cached answer, and if
//! telemetry stops for `stale_ms` the firmware repeats that answer (which
//! holds the vehicle there and keeps it in offboard) instead of deciding
//! again. Telemetry whose time goes back by more than `reboot_backstep_ms`
//! is an autopilot reboot: the firmware forgets the flight and sets up
//! again. Values that cannot be a vehicle (non-finite, absurd) are refused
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
//! [`FirmwareConfig`]).

use mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavState, MavType, HEARTBEAT_DATA,
};

use crate::agent::{Agent, Decision};
use crate::link::command::{CommandEvent, CommandSender};
use crate::link::fence::{FenceClient, FenceEvent, Map};
use crate::link::frame::{Encoder, Frames, RawFrame};
use crate::link::params::{ParamClient, ParamEvent};
use crate::link::signing::{SignatureError, Verifier};
use crate::link::wire::{self, Param};
use crate::perception::VehicleSpec;

mod answer;
mod config;
mod phase;
mod port;
mod report;
mod setup;

use answer::Ticks;
use setup::{Vehicle, VehicleCheck, VehicleEvent};

pub use crate::limits::{MAX_FRAMES_PER_CALL, OUTBOX_CAPACITY};
pub use answer::{clamp_to_envelope, move_target};
pub use config::FirmwareConfig;
pub use phase::{Phase, SetupFailure, SetupStep};
pub(crate) use port::Port;
pub use report::{FirmwareCounters, FirmwareReport};
pub use setup::Autopilot;

/// One outgoing datagram: frames appended by a call, sent by the caller.
pub type Outbox = heapless::Vec<u8, OUTBOX_CAPACITY>;

/// The tracking firmware: an [`Agent`] behind a MAVLink link.
#[derive(Clone, Debug)]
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
    next_heartbeat_ms: u64,
    /// What the vehicle's heartbeats said.
    vehicle: Vehicle,
    envelope_mismatch: Option<crate::format::EnvelopeMismatch>,
    params: ParamClient,
    fence: FenceClient,
    command: CommandSender,
    /// The map of the last completed fence download.
    map: Option<Map>,
    /// Tick answering: telemetry, camera, the answers given.
    ticks: Ticks,
    last_decision: Option<Decision>,
}

impl<'a> Firmware<'a> {
    /// A firmware flying `agent`, speaking as system 1, component 191. The
    /// agent's sweep is switched as `cfg.sweep` says.
    pub fn new(mut agent: Agent<'a>, cfg: FirmwareConfig) -> Firmware<'a> {
        agent.set_sweep(cfg.sweep);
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
            next_heartbeat_ms: 0,
            vehicle: Vehicle::new(),
            envelope_mismatch: None,
            params: ParamClient::new(),
            fence: FenceClient::new(),
            command: CommandSender::new(),
            map: None,
            ticks: Ticks::new(),
            last_decision: None,
        }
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
            shield_interventions: self.agent.shield_interventions(),
            shield_collision_blocks: self.agent.shield_collision_blocks(),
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
                            Err(SignatureError::Unsigned) => {
                                self.port.counters.rx.unsigned += 1;
                                continue;
                            }
                            Err(_) => {
                                self.port.counters.rx.bad_signatures += 1;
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
            MavMessage::COMMAND_ACK(a) if from_autopilot => {
                let counters = &mut self.port.counters;
                if let Some(event) = self.command.on_ack(a.command, a.result, counters) {
                    self.on_command_event(now_ms, event, out);
                }
            }
            MavMessage::LANDING_TARGET(lt) => self.on_landing_target(now_ms, &lt, out),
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
            Some(FenceEvent::Done(map)) => {
                self.map = Some(map);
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
        self.map = None;
        self.fence = FenceClient::new();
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
    use mavlink::dialects::common::{
        MavFrame, MavMissionResult, MavMissionType, MavResult, HOME_POSITION_DATA,
        LANDING_TARGET_DATA, LOCAL_POSITION_NED_DATA, MISSION_COUNT_DATA, MISSION_ITEM_INT_DATA,
        NAMED_VALUE_INT_DATA, SET_POSITION_TARGET_LOCAL_NED_DATA,
    };
    use mavlink::MessageData;
    use proptest::prelude::*;

    use super::*;
    use crate::action::Action;
    use crate::host::{default_blob, DEFAULT_SEED};
    use crate::limits::MAX_FENCE_ITEMS;
    use crate::link::fence::NO_FLY_HEIGHT_M;
    use crate::link::signing::SigningKey;
    use crate::link::wire::{ardupilot, px4};
    use crate::{ActionSet, Blob};

    fn bytes() -> &'static [u8] {
        let (_, _, b) = default_blob(ActionSet::Paper, DEFAULT_SEED);
        Box::leak(b.into_boxed_slice())
    }

    fn firmware() -> Firmware<'static> {
        Firmware::new(
            Agent::new(Blob::load(bytes()).unwrap()),
            FirmwareConfig::default(),
        )
    }

    fn vehicle_heartbeat(custom_mode: u32, armed: bool, state: MavState) -> Outbox {
        let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if armed {
            base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        let hb = HEARTBEAT_DATA {
            custom_mode,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: base,
            system_status: state,
            mavlink_version: 3,
        };
        let mut out = Outbox::new();
        Encoder::new(1, 1).push(&hb, &mut out).unwrap();
        out
    }

    fn sent_ids(out: &Outbox) -> heapless::Vec<u32, 16> {
        let mut ids = heapless::Vec::new();
        for f in Frames::new(out).flatten() {
            let _ = ids.push(f.message_id);
        }
        ids
    }

    #[test]
    fn heartbeat_first_then_parameters() {
        let mut fw = firmware();
        let mut out = Outbox::new();
        fw.poll(0, &mut out);
        assert_eq!(sent_ids(&out).as_slice(), &[0], "own heartbeat");
        out.clear();
        fw.on_datagram(
            1,
            &vehicle_heartbeat(0, false, MavState::MAV_STATE_STANDBY),
            &mut out,
        );
        assert_eq!(fw.phase(), Phase::Params);
        assert_eq!(sent_ids(&out).as_slice(), &[21], "PARAM_REQUEST_LIST");
    }

    #[test]
    fn poweroff_finishes() {
        let mut fw = firmware();
        let mut out = Outbox::new();
        fw.on_datagram(
            0,
            &vehicle_heartbeat(0, false, MavState::MAV_STATE_STANDBY),
            &mut out,
        );
        fw.on_datagram(
            1,
            &vehicle_heartbeat(0, false, MavState::MAV_STATE_POWEROFF),
            &mut out,
        );
        assert!(fw.finished());
    }

    #[test]
    fn moves_are_one_step_or_one_level() {
        let spec = VehicleSpec {
            step_m: 2.0,
            h_min_m: 5.0,
            h_max_m: 40.0,
            n_levels: 8,
            fov_half_angle_rad: 0.5,
            margin_m: 10.0,
            hold_enabled: false,
        };
        let p = [10.0, 20.0, 25.0];
        assert_eq!(move_target(p, Action::North, &spec), [10.0, 22.0, 25.0]);
        assert_eq!(move_target(p, Action::West, &spec), [8.0, 20.0, 25.0]);
        assert_eq!(move_target(p, Action::Up, &spec), [10.0, 20.0, 30.0]);
        assert_eq!(move_target(p, Action::Hold, &spec), p);
    }

    /// A hand-driven autopilot: frames in, the firmware's answers decoded.
    struct Bench {
        fw: Firmware<'static>,
        ap: Encoder,
        camera: Encoder,
        now: u64,
    }

    impl Bench {
        fn new(cfg: FirmwareConfig) -> Bench {
            Bench {
                fw: Firmware::new(Agent::new(Blob::load(bytes()).unwrap()), cfg),
                ap: Encoder::new(1, 1),
                camera: Encoder::new(1, 100),
                now: 0,
            }
        }

        fn answers(out: &Outbox) -> Vec<MavMessage> {
            Frames::new(out)
                .flatten()
                .filter_map(|f| f.decode().ok())
                .collect()
        }

        fn from<D: MessageData>(&mut self, camera: bool, msg: &D) -> Vec<MavMessage> {
            let mut frame = Outbox::new();
            let enc = if camera {
                &mut self.camera
            } else {
                &mut self.ap
            };
            enc.push(msg, &mut frame).unwrap();
            let mut out = Outbox::new();
            self.fw.on_datagram(self.now, &frame, &mut out);
            Bench::answers(&out)
        }

        fn send<D: MessageData>(&mut self, msg: &D) -> Vec<MavMessage> {
            self.from(false, msg)
        }

        fn poll(&mut self, ms: u64) -> Vec<MavMessage> {
            self.now += ms;
            let mut out = Outbox::new();
            self.fw.poll(self.now, &mut out);
            Bench::answers(&out)
        }

        fn heartbeat(
            &mut self,
            autopilot: MavAutopilot,
            custom_mode: u32,
            armed: bool,
        ) -> Vec<MavMessage> {
            let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
            if armed {
                base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
            }
            self.send(&HEARTBEAT_DATA {
                custom_mode,
                mavtype: MavType::MAV_TYPE_QUADROTOR,
                autopilot,
                base_mode: base,
                system_status: MavState::MAV_STATE_ACTIVE,
                mavlink_version: 3,
            })
        }

        fn position(&mut self, time_ms: u32, world: [f32; 3]) -> Vec<MavMessage> {
            let ned = wire::ned_from_world(world);
            self.send(&LOCAL_POSITION_NED_DATA {
                time_boot_ms: time_ms,
                x: ned[0],
                y: ned[1],
                z: ned[2],
                ..Default::default()
            })
        }

        fn camera(&mut self, time_ms: u32, rel_world: Option<[f32; 3]>) -> Vec<MavMessage> {
            let ned = wire::ned_from_world(rel_world.unwrap_or([0.0; 3]));
            self.from(
                true,
                &LANDING_TARGET_DATA {
                    time_usec: u64::from(time_ms) * 1000,
                    frame: MavFrame::MAV_FRAME_LOCAL_OFFSET_NED,
                    x: ned[0],
                    y: ned[1],
                    z: ned[2],
                    position_valid: if rel_world.is_some() {
                        mavlink::dialects::common::MavBool::MAV_BOOL_TRUE
                    } else {
                        mavlink::dialects::common::MavBool::MAV_BOOL_FALSE
                    },
                    ..Default::default()
                },
            )
        }

        fn ack(&mut self, command: MavCmd) -> Vec<MavMessage> {
            self.send(&mavlink::dialects::common::COMMAND_ACK_DATA {
                command,
                result: MavResult::MAV_RESULT_ACCEPTED,
                ..Default::default()
            })
        }

        fn fence_count(&mut self, count: u16) -> Vec<MavMessage> {
            self.send(&MISSION_COUNT_DATA {
                count,
                target_system: 1,
                target_component: 191,
                mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
                opaque_id: 0,
            })
        }

        #[allow(clippy::too_many_arguments)]
        fn fence_item(
            &mut self,
            seq: u16,
            frame: MavFrame,
            command: MavCmd,
            x: i32,
            y: i32,
            r: f32,
            z: f32,
        ) -> Vec<MavMessage> {
            self.send(&MISSION_ITEM_INT_DATA {
                seq,
                frame,
                command,
                param1: r,
                x,
                y,
                z,
                target_system: 1,
                target_component: 191,
                mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
                ..Default::default()
            })
        }

        /// A foreign PX4 (no `TRK_*` parameters) up to tracking, with an
        /// empty fence: the firmware flies the blob's envelope.
        /// A PX4 set up, armed and taken off: streaming before offboard.
        fn px4_streaming(cfg: FirmwareConfig) -> Bench {
            let mut b = Bench::new(cfg);
            b.heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, 0, false);
            b.poll(cfg.params_timeout_ms);
            assert_eq!(b.fw.phase(), Phase::Fence);
            b.fence_count(0);
            assert_eq!(b.fw.phase(), Phase::Arm);
            b.ack(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM);
            b.ack(MavCmd::MAV_CMD_NAV_TAKEOFF);
            assert_eq!(b.fw.phase(), Phase::Stream);
            b
        }

        fn px4_tracking(cfg: FirmwareConfig) -> Bench {
            let mut b = Bench::px4_streaming(cfg);
            b.heartbeat(
                MavAutopilot::MAV_AUTOPILOT_PX4,
                px4::custom_mode(px4::MAIN_OFFBOARD, 0),
                true,
            );
            assert_eq!(b.fw.phase(), Phase::Tracking);
            b
        }
    }

    fn setpoints(msgs: &[MavMessage]) -> Vec<SET_POSITION_TARGET_LOCAL_NED_DATA> {
        msgs.iter()
            .filter_map(|m| match m {
                MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp) => Some(sp.clone()),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn an_autopilot_without_trk_parameters_is_flown_as_the_blobs_envelope() {
        let cfg = FirmwareConfig::default();
        let mut b = Bench::new(cfg);
        b.heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, 0, false);
        assert_eq!(b.fw.phase(), Phase::Params);
        b.poll(cfg.params_timeout_ms - 1);
        assert_eq!(b.fw.phase(), Phase::Params, "still asking");
        b.poll(1);
        assert_eq!(b.fw.phase(), Phase::Fence);
        assert_eq!(b.fw.counters().params_defaulted, Param::COUNT as u64);
        let spec = b.fw.vehicle_spec();
        let e = crate::format::TrainedVehicle::PAPER;
        assert_eq!(
            (spec.step_m, spec.h_min_m, spec.h_max_m),
            (e.step_m, e.h_min_m, e.h_max_m)
        );
        assert_eq!(b.fw.tick_ms(), cfg.default_tick_ms);
    }

    #[test]
    fn broken_parameters_are_refused_and_counted() {
        let mut b = Bench::new(FirmwareConfig::default());
        b.heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, 0, false);
        for (name, v) in [
            ("TRK_STEP_M", f32::NAN),
            ("TRK_STEP_M", 1e30),
            ("TRK_NLEVELS", 2.5),
        ] {
            b.send(&mavlink::dialects::common::PARAM_VALUE_DATA {
                param_value: v,
                param_id: name.into(),
                ..Default::default()
            });
        }
        assert_eq!(b.fw.counters().rejected_params, 3);
        assert!(b.fw.params.values().iter().all(Option::is_none));
    }

    #[test]
    fn an_autopilot_that_is_neither_px4_nor_ardupilot_is_refused() {
        let mut b = Bench::new(FirmwareConfig::default());
        b.heartbeat(MavAutopilot::MAV_AUTOPILOT_GENERIC, 0, false);
        assert_eq!(
            b.fw.phase(),
            Phase::Failed(SetupFailure::UnsupportedAutopilot { autopilot: 0 })
        );
        assert!(b.fw.phase().is_final());
    }

    #[test]
    fn ardupilot_gets_guided_before_arming_and_no_px4_mode() {
        let cfg = FirmwareConfig::default();
        let mut b = Bench::new(cfg);
        b.heartbeat(MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA, 0, false);
        b.poll(cfg.params_timeout_ms);
        let sent = b.fence_count(0);
        assert_eq!(b.fw.phase(), Phase::Mode);
        let mode = sent.iter().find_map(|m| match m {
            MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_DO_SET_MODE => {
                Some((c.param1, c.param2))
            }
            _ => None,
        });
        assert_eq!(
            mode,
            Some((1.0, ardupilot::COPTER_GUIDED as f32)),
            "{sent:?}"
        );
        b.ack(MavCmd::MAV_CMD_DO_SET_MODE);
        assert_eq!(b.fw.phase(), Phase::Arm);
        b.ack(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM);
        b.ack(MavCmd::MAV_CMD_NAV_TAKEOFF);
        assert_eq!(b.fw.phase(), Phase::Tracking);
    }

    #[test]
    fn a_huge_fence_is_refused_with_a_nak_instead_of_requested() {
        let cfg = FirmwareConfig::default();
        let mut b = Bench::new(cfg);
        b.heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, 0, false);
        b.poll(cfg.params_timeout_ms);
        let sent = b.fence_count(u16::MAX);
        assert!(sent.iter().any(|m| matches!(m, MavMessage::MISSION_ACK(a) if a.mavtype == MavMissionResult::MAV_MISSION_NO_SPACE)), "{sent:?}");
        assert_eq!(
            b.fw.phase(),
            Phase::Failed(SetupFailure::FenceTooLarge {
                count: u16::MAX,
                max: MAX_FENCE_ITEMS as u16
            })
        );
    }

    #[test]
    fn a_set_up_step_that_never_ends_times_out() {
        let cfg = FirmwareConfig::default();
        let mut b = Bench::new(cfg);
        b.heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, 0, false);
        b.poll(cfg.params_timeout_ms);
        b.fence_count(0);
        assert_eq!(b.fw.phase(), Phase::Arm);
        for _ in 0..(cfg.setup_timeout_ms / cfg.retry_ms) {
            b.poll(cfg.retry_ms);
        }
        assert_eq!(
            b.fw.phase(),
            Phase::Failed(SetupFailure::Timeout {
                step: SetupStep::Arm
            })
        );
    }

    #[test]
    fn a_global_fence_is_placed_through_the_home_position() {
        let cfg = FirmwareConfig::default();
        let mut b = Bench::new(cfg);
        b.heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, 0, false);
        b.poll(cfg.params_timeout_ms);
        b.fence_count(1);
        #[allow(deprecated)]
        let global = MavFrame::MAV_FRAME_GLOBAL_INT;
        let circle = MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION;
        // 0.0001 degrees north of home: 11.13 m.
        let (lat0, lon0) = (473_977_420, 85_455_940);
        let sent = b.fence_item(0, global, circle, lat0 + 1000, lon0, 5.0, 0.0);
        assert!(
            sent.iter().any(|m| matches!(m, MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_REQUEST_MESSAGE && c.param1 == 242.0)),
            "asks for home first: {sent:?}"
        );
        b.send(&HOME_POSITION_DATA {
            latitude: lat0,
            longitude: lon0,
            x: 10.0,
            y: 20.0,
            ..Default::default()
        });
        b.fence_item(0, global, circle, lat0 + 1000, lon0, 5.0, 0.0);
        assert_eq!(b.fw.phase(), Phase::Arm);
        let map = b.fw.map.as_ref().unwrap();
        let o = map.obstacles[0];
        assert_eq!(o.center_m[0], 20.0, "east: home's y");
        assert!((o.center_m[1] - (10.0 + 11.132)).abs() < 0.01, "{o:?}");
        assert_eq!(o.height_m, NO_FLY_HEIGHT_M);
    }

    #[test]
    fn a_fence_in_a_frame_that_cannot_be_placed_is_refused() {
        let cfg = FirmwareConfig::default();
        let mut b = Bench::new(cfg);
        b.heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, 0, false);
        b.poll(cfg.params_timeout_ms);
        b.fence_count(1);
        let sent = b.fence_item(
            0,
            MavFrame::MAV_FRAME_BODY_FRD,
            MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
            0,
            0,
            5.0,
            0.0,
        );
        assert!(sent.iter().any(|m| matches!(m, MavMessage::MISSION_ACK(a) if a.mavtype == MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME)));
        assert!(matches!(
            b.fw.phase(),
            Phase::Failed(SetupFailure::FenceFrame { seq: 0, frame: 12 })
        ));
    }

    #[test]
    fn telemetry_that_cannot_be_a_place_is_never_flown() {
        let mut b = Bench::px4_tracking(FirmwareConfig::default());
        for bad in [
            [f32::NAN, 0.0, 20.0],
            [0.0, f32::INFINITY, 20.0],
            [2e6, 0.0, 20.0],
        ] {
            let sent = b.position(1000, bad);
            assert!(setpoints(&sent).is_empty());
        }
        assert_eq!(b.fw.counters().rejected_telemetry, 3);
        assert_eq!(b.fw.counters().decisions, 0);
    }

    /// A camera stamping 3 ms before the position is matched to it; one
    /// 30 ms older is not; the decisions follow the tick (100 ms), not the
    /// 30 Hz telemetry.
    #[test]
    fn a_skewed_camera_is_matched_and_fast_telemetry_decides_once_a_tick() {
        let mut b = Bench::px4_tracking(FirmwareConfig::default());
        for k in 0..30u32 {
            let t = 1000 + k * 33;
            b.camera(t - 3, Some([2.0, 1.0, -20.0]));
            b.position(t, [50.0, 50.0, 20.0]);
            if k % 3 == 0 {
                assert!(
                    b.fw.agent().tracker().visible(),
                    "sample {k}: the skewed report counts"
                );
            }
        }
        assert_eq!(b.fw.counters().decisions, 10);
        assert_eq!(b.fw.counters().telemetry_between_decisions, 20);
        assert_eq!(b.fw.counters().camera_unmatched, 0);
        // A report 30 ms off belongs to no sample.
        b.camera(2000 - 30, Some([2.0, 1.0, -20.0]));
        b.position(2000, [50.0, 50.0, 20.0]);
        assert_eq!(b.fw.counters().camera_unmatched, 1);
        assert!(!b.fw.agent().tracker().visible());
    }

    #[test]
    fn a_held_tick_repeats_its_answer_and_never_replaces_it() {
        let cfg = FirmwareConfig::default();
        let mut b = Bench::px4_tracking(cfg);
        let first = setpoints(&b.position(1000, [50.0, 50.0, 20.0]));
        assert_eq!(first.len(), 1);
        // Telemetry stops: every resend is that answer, stamped that tick.
        for _ in 0..10 {
            for sp in setpoints(&b.poll(cfg.hold_resend_ms)) {
                assert_eq!(
                    (sp.time_boot_ms, sp.x, sp.y, sp.z),
                    (first[0].time_boot_ms, first[0].x, first[0].y, first[0].z)
                );
            }
        }
        assert!(b.fw.holding());
        // The tick comes again: the same answer.
        let again = setpoints(&b.position(1000, [50.0, 50.0, 20.0]));
        assert_eq!(
            (again[0].x, again[0].y, again[0].z),
            (first[0].x, first[0].y, first[0].z)
        );
        assert_eq!(b.fw.counters().decisions, 1);
    }

    #[test]
    fn time_going_back_is_a_reboot_and_the_firmware_sets_up_again() {
        let cfg = FirmwareConfig::default();
        let mut b = Bench::px4_tracking(cfg);
        b.position(6000, [50.0, 50.0, 20.0]);
        assert_eq!(b.fw.counters().decisions, 1);
        // A reordered sample is only stale...
        b.position(5950, [50.0, 50.0, 20.0]);
        assert_eq!(b.fw.phase(), Phase::Tracking);
        // ...but the clock starting over is a reboot.
        b.position(100, [0.0, 0.0, 0.0]);
        assert_eq!(b.fw.counters().reboots, 1);
        assert_eq!(b.fw.phase(), Phase::Params);
        // And it does not freeze: after set-up, it decides at the new clock.
        b.poll(cfg.params_timeout_ms);
        b.fence_count(0);
        b.ack(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM);
        b.ack(MavCmd::MAV_CMD_NAV_TAKEOFF);
        b.heartbeat(
            MavAutopilot::MAV_AUTOPILOT_PX4,
            px4::custom_mode(px4::MAIN_OFFBOARD, 0),
            true,
        );
        let sent = b.position(200, [50.0, 50.0, 20.0]);
        assert_eq!(setpoints(&sent).len(), 1);
        assert_eq!(b.fw.counters().decisions, 2);
    }

    /// A single sample from the near future (within `reboot_backstep_ms`,
    /// so not a reboot) must not freeze the flight: in lockstep the vehicle
    /// asks for its real tick until answered, and the firmware, holding
    /// since, takes that tick instead of the one that never comes.
    #[test]
    fn a_timestamp_from_the_future_does_not_freeze_decisions() {
        let cfg = FirmwareConfig::default();
        let mut b = Bench::px4_tracking(cfg);
        b.position(6000, [50.0, 50.0, 20.0]);
        assert_eq!(b.fw.counters().decisions, 1);
        // A bogus time 600 ms ahead (answered: the firmware cannot tell yet).
        b.position(6600, [50.0, 50.0, 20.0]);
        // The real next tick, before the firmware has gone stale: stale.
        let early = b.position(6100, [50.0, 50.0, 20.0]);
        assert!(setpoints(&early).is_empty(), "{early:?}");
        assert_eq!(b.fw.counters().forward_jumps, 0);
        // The vehicle asks again and again for 6100: once holding, and
        // after three of those over `stale_ms`, the firmware answers it...
        b.poll(cfg.stale_ms + 1);
        for _ in 0..2 {
            let ignored = b.position(6100, [50.0, 50.0, 20.0]);
            assert!(setpoints(&ignored).iter().all(|s| s.time_boot_ms != 6100));
            b.poll(cfg.stale_ms / 2);
        }
        assert_eq!(b.fw.counters().forward_jumps, 0);
        let answered = b.position(6100, [50.0, 50.0, 20.0]);
        let sp = setpoints(&answered);
        assert_eq!(sp.len(), 1, "{answered:?}");
        assert_eq!(sp[0].time_boot_ms, 6100);
        assert_eq!(b.fw.counters().forward_jumps, 1);
        // ...and decides the ticks after.
        let next = b.position(6200, [50.0, 50.0, 20.0]);
        assert_eq!(setpoints(&next).len(), 1);
        assert_eq!(b.fw.phase(), Phase::Tracking);
        assert_eq!(b.fw.counters().reboots, 0);
    }

    /// The tick after the offboard request may be the vehicle's first in
    /// offboard: with the ack and that tick's heartbeat lost, it waits for
    /// the mode to be known instead of being answered with a hold (which the
    /// world would fly as its first move), and is decided once it is.
    #[test]
    fn the_tick_after_the_offboard_request_waits_for_the_mode() {
        let mut b = Bench::px4_streaming(FirmwareConfig::default());
        let requested = |msgs: &[MavMessage]| {
            msgs.iter().any(|m| {
                matches!(m, MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_DO_SET_MODE)
            })
        };
        let mut t = 1000;
        loop {
            let sent = b.position(t, [50.0, 50.0, 20.0]);
            assert_eq!(setpoints(&sent).len(), 1, "streaming at {t}");
            t += 100;
            if requested(&sent) {
                break;
            }
        }
        let unanswered = b.position(t, [50.0, 50.0, 20.0]);
        assert!(setpoints(&unanswered).is_empty(), "{unanswered:?}");
        assert_eq!(b.fw.counters().ticks_awaiting_mode, 1);
        // The tick again, after a fresh heartbeat: offboard. Decided.
        b.heartbeat(
            MavAutopilot::MAV_AUTOPILOT_PX4,
            px4::custom_mode(px4::MAIN_OFFBOARD, 0),
            true,
        );
        assert_eq!(b.fw.phase(), Phase::Tracking);
        let decided = b.position(t, [50.0, 50.0, 20.0]);
        assert_eq!(setpoints(&decided).len(), 1, "{decided:?}");
        assert_eq!(b.fw.counters().decisions, 1);
    }

    /// A refused offboard request settles the doubt: streaming goes on.
    #[test]
    fn a_refused_offboard_request_streams_on() {
        let mut b = Bench::px4_streaming(FirmwareConfig::default());
        let mut t = 1000;
        for _ in 0..50 {
            let sent = b.position(t, [50.0, 50.0, 20.0]);
            t += 100;
            if sent
                .iter()
                .any(|m| matches!(m, MavMessage::COMMAND_LONG(_)))
            {
                break;
            }
        }
        assert_eq!(b.fw.phase(), Phase::Stream);
        b.send(&mavlink::dialects::common::COMMAND_ACK_DATA {
            command: MavCmd::MAV_CMD_DO_SET_MODE,
            result: MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
            ..Default::default()
        });
        let sent = b.position(t, [50.0, 50.0, 20.0]);
        assert_eq!(setpoints(&sent).len(), 1, "{sent:?}");
        assert_eq!(b.fw.counters().ticks_awaiting_mode, 0);
    }

    /// What a lossy link does (an old datagram delivered late, twice, after
    /// a cut) is not a jump: the newest tick stands and is not decided again.
    #[test]
    fn a_late_duplicated_datagram_after_a_cut_is_only_stale() {
        let cfg = FirmwareConfig::default();
        let mut b = Bench::px4_tracking(cfg);
        b.position(6000, [50.0, 50.0, 20.0]);
        b.position(6100, [50.0, 50.0, 20.0]);
        assert_eq!(b.fw.counters().decisions, 2);
        b.poll(cfg.stale_ms + 1);
        for _ in 0..2 {
            b.position(6000, [50.0, 50.0, 20.0]);
        }
        let again = b.position(6100, [50.0, 50.0, 20.0]);
        assert_eq!(b.fw.counters().forward_jumps, 0);
        assert_eq!(b.fw.counters().decisions, 2, "{again:?}");
        // The tick's own answer, repeated.
        assert!(setpoints(&again).iter().all(|s| s.time_boot_ms == 6100));
    }

    /// With tick reports, a tick waits for its camera report and fence
    /// stamp, in any order, and is decided once both are in.
    #[test]
    fn with_tick_reports_a_tick_waits_for_its_camera_and_fence_stamp() {
        let cfg = FirmwareConfig::default();
        let mut b = Bench::new(cfg);
        b.heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, 0, false);
        for p in Param::ALL {
            let v = match p {
                Param::StepM => 2.0,
                Param::HMinM => 5.0,
                Param::HMaxM => 40.0,
                Param::NLevels => 8.0,
                Param::FovRad => crate::format::TrainedVehicle::PAPER
                    .fov_half_angle_deg
                    .to_radians(),
                Param::MarginM | Param::Hold => 0.0,
                Param::TickMs => 100.0,
                Param::TickReports => 1.0,
            };
            b.send(&mavlink::dialects::common::PARAM_VALUE_DATA {
                param_value: v,
                param_id: p.name().into(),
                ..Default::default()
            });
        }
        assert_eq!(b.fw.phase(), Phase::Fence);
        b.fence_count(0);
        b.ack(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM);
        b.ack(MavCmd::MAV_CMD_NAV_TAKEOFF);
        b.heartbeat(
            MavAutopilot::MAV_AUTOPILOT_PX4,
            px4::custom_mode(px4::MAIN_OFFBOARD, 0),
            true,
        );
        assert_eq!(b.fw.phase(), Phase::Tracking);
        assert!(
            setpoints(&b.position(1000, [50.0, 50.0, 20.0])).is_empty(),
            "no camera yet"
        );
        assert!(
            setpoints(&b.camera(1000, None)).is_empty(),
            "no fence stamp yet"
        );
        let stamp = NAMED_VALUE_INT_DATA {
            time_boot_ms: 1000,
            value: 0,
            name: wire::FENCE_VALUE_NAME.into(),
        };
        assert_eq!(setpoints(&b.send(&stamp)).len(), 1, "decided");
        assert_eq!(b.fw.counters().decisions, 1);
    }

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
        let mut b = Bench::new(cfg);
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
