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

use mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavFrame, MavMessage, MavMissionResult, MavMissionType, MavModeFlag,
    MavResult, MavState, MavType, PositionTargetTypemask, COMMAND_LONG_DATA, HEARTBEAT_DATA,
    HOME_POSITION_DATA, LANDING_TARGET_DATA, LOCAL_POSITION_NED_DATA, MISSION_ACK_DATA,
    MISSION_COUNT_DATA, MISSION_ITEM_INT_DATA, MISSION_REQUEST_INT_DATA, MISSION_REQUEST_LIST_DATA,
    NAMED_VALUE_INT_DATA, PARAM_REQUEST_LIST_DATA, PARAM_REQUEST_READ_DATA,
    SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use mavlink::MessageData;

use crate::action::{Action, ActionSet, Setpoint};
use crate::agent::{Agent, Decision};
use crate::limits::{MAX_FENCE_ITEMS, MAX_OBSTACLES};
use crate::link::frame::{Encoder, Frames, RawFrame};
use crate::link::signing::{SignatureError, Verifier};
use crate::link::wire::{self, ardupilot, px4, Param};
use crate::perception::{Arena, Obstacle, Perception, VehicleSpec};

mod config;
mod phase;
mod report;

pub use crate::limits::{MAX_FRAMES_PER_CALL, OUTBOX_CAPACITY};
pub use config::FirmwareConfig;
pub use phase::{Phase, SetupFailure, SetupStep};
pub use report::{FirmwareCounters, FirmwareReport};

/// One outgoing datagram: frames appended by a call, sent by the caller.
pub type Outbox = heapless::Vec<u8, OUTBOX_CAPACITY>;

/// Largest position coordinate accepted from the autopilot, metres: beyond
/// it a LOCAL_POSITION_NED is a broken estimate, not a place.
const MAX_POSITION_M: f32 = 1.0e6;
/// Largest fence circle accepted, metres of radius.
const MAX_FENCE_RADIUS_M: f32 = 10_000.0;
/// Height given to a global-frame exclusion circle without a height (PX4's
/// fences have none): a no-fly column.
const NO_FLY_HEIGHT_M: f32 = 10_000.0;

/// The autopilot families the firmware knows how to fly.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Autopilot {
    /// PX4: offboard mode (custom main mode 6), after a setpoint stream.
    Px4,
    /// ArduPilot (ArduCopter): GUIDED mode (custom mode 4), before arming.
    ArduPilot,
}

#[derive(Clone, Copy, Debug)]
struct Telemetry {
    time_ms: u32,
    uav_m: [f32; 3],
    rx_ms: u64,
}

/// The camera's report for one instant: the target's offset from the
/// vehicle (world frame), or `None` when it says the target is not seen.
#[derive(Clone, Copy, Debug)]
struct CameraReport {
    time_ms: u32,
    target_from_uav_m: Option<[f32; 3]>,
}

/// The home position: its geodetic place and where it is in the local frame.
#[derive(Clone, Copy, Debug)]
struct Home {
    lat_e7: i32,
    lon_e7: i32,
    /// World frame (east, north), metres.
    local_m: [f32; 2],
}

impl Home {
    /// A global (degE7) place in the world frame (east, north), metres.
    fn local(&self, lat_e7: i32, lon_e7: i32) -> [f32; 2] {
        let about_home = wire::geo::Origin {
            lat_e7: self.lat_e7,
            lon_e7: self.lon_e7,
        };
        let [north, east] = about_home.offset_m(lat_e7, lon_e7);
        [
            self.local_m[0] + east as f32,
            self.local_m[1] + north as f32,
        ]
    }
}

#[derive(Clone, Copy, Debug)]
struct PendingCommand {
    command: MavCmd,
    params: [f32; 7],
    sent_ms: u64,
    confirmation: u8,
}

#[derive(Clone, Debug)]
struct Download {
    /// `None` until MISSION_COUNT arrives.
    count: Option<u16>,
    next: u16,
    opaque_id: u32,
    sent_ms: u64,
    arena_min: [f32; 2],
    arena_max: [f32; 2],
    vertices: u16,
    obstacles: heapless::Vec<Obstacle, MAX_OBSTACLES>,
}

#[derive(Clone, Debug)]
struct Map {
    fence_id: u32,
    arena: Arena,
    /// Whether the fence had an inclusion polygon (else `arena` is the
    /// runtime's degenerate one and bounds nothing).
    bounded: bool,
    obstacles: heapless::Vec<Obstacle, MAX_OBSTACLES>,
}

/// The tracking firmware: an [`Agent`] behind a MAVLink link.
#[derive(Clone, Debug)]
pub struct Firmware<'a> {
    cfg: FirmwareConfig,
    agent: Agent<'a>,
    enc: Encoder,
    verifier: Option<Verifier>,
    counters: FirmwareCounters,
    phase: Phase,
    phase_since_ms: u64,
    vehicle_known: bool,
    autopilot: Option<Autopilot>,
    armed: bool,
    offboard: bool,
    params: [Option<f32>; Param::COUNT],
    params_sent_ms: u64,
    envelope_mismatch: Option<crate::format::EnvelopeMismatch>,
    home: Option<Home>,
    map: Option<Map>,
    download: Option<Download>,
    vehicle_fence_id: u32,
    telemetry: Option<Telemetry>,
    camera: Option<CameraReport>,
    /// The fence id the vehicle stamped the newest tick with ([`Param::TickReports`]).
    tick_fence: Option<(u32, u32)>,
    pending_decision: Option<Telemetry>,
    next_decision_ms: Option<u32>,
    last_answer: Option<(u32, Setpoint)>,
    stream_start_ms: Option<u32>,
    command: Option<PendingCommand>,
    tick_origin_ms: Option<u32>,
    holding: bool,
    /// While holding: the older telemetry time the vehicle keeps sending,
    /// when it first came, and how often (see `on_telemetry`).
    older_streak: Option<(u32, u64, u32)>,
    /// When the offboard request went out from `Stream`, until its ack or a
    /// heartbeat says how it went (see `on_telemetry`).
    mode_doubt_since: Option<u64>,
    /// Whether `last_answer` is a decision (else a hold).
    last_answer_decided: bool,
    last_hold_ms: u64,
    next_heartbeat_ms: u64,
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
            enc,
            verifier: cfg.signing.as_ref().map(Verifier::new),
            counters: FirmwareCounters::default(),
            phase: Phase::WaitVehicle,
            phase_since_ms: 0,
            vehicle_known: false,
            autopilot: None,
            armed: false,
            offboard: false,
            params: [None; Param::COUNT],
            params_sent_ms: 0,
            envelope_mismatch: None,
            home: None,
            map: None,
            download: None,
            vehicle_fence_id: 0,
            telemetry: None,
            camera: None,
            tick_fence: None,
            pending_decision: None,
            next_decision_ms: None,
            last_answer: None,
            stream_start_ms: None,
            command: None,
            tick_origin_ms: None,
            holding: false,
            older_streak: None,
            mode_doubt_since: None,
            last_answer_decided: false,
            last_hold_ms: 0,
            next_heartbeat_ms: 0,
            last_decision: None,
        }
    }

    /// The current phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// What happened so far.
    pub fn counters(&self) -> &FirmwareCounters {
        &self.counters
    }

    /// The agent (its shield counter, its tracker).
    pub fn agent(&self) -> &Agent<'a> {
        &self.agent
    }

    /// The autopilot family, once its heartbeat has named it.
    pub fn autopilot(&self) -> Option<Autopilot> {
        self.autopilot
    }

    /// The last decision made, if any.
    pub fn last_decision(&self) -> Option<&Decision> {
        self.last_decision.as_ref()
    }

    /// Whether the firmware is holding because telemetry is stale.
    pub fn holding(&self) -> bool {
        self.holding
    }

    /// Whether the vehicle has powered off.
    pub fn finished(&self) -> bool {
        self.phase == Phase::Finished
    }

    /// The end-of-flight report (no serial counters: the caller owns the line).
    pub fn report(&self) -> FirmwareReport {
        FirmwareReport {
            counters: self.counters,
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
        let n_levels = self.param(Param::NLevels);
        VehicleSpec {
            step_m: self.param(Param::StepM),
            h_min_m: self.param(Param::HMinM),
            h_max_m: self.param(Param::HMaxM),
            // Saturating: NaN becomes 0, which the runtime treats as one level.
            n_levels: n_levels.clamp(0.0, f32::from(u16::MAX)) as u16,
            fov_half_angle_rad: self.param(Param::FovRad),
            margin_m: self.param(Param::MarginM),
            hold_enabled: self.param(Param::Hold) > 0.5,
        }
    }

    /// Handles one received datagram at `now_ms`.
    pub fn on_datagram(&mut self, now_ms: u64, bytes: &[u8], out: &mut Outbox) {
        let mut frames = Frames::new(bytes);
        for item in frames.by_ref() {
            match item {
                Ok(frame) => {
                    self.counters.rx.frames += 1;
                    if let Some(v) = self.verifier.as_mut() {
                        match v.check(&frame) {
                            Ok(()) => self.enc.advance_signing_time(v.newest()),
                            Err(SignatureError::Unsigned) => {
                                self.counters.rx.unsigned += 1;
                                continue;
                            }
                            Err(_) => {
                                self.counters.rx.bad_signatures += 1;
                                continue;
                            }
                        }
                    }
                    self.on_frame(now_ms, &frame, out);
                }
                Err(e) => self.counters.rx.count(e),
            }
        }
        self.counters.rx.garbage_bytes += frames.garbage_bytes();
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
            self.send(&hb, out);
        }
        if !self.vehicle_known || self.phase.is_final() {
            return;
        }
        let elapsed = now_ms.saturating_sub(self.phase_since_ms);
        if self.phase == Phase::Params && elapsed >= self.cfg.params_timeout_ms {
            self.default_missing_params(now_ms, out);
            return;
        }
        if let Some(step) = self.phase.setup_step() {
            if elapsed >= self.cfg.setup_timeout_ms {
                self.fail(now_ms, SetupFailure::Timeout { step });
                return;
            }
        }
        let flying = matches!(self.phase, Phase::Stream | Phase::Tracking);
        if let (true, Some(t)) = (flying, self.telemetry) {
            if now_ms.saturating_sub(t.rx_ms) > self.cfg.stale_ms {
                if !self.holding {
                    self.holding = true;
                    self.counters.stale_events += 1;
                    self.last_hold_ms = 0;
                }
                if now_ms.saturating_sub(self.last_hold_ms) >= self.cfg.hold_resend_ms {
                    self.last_hold_ms = now_ms;
                    // The answer already given, again: never a new answer
                    // for a tick (lockstep would take it as the tick's).
                    if let Some((time_ms, sp)) = self.last_answer {
                        self.counters.hold_setpoints += 1;
                        self.push_setpoint(time_ms, sp, out);
                    }
                }
            }
        }
        if let Some(c) = self.command {
            if now_ms.saturating_sub(c.sent_ms) >= self.cfg.retry_ms {
                self.counters.retries += 1;
                self.send_command(
                    now_ms,
                    c.command,
                    c.params,
                    c.confirmation.saturating_add(1),
                    out,
                );
            }
        }
        if self.phase == Phase::Params
            && now_ms.saturating_sub(self.params_sent_ms) >= self.cfg.retry_ms
        {
            self.counters.retries += 1;
            self.request_params(now_ms, out);
        }
        if let Some(d) = &self.download {
            if now_ms.saturating_sub(d.sent_ms) >= self.cfg.retry_ms {
                self.counters.retries += 1;
                self.request_fence_item(now_ms, out);
            }
        }
    }

    fn set_phase(&mut self, now_ms: u64, phase: Phase) {
        self.phase = phase;
        self.phase_since_ms = now_ms;
        self.mode_doubt_since = None;
    }

    fn fail(&mut self, now_ms: u64, why: SetupFailure) {
        self.set_phase(now_ms, Phase::Failed(why));
        self.command = None;
        self.download = None;
        self.pending_decision = None;
    }

    fn send<D: MessageData>(&mut self, msg: &D, out: &mut Outbox) {
        match self.enc.push(msg, out) {
            Ok(()) => self.counters.frames_sent += 1,
            Err(_) => self.counters.tx_overflow += 1,
        }
    }

    fn on_frame(&mut self, now_ms: u64, frame: &RawFrame<'_>, out: &mut Outbox) {
        let msg = match frame.decode() {
            Ok(m) => m,
            Err(_) => {
                self.counters.rx.malformed += 1;
                return;
            }
        };
        if frame.system_id != wire::VEHICLE_SYSTEM {
            self.counters.rx.ignored += 1;
            return;
        }
        let from_autopilot = frame.component_id == wire::AUTOPILOT_COMPONENT;
        match msg {
            MavMessage::HEARTBEAT(h) if from_autopilot => self.on_heartbeat(now_ms, &h, out),
            MavMessage::PARAM_VALUE(p) if from_autopilot => {
                let id = p.param_id.to_str().unwrap_or("");
                match Param::from_name(id.as_bytes()) {
                    Some(param) => self.on_param(now_ms, param, p.param_value, out),
                    None => self.counters.rx.ignored += 1,
                }
            }
            MavMessage::MISSION_COUNT(c)
                if from_autopilot && self.for_me(c.target_system, c.target_component) =>
            {
                self.on_mission_count(now_ms, &c, out)
            }
            MavMessage::MISSION_ITEM_INT(item)
                if from_autopilot && self.for_me(item.target_system, item.target_component) =>
            {
                self.on_mission_item(now_ms, &item, out)
            }
            MavMessage::MISSION_ACK(a)
                if from_autopilot && self.for_me(a.target_system, a.target_component) =>
            {
                self.on_mission_ack(now_ms, &a, out)
            }
            MavMessage::MISSION_CURRENT(m) if from_autopilot => self.vehicle_fence_id = m.fence_id,
            MavMessage::HOME_POSITION(h) if from_autopilot => self.on_home(&h),
            MavMessage::NAMED_VALUE_INT(v)
                if from_autopilot && v.name.to_str() == Ok(wire::FENCE_VALUE_NAME) =>
            {
                // The fence id is a counter; NAMED_VALUE_INT carries it as i32 bits.
                let stamp = (v.time_boot_ms, u32::from_ne_bytes(v.value.to_ne_bytes()));
                if self.tick_fence.is_none_or(|(t, _)| stamp.0 >= t) {
                    self.tick_fence = Some(stamp);
                    self.try_decide(now_ms, out);
                }
            }
            MavMessage::COMMAND_ACK(a) if from_autopilot => {
                self.on_ack(now_ms, a.command, a.result, out)
            }
            MavMessage::LANDING_TARGET(lt) => self.on_landing_target(now_ms, &lt, out),
            MavMessage::LOCAL_POSITION_NED(lp) if from_autopilot => {
                self.on_telemetry(now_ms, &lp, out)
            }
            _ => self.counters.rx.ignored += 1,
        }
    }

    fn for_me(&self, system: u8, component: u8) -> bool {
        (system == wire::VEHICLE_SYSTEM || system == 0)
            && (component == wire::FIRMWARE_COMPONENT || component == 0)
    }

    fn on_heartbeat(&mut self, now_ms: u64, h: &HEARTBEAT_DATA, out: &mut Outbox) {
        if matches!(
            h.mavtype,
            MavType::MAV_TYPE_GCS | MavType::MAV_TYPE_ONBOARD_CONTROLLER
        ) {
            self.counters.rx.ignored += 1;
            return;
        }
        if self.phase.is_final() {
            return;
        }
        let autopilot = match h.autopilot {
            MavAutopilot::MAV_AUTOPILOT_PX4 => Autopilot::Px4,
            MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA => Autopilot::ArduPilot,
            other => {
                self.fail(
                    now_ms,
                    SetupFailure::UnsupportedAutopilot {
                        autopilot: other as u8,
                    },
                );
                return;
            }
        };
        self.autopilot = Some(autopilot);
        self.armed = h
            .base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
        let custom = h
            .base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED);
        self.offboard = custom
            && match autopilot {
                Autopilot::Px4 => px4::main_mode(h.custom_mode) == px4::MAIN_OFFBOARD,
                Autopilot::ArduPilot => h.custom_mode == ardupilot::COPTER_GUIDED,
            };
        if h.system_status == MavState::MAV_STATE_POWEROFF {
            self.set_phase(now_ms, Phase::Finished);
            self.command = None;
            self.download = None;
            return;
        }
        if !self.vehicle_known {
            self.vehicle_known = true;
            self.set_phase(now_ms, Phase::Params);
            self.request_params(now_ms, out);
            return;
        }
        match self.phase {
            Phase::Stream | Phase::Tracking if !self.armed => {
                // The vehicle ended the flight (landed and disarmed): fly the
                // next one from a fresh map.
                self.counters.flights += 1;
                self.command = None;
                self.pending_decision = None;
                self.set_phase(now_ms, Phase::Fence);
                self.start_download(now_ms, out);
            }
            Phase::Tracking if !self.offboard => {
                // A failsafe took the vehicle out of offboard: stream again, then ask.
                self.counters.offboard_lost += 1;
                self.pending_decision = None;
                self.set_phase(now_ms, Phase::Stream);
                self.stream_start_ms = None;
            }
            Phase::Stream if self.offboard && self.armed => self.enter_tracking(now_ms),
            _ => {}
        }
    }

    fn on_param(&mut self, now_ms: u64, param: Param, value: f32, out: &mut Outbox) {
        if self.phase != Phase::Params || !param.accepts(value) {
            // Read once, at set-up: a value changing under a flight (or a
            // broken one) is not flown.
            self.counters.rejected_params += 1;
            return;
        }
        self.params[param.index()] = Some(value);
        if self.params.iter().all(Option::is_some) {
            self.check_vehicle(now_ms, out);
        }
    }

    /// Fills the parameters the autopilot did not send: the blob's envelope
    /// for the motion and camera, no margin, `hold` as the blob's action
    /// set has it, `default_tick_ms`, no tick reports.
    fn default_missing_params(&mut self, now_ms: u64, out: &mut Outbox) {
        let e = self.agent.blob().metadata().envelope.first_vehicle();
        let hold = self.agent.blob().action_set() == ActionSet::WithHold;
        for p in Param::ALL {
            let value = match p {
                Param::StepM => e.step_m,
                Param::HMinM => e.h_min_m,
                Param::HMaxM => e.h_max_m,
                Param::NLevels => f32::from(e.n_levels),
                Param::FovRad => e.fov_half_angle_deg * (core::f32::consts::PI / 180.0),
                Param::MarginM => 0.0,
                Param::Hold => f32::from(u8::from(hold)),
                Param::TickMs => self.cfg.default_tick_ms as f32,
                Param::TickReports => 0.0,
            };
            let slot = &mut self.params[p.index()];
            if slot.is_none() {
                *slot = Some(value);
                self.counters.params_defaulted += 1;
            }
        }
        self.check_vehicle(now_ms, out);
    }

    fn check_vehicle(&mut self, now_ms: u64, out: &mut Outbox) {
        let spec = self.vehicle_spec();
        if spec.h_min_m > spec.h_max_m {
            self.fail(now_ms, SetupFailure::BadVehicle);
            return;
        }
        let envelope = self.agent.blob().metadata().envelope;
        match envelope.check_vehicle(&spec) {
            Err(m) if !self.cfg.force_envelope => {
                self.envelope_mismatch = Some(m);
                self.set_phase(now_ms, Phase::WrongVehicle);
            }
            _ => {
                self.set_phase(now_ms, Phase::Fence);
                self.start_download(now_ms, out);
            }
        }
    }

    fn request_params(&mut self, now_ms: u64, out: &mut Outbox) {
        self.params_sent_ms = now_ms;
        match Param::ALL.iter().find(|p| self.params[p.index()].is_none()) {
            Some(p) if self.params.iter().any(Option::is_some) => {
                let read = PARAM_REQUEST_READ_DATA {
                    param_index: -1,
                    target_system: wire::VEHICLE_SYSTEM,
                    target_component: wire::AUTOPILOT_COMPONENT,
                    param_id: p.name().into(),
                };
                self.send(&read, out);
            }
            _ => {
                let list = PARAM_REQUEST_LIST_DATA {
                    target_system: wire::VEHICLE_SYSTEM,
                    target_component: wire::AUTOPILOT_COMPONENT,
                };
                self.send(&list, out);
            }
        }
    }

    fn param(&self, p: Param) -> f32 {
        self.params[p.index()].unwrap_or(f32::NAN)
    }

    fn tick_ms(&self) -> u32 {
        let t = self.param(Param::TickMs);
        if Param::TickMs.accepts(t) {
            t as u32
        } else {
            self.cfg.default_tick_ms.max(1)
        }
    }

    fn tick_reports(&self) -> bool {
        self.param(Param::TickReports) == 1.0
    }

    fn start_download(&mut self, now_ms: u64, out: &mut Outbox) {
        self.download = Some(Download {
            count: None,
            next: 0,
            opaque_id: 0,
            sent_ms: now_ms,
            arena_min: [f32::INFINITY; 2],
            arena_max: [f32::NEG_INFINITY; 2],
            vertices: 0,
            obstacles: heapless::Vec::new(),
        });
        self.request_fence_item(now_ms, out);
    }

    /// Sends the download's next request: the list, or the next item.
    fn request_fence_item(&mut self, now_ms: u64, out: &mut Outbox) {
        let Some(d) = self.download.as_mut() else {
            return;
        };
        d.sent_ms = now_ms;
        match d.count {
            None => {
                let req = MISSION_REQUEST_LIST_DATA {
                    target_system: wire::VEHICLE_SYSTEM,
                    target_component: wire::AUTOPILOT_COMPONENT,
                    mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
                };
                self.send(&req, out);
            }
            Some(_) => {
                let req = MISSION_REQUEST_INT_DATA {
                    seq: d.next,
                    target_system: wire::VEHICLE_SYSTEM,
                    target_component: wire::AUTOPILOT_COMPONENT,
                    mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
                };
                self.send(&req, out);
            }
        }
    }

    fn send_mission_ack(&mut self, result: MavMissionResult, opaque_id: u32, out: &mut Outbox) {
        let ack = MISSION_ACK_DATA {
            target_system: wire::VEHICLE_SYSTEM,
            target_component: wire::AUTOPILOT_COMPONENT,
            mavtype: result,
            mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
            opaque_id,
        };
        self.send(&ack, out);
    }

    /// Ends a download the firmware cannot use: a NAK to the vehicle, and
    /// no flight on a map it does not have.
    fn refuse_fence(
        &mut self,
        now_ms: u64,
        result: MavMissionResult,
        why: SetupFailure,
        out: &mut Outbox,
    ) {
        self.send_mission_ack(result, 0, out);
        self.fail(now_ms, why);
    }

    fn on_mission_count(&mut self, now_ms: u64, c: &MISSION_COUNT_DATA, out: &mut Outbox) {
        let Some(d) = self.download.as_mut() else {
            self.counters.rx.ignored += 1;
            return;
        };
        if c.mission_type != MavMissionType::MAV_MISSION_TYPE_FENCE || d.count.is_some() {
            self.counters.rx.ignored += 1;
            return;
        }
        if usize::from(c.count) > MAX_FENCE_ITEMS {
            let why = SetupFailure::FenceTooLarge {
                count: c.count,
                max: MAX_FENCE_ITEMS as u16,
            };
            self.refuse_fence(now_ms, MavMissionResult::MAV_MISSION_NO_SPACE, why, out);
            return;
        }
        d.count = Some(c.count);
        d.opaque_id = c.opaque_id;
        if c.count == 0 {
            self.finish_download(now_ms, out);
        } else {
            self.request_fence_item(now_ms, out);
        }
    }

    fn on_mission_item(&mut self, now_ms: u64, item: &MISSION_ITEM_INT_DATA, out: &mut Outbox) {
        let Some(d) = self.download.as_ref() else {
            self.counters.rx.ignored += 1;
            return;
        };
        let expected = d.count.is_some() && item.seq == d.next;
        if item.mission_type != MavMissionType::MAV_MISSION_TYPE_FENCE || !expected {
            // A duplicate or a late answer to a retried request.
            self.counters.rx.ignored += 1;
            return;
        }
        // Where the item is, world frame (east, north), and a circle's height.
        // The `_INT` frames are superseded but still what older autopilots send.
        #[allow(deprecated)]
        let global = matches!(
            item.frame,
            MavFrame::MAV_FRAME_GLOBAL
                | MavFrame::MAV_FRAME_GLOBAL_INT
                | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT
                | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        );
        let (place, height) = if item.frame == MavFrame::MAV_FRAME_LOCAL_NED {
            // NED z is down: the top of the building is at -z.
            ([wire::fence_m(item.y), wire::fence_m(item.x)], -item.z)
        } else if global {
            let Some(home) = self.home else {
                // Wait for the home position (asked for once the fence turns
                // out to be global); the retry asks for the item again.
                if self.command.is_none() {
                    self.request_home(now_ms, out);
                }
                return;
            };
            let height = if item.z > 0.0 && item.frame != MavFrame::MAV_FRAME_GLOBAL {
                item.z
            } else {
                NO_FLY_HEIGHT_M
            };
            (home.local(item.x, item.y), height)
        } else {
            let why = SetupFailure::FenceFrame {
                seq: item.seq,
                frame: item.frame as u8,
            };
            self.refuse_fence(
                now_ms,
                MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME,
                why,
                out,
            );
            return;
        };
        let Some(d) = self.download.as_mut() else {
            return;
        };
        match item.command {
            MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION => {
                d.vertices += 1;
                d.arena_min = [d.arena_min[0].min(place[0]), d.arena_min[1].min(place[1])];
                d.arena_max = [d.arena_max[0].max(place[0]), d.arena_max[1].max(place[1])];
            }
            MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION => {
                let r = item.param1;
                if !(r > 0.0 && r <= MAX_FENCE_RADIUS_M && height.is_finite()) {
                    let why = SetupFailure::FenceItem { seq: item.seq };
                    self.refuse_fence(
                        now_ms,
                        MavMissionResult::MAV_MISSION_INVALID_PARAM1,
                        why,
                        out,
                    );
                    return;
                }
                let obstacle = Obstacle::new(place[0], place[1], r, height);
                if d.obstacles.push(obstacle).is_err() {
                    self.counters.fence_items_dropped += 1;
                }
            }
            _ => self.counters.rx.ignored += 1,
        }
        d.next += 1;
        if Some(d.next) == d.count {
            self.finish_download(now_ms, out);
        } else {
            self.request_fence_item(now_ms, out);
        }
    }

    fn on_mission_ack(&mut self, now_ms: u64, a: &MISSION_ACK_DATA, out: &mut Outbox) {
        let downloading = self.download.is_some();
        if a.mission_type != MavMissionType::MAV_MISSION_TYPE_FENCE
            || a.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED
            || !downloading
        {
            self.counters.rx.ignored += 1;
            return;
        }
        // The vehicle ended the download (the fence changed, it was busy):
        // start again; the set-up timeout bounds how long.
        self.counters.mission_errors += 1;
        self.start_download(now_ms, out);
    }

    fn on_home(&mut self, h: &HOME_POSITION_DATA) {
        if !(h.x.is_finite() && h.y.is_finite()) || h.latitude.abs() > 900_000_000 {
            self.counters.rx.ignored += 1;
            return;
        }
        self.home = Some(Home {
            lat_e7: h.latitude,
            lon_e7: h.longitude,
            local_m: [h.y, h.x],
        });
    }

    fn request_home(&mut self, now_ms: u64, out: &mut Outbox) {
        let id = f32::from(HOME_POSITION_DATA::ID as u16);
        self.send_command(
            now_ms,
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [id, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            0,
            out,
        );
    }

    fn finish_download(&mut self, now_ms: u64, out: &mut Outbox) {
        let Some(d) = self.download.take() else {
            return;
        };
        self.send_mission_ack(MavMissionResult::MAV_MISSION_ACCEPTED, d.opaque_id, out);
        self.counters.fence_downloads += 1;
        let bounded = d.vertices >= 3;
        let arena = if bounded {
            Arena {
                min_m: d.arena_min,
                max_m: d.arena_max,
            }
        } else {
            // No inclusion fence: the runtime's degenerate arena, which it handles.
            Arena::square(0.0)
        };
        self.map = Some(Map {
            fence_id: d.opaque_id,
            arena,
            bounded,
            obstacles: d.obstacles,
        });
        match self.phase {
            Phase::Fence => {
                // A new flight: forget the last one (but not the answer to
                // the newest tick, which the vehicle may still ask for).
                self.agent.reset();
                self.tick_origin_ms = None;
                self.next_decision_ms = None;
                self.pending_decision = None;
                match self.autopilot {
                    Some(Autopilot::ArduPilot) => {
                        self.set_phase(now_ms, Phase::Mode);
                        self.request_mode(now_ms, out);
                    }
                    _ => self.arm(now_ms, out),
                }
            }
            Phase::Tracking => self.try_decide(now_ms, out),
            _ => {}
        }
    }

    fn arm(&mut self, now_ms: u64, out: &mut Outbox) {
        self.set_phase(now_ms, Phase::Arm);
        self.send_command(
            now_ms,
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            0,
            out,
        );
    }

    /// MAV_CMD_DO_SET_MODE to the autopilot's offboard: PX4's OFFBOARD main
    /// mode, ArduCopter's GUIDED.
    fn request_mode(&mut self, now_ms: u64, out: &mut Outbox) {
        let custom = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32;
        let mode = match self.autopilot {
            Some(Autopilot::ArduPilot) => ardupilot::COPTER_GUIDED as f32,
            _ => f32::from(px4::MAIN_OFFBOARD),
        };
        self.send_command(
            now_ms,
            MavCmd::MAV_CMD_DO_SET_MODE,
            [custom, mode, 0.0, 0.0, 0.0, 0.0, 0.0],
            0,
            out,
        );
    }

    fn send_command(
        &mut self,
        now_ms: u64,
        command: MavCmd,
        params: [f32; 7],
        confirmation: u8,
        out: &mut Outbox,
    ) {
        self.command = Some(PendingCommand {
            command,
            params,
            sent_ms: now_ms,
            confirmation,
        });
        let cmd = COMMAND_LONG_DATA {
            param1: params[0],
            param2: params[1],
            param3: params[2],
            param4: params[3],
            param5: params[4],
            param6: params[5],
            param7: params[6],
            command,
            target_system: wire::VEHICLE_SYSTEM,
            target_component: wire::AUTOPILOT_COMPONENT,
            confirmation,
        };
        self.send(&cmd, out);
    }

    fn on_ack(&mut self, now_ms: u64, command: MavCmd, result: MavResult, out: &mut Outbox) {
        let Some(pending) = self.command else {
            self.counters.rx.ignored += 1;
            return;
        };
        if pending.command != command {
            self.counters.rx.ignored += 1;
            return;
        }
        if command == MavCmd::MAV_CMD_DO_SET_MODE {
            self.mode_doubt_since = None;
        }
        if result != MavResult::MAV_RESULT_ACCEPTED {
            // Keep it pending: `poll` asks again after `retry_ms`, until the
            // set-up timeout.
            self.counters.commands_refused += 1;
            return;
        }
        self.command = None;
        match (self.phase, command) {
            (Phase::Mode, MavCmd::MAV_CMD_DO_SET_MODE) => self.arm(now_ms, out),
            (Phase::Arm, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM) => {
                self.armed = true;
                self.set_phase(now_ms, Phase::Takeoff);
                let alt = self.telemetry.map_or(f32::NAN, |t| t.uav_m[2]);
                self.send_command(
                    now_ms,
                    MavCmd::MAV_CMD_NAV_TAKEOFF,
                    [0.0, 0.0, 0.0, f32::NAN, f32::NAN, f32::NAN, alt],
                    0,
                    out,
                );
            }
            (Phase::Takeoff, MavCmd::MAV_CMD_NAV_TAKEOFF) => {
                if self.autopilot == Some(Autopilot::ArduPilot) {
                    // Already in GUIDED: setpoints fly from now on.
                    self.enter_tracking(now_ms);
                } else {
                    self.set_phase(now_ms, Phase::Stream);
                    self.stream_start_ms = None;
                }
            }
            (Phase::Stream, MavCmd::MAV_CMD_DO_SET_MODE) => self.enter_tracking(now_ms),
            _ => {}
        }
    }

    fn enter_tracking(&mut self, now_ms: u64) {
        self.set_phase(now_ms, Phase::Tracking);
        self.offboard = true;
        self.counters.offboard_engaged += 1;
    }

    fn on_landing_target(&mut self, now_ms: u64, lt: &LANDING_TARGET_DATA, out: &mut Outbox) {
        if lt.frame != MavFrame::MAV_FRAME_LOCAL_OFFSET_NED {
            self.counters.rx.ignored += 1;
            return;
        }
        let time_ms = (lt.time_usec / 1000).min(u64::from(u32::MAX)) as u32;
        let seen = lt.position_valid.bits() != 0;
        let rel = [lt.x, lt.y, lt.z];
        let newest = self.camera.is_none_or(|c| time_ms >= c.time_ms);
        if (seen
            && !rel
                .iter()
                .all(|v| v.is_finite() && v.abs() <= MAX_POSITION_M))
            || !newest
        {
            self.counters.rejected_camera += 1;
            return;
        }
        self.camera = Some(CameraReport {
            time_ms,
            target_from_uav_m: seen.then(|| wire::world_from_ned(rel)),
        });
        self.try_decide(now_ms, out);
    }

    /// Forgets the flight after an autopilot reboot and sets up again.
    fn rebooted(&mut self, now_ms: u64, out: &mut Outbox) {
        self.counters.reboots += 1;
        self.agent.reset();
        self.params = [None; Param::COUNT];
        self.envelope_mismatch = None;
        self.home = None;
        self.map = None;
        self.download = None;
        self.vehicle_fence_id = 0;
        self.telemetry = None;
        self.camera = None;
        self.tick_fence = None;
        self.pending_decision = None;
        self.next_decision_ms = None;
        self.last_answer = None;
        self.stream_start_ms = None;
        self.command = None;
        self.tick_origin_ms = None;
        self.holding = false;
        self.older_streak = None;
        self.set_phase(now_ms, Phase::Params);
        self.request_params(now_ms, out);
    }

    fn on_telemetry(&mut self, now_ms: u64, lp: &LOCAL_POSITION_NED_DATA, out: &mut Outbox) {
        let ned = [lp.x, lp.y, lp.z];
        if !ned
            .iter()
            .all(|v| v.is_finite() && v.abs() <= MAX_POSITION_M)
        {
            self.counters.rejected_telemetry += 1;
            return;
        }
        if self.phase.is_final() || self.phase == Phase::WaitVehicle {
            return;
        }
        if let Some(last) = self.telemetry.as_mut() {
            if lp.time_boot_ms.saturating_add(self.cfg.reboot_backstep_ms) < last.time_ms {
                self.rebooted(now_ms, out);
            } else if lp.time_boot_ms < last.time_ms {
                // Older than the newest: reordered or duplicated, unless the
                // newest was a jump forward the vehicle's clock never made
                // (a bogus timestamp). Then, holding for want of anything
                // newer, the firmware sees the vehicle ask for one older
                // tick again and again (lockstep retransmits it until it is
                // answered, which it would never be): after `stale_ms` more
                // and three sightings, which no reordering or duplication
                // of one datagram gives, it forgets the newest and takes it.
                self.counters.stale_telemetry += 1;
                if !self.holding {
                    self.older_streak = None;
                    return;
                }
                let streak = match self.older_streak {
                    Some((t, since, n)) if t == lp.time_boot_ms => (t, since, n + 1),
                    _ => (lp.time_boot_ms, now_ms, 1),
                };
                self.older_streak = Some(streak);
                if streak.2 < 3 || now_ms.saturating_sub(streak.1) < self.cfg.stale_ms {
                    return;
                }
                self.counters.forward_jumps += 1;
                self.older_streak = None;
                self.pending_decision = None;
                self.next_decision_ms = None;
            } else if lp.time_boot_ms == last.time_ms {
                // The vehicle asks again (its answer was lost, or it is
                // waiting for it): the link is alive. Answer the same, or
                // see whether the tick can be decided now.
                self.counters.stale_telemetry += 1;
                last.rx_ms = now_ms;
                self.holding = false;
                match self.last_answer {
                    Some((t, sp)) if t == lp.time_boot_ms => {
                        // Shield reports go with decisions only: a vehicle
                        // in lockstep tells a decision from a hold by them.
                        if self.last_answer_decided {
                            self.send_shield_report(t, out);
                        }
                        self.push_setpoint(t, sp, out);
                    }
                    _ => self.try_decide(now_ms, out),
                }
                return;
            }
        }
        // After the offboard request, a new tick may be the vehicle's first
        // in offboard (it switches between two ticks): answered with a hold,
        // the world's first move would not be the policy's. Until the ack
        // or a heartbeat says which (in lockstep the vehicle sends the tick
        // again, with a fresh heartbeat), it waits unanswered and is not
        // taken as the newest; for at most `stale_ms`, so an autopilot that
        // never answers still sees setpoints stream.
        let in_doubt = self
            .mode_doubt_since
            .is_some_and(|since| now_ms.saturating_sub(since) < self.cfg.stale_ms);
        if self.phase == Phase::Stream && in_doubt {
            self.counters.ticks_awaiting_mode += 1;
            return;
        }
        let t = Telemetry {
            time_ms: lp.time_boot_ms,
            uav_m: wire::world_from_ned(ned),
            rx_ms: now_ms,
        };
        self.telemetry = Some(t);
        self.holding = false;
        let hold = Setpoint::hold(t.uav_m);
        match self.phase {
            Phase::WaitVehicle | Phase::Finished | Phase::WrongVehicle | Phase::Failed(_) => {}
            Phase::Params | Phase::Fence | Phase::Mode | Phase::Arm | Phase::Takeoff => {
                self.send_setpoint(t.time_ms, hold, true, out);
            }
            Phase::Stream => {
                let start = *self.stream_start_ms.get_or_insert(t.time_ms);
                self.send_setpoint(t.time_ms, hold, true, out);
                let streamed = self.autopilot == Some(Autopilot::ArduPilot)
                    || t.time_ms.saturating_sub(start) >= self.cfg.offboard_stream_ms;
                if streamed && self.command.is_none() {
                    self.request_mode(now_ms, out);
                    self.mode_doubt_since = Some(now_ms);
                }
            }
            Phase::Tracking => {
                // One decision per tick period, however fast telemetry comes.
                let tol = self.cfg.camera_tolerance_ms;
                if let Some(due) = self.next_decision_ms {
                    if t.time_ms.saturating_add(tol) < due {
                        self.counters.telemetry_between_decisions += 1;
                        return;
                    }
                }
                if self.pending_decision.replace(t).is_some() {
                    self.counters.ticks_unanswered += 1;
                }
                self.try_decide(now_ms, out);
            }
        }
    }

    /// Decides the pending tick if everything it needs has arrived: the map
    /// for the fence id in force, and with tick reports, the tick's camera
    /// report and fence stamp. Otherwise starts what is missing (a fence
    /// download) or waits for it (lockstep sends the tick again).
    fn try_decide(&mut self, now_ms: u64, out: &mut Outbox) {
        if self.phase != Phase::Tracking {
            return;
        }
        let Some(t) = self.pending_decision else {
            return;
        };
        let fence_id = if self.tick_reports() {
            let camera_ready = self.camera.is_some_and(|c| c.time_ms == t.time_ms);
            match self.tick_fence {
                Some((time_ms, id)) if time_ms == t.time_ms && camera_ready => id,
                _ => return,
            }
        } else {
            self.vehicle_fence_id
        };
        let map_current = self.map.as_ref().is_some_and(|m| m.fence_id == fence_id);
        if !map_current && fence_id != 0 {
            // Answer once the map is current, so the decision sees it.
            if self.download.is_none() {
                self.start_download(now_ms, out);
            }
            return;
        }
        self.pending_decision = None;
        self.decide(t, out);
    }

    fn decide(&mut self, t: Telemetry, out: &mut Outbox) {
        let origin = *self.tick_origin_ms.get_or_insert(t.time_ms);
        let tick_ms = self.tick_ms();
        let tick = t.time_ms.saturating_sub(origin) / tick_ms;
        // The next tick is due one period after this one's due time, or
        // after this sample if telemetry paused longer than a period.
        let due = self.next_decision_ms.unwrap_or(t.time_ms);
        let next = due.saturating_add(tick_ms);
        self.next_decision_ms = Some(if next <= t.time_ms {
            t.time_ms.saturating_add(tick_ms)
        } else {
            next
        });
        let spec = self.vehicle_spec();
        let (arena, bounded, obstacles) = match &self.map {
            Some(m) => (m.arena, m.bounded, m.obstacles.clone()),
            None => (Arena::square(0.0), false, heapless::Vec::new()),
        };
        let mut p = Perception::new(tick, t.uav_m, arena, spec);
        p.obstacles = obstacles;
        let tol = self.cfg.camera_tolerance_ms;
        p.target_from_uav_m = match self.camera {
            Some(c) if c.time_ms.abs_diff(t.time_ms) <= tol => c.target_from_uav_m,
            Some(_) => {
                self.counters.camera_unmatched += 1;
                None
            }
            None => None,
        };
        let decision = self.agent.step(&p);
        let target = move_target(t.uav_m, decision.action, &spec);
        let clamped = clamp_to_envelope(target, bounded.then_some(&arena), &spec);
        if clamped != target {
            self.counters.setpoints_clamped += 1;
        }
        self.last_decision = Some(decision);
        self.counters.decisions += 1;
        self.send_shield_report(t.time_ms, out);
        let sp = Setpoint::toward(t.uav_m, clamped, tick_ms);
        self.send_setpoint(t.time_ms, sp, false, out);
    }

    fn send_shield_report(&mut self, time_ms: u32, out: &mut Outbox) {
        let c = self.agent.shield_counters();
        let counts = [
            (wire::SHIELD_VALUE_NAME, c.interventions),
            (wire::SHIELD_BLOCKS_VALUE_NAME, c.collision_blocks()),
            (wire::SHIELD_MOVING_VALUE_NAME, c.moving_blocks),
            (wire::SHIELD_ALTITUDE_VALUE_NAME, c.altitude_masks),
            (wire::SHIELD_FORCED_VALUE_NAME, c.forced),
        ];
        for (name, count) in counts {
            let report = NAMED_VALUE_INT_DATA {
                time_boot_ms: time_ms,
                value: i32::try_from(count).unwrap_or(i32::MAX),
                name: name.into(),
            };
            self.send(&report, out);
        }
    }

    /// The answer to the tick stamped `time_ms`, remembered as that tick's.
    fn send_setpoint(&mut self, time_ms: u32, sp: Setpoint, hold: bool, out: &mut Outbox) {
        if hold {
            self.counters.hold_setpoints += 1;
        }
        self.last_answer = Some((time_ms, sp));
        self.last_answer_decided = !hold;
        self.push_setpoint(time_ms, sp, out);
    }

    /// A position setpoint with its velocity feed-forward (zero for a
    /// hold): a multicopter flies the move in one tick, a discrete vehicle
    /// reads the position alone.
    fn push_setpoint(&mut self, time_ms: u32, sp: Setpoint, out: &mut Outbox) {
        let ned = wire::ned_from_world(sp.position_m);
        let vel = wire::ned_from_world(sp.velocity_m_s);
        let sp = SET_POSITION_TARGET_LOCAL_NED_DATA {
            time_boot_ms: time_ms,
            x: ned[0],
            y: ned[1],
            z: ned[2],
            vx: vel[0],
            vy: vel[1],
            vz: vel[2],
            afx: 0.0,
            afy: 0.0,
            afz: 0.0,
            yaw: 0.0,
            yaw_rate: 0.0,
            type_mask: PositionTargetTypemask::from_bits_retain(wire::POSITION_VELOCITY_TYPE_MASK),
            target_system: wire::VEHICLE_SYSTEM,
            target_component: wire::AUTOPILOT_COMPONENT,
            coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        };
        self.send(&sp, out);
    }
}

/// The position one discrete move away (world frame): a horizontal step, or
/// one height level up or down. The vehicle applies its own limits.
pub fn move_target(uav_m: [f32; 3], action: Action, spec: &VehicleSpec) -> [f32; 3] {
    action.target_from(uav_m, spec.step_m, spec.level_step_m())
}

/// `p` pulled inside the vehicle's envelope: the height band, and the arena
/// plus its margin when the fence bounds one. The shield already keeps its
/// moves there; this is the last line before the wire.
pub fn clamp_to_envelope(p: [f32; 3], arena: Option<&Arena>, spec: &VehicleSpec) -> [f32; 3] {
    let mut c = p;
    if let Some(a) = arena {
        for ((v, lo), hi) in c.iter_mut().zip(a.min_m).zip(a.max_m) {
            let (lo, hi) = (lo - spec.margin_m, hi + spec.margin_m);
            if lo <= hi {
                *v = v.clamp(lo, hi);
            }
        }
    }
    if spec.h_min_m <= spec.h_max_m {
        c[2] = c[2].clamp(spec.h_min_m, spec.h_max_m);
    }
    c
}

#[cfg(all(test, feature = "std"))]
mod tests {
    use super::*;
    use crate::host::{default_blob, DEFAULT_SEED};
    use crate::link::signing::SigningKey;
    use crate::{ActionSet, Blob};
    use proptest::prelude::*;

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
        assert!(b.fw.params.iter().all(Option::is_none));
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
