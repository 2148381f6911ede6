//! The tracking firmware as a state machine over MAVLink 2.
//!
//! [`Firmware::on_datagram`] takes what arrived, [`Firmware::poll`] takes the
//! passage of time; both append what to send to an [`Outbox`] (one datagram).
//! The caller owns the socket and the clock.
//!
//! A flight goes through the [`Phase`]s in order: wait for the vehicle's
//! HEARTBEAT; read the `TRK_*` parameters (the world's motion and camera
//! rules); download the fence (the arena as an inclusion polygon, every
//! building as a circular exclusion); arm; take off; stream hold setpoints
//! for `offboard_stream_ms` of vehicle time (PX4 refuses offboard otherwise);
//! switch to offboard; then track. Every LOCAL_POSITION_NED is answered by
//! exactly one SET_POSITION_TARGET_LOCAL_NED carrying the telemetry's
//! `time_boot_ms`, which is what the lockstep vehicle waits for.
//!
//! While tracking, each telemetry tick becomes a [`Perception`] (position,
//! the camera's LANDING_TARGET of the same tick, the map), the agent decides,
//! and the setpoint is one discrete move away. If the vehicle's fence id
//! changes (moving buildings, a new layout), the map is downloaded again
//! before the tick is answered. If telemetry stops for `stale_ms` the
//! firmware stops deciding and sends hold setpoints at the last known
//! position; when it returns, tracking resumes, through a new offboard
//! request if the vehicle failed safe meanwhile.

use mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavFrame, MavMessage, MavMissionResult, MavMissionType, MavModeFlag,
    MavResult, MavState, MavType, PositionTargetTypemask, COMMAND_LONG_DATA, HEARTBEAT_DATA,
    LANDING_TARGET_DATA, LOCAL_POSITION_NED_DATA, MISSION_ACK_DATA, MISSION_COUNT_DATA,
    MISSION_ITEM_INT_DATA, MISSION_REQUEST_INT_DATA, MISSION_REQUEST_LIST_DATA,
    NAMED_VALUE_INT_DATA, PARAM_REQUEST_LIST_DATA, PARAM_REQUEST_READ_DATA,
    SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use mavlink::MessageData;

use crate::action::Action;
use crate::agent::{Agent, Decision};
use crate::limits::MAX_OBSTACLES;
use crate::link::frame::{Encoder, Frames, RawFrame, RxCounters};
use crate::link::wire::{self, px4, Param};
use crate::perception::{Arena, Obstacle, Perception, VehicleSpec};

pub use crate::limits::{MAX_FRAMES_PER_CALL, OUTBOX_CAPACITY};

/// One outgoing datagram: frames appended by a call, sent by the caller.
pub type Outbox = heapless::Vec<u8, OUTBOX_CAPACITY>;

/// Timing of the firmware. All times are milliseconds of the caller's clock,
/// except `offboard_stream_ms`, which is vehicle time (telemetry timestamps).
/// Serializable: a flight controller reads it from its policy partition
/// ([`Partition`](crate::link::Partition)).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct FirmwareConfig {
    /// Resend an unanswered request or command after this long.
    pub retry_ms: u64,
    /// Telemetry older than this is stale: stop deciding and hold.
    pub stale_ms: u64,
    /// Interval of the firmware's own HEARTBEAT.
    pub heartbeat_ms: u64,
    /// Hold setpoints are repeated this often while telemetry is stale.
    pub hold_resend_ms: u64,
    /// Vehicle time to stream setpoints before asking for offboard (PX4
    /// wants more than one second).
    pub offboard_stream_ms: u32,
    /// Whether the agent's lost-target sweep flies (on by default; off only
    /// to compare with the network alone).
    pub sweep: bool,
    /// Fly even when the vehicle's `TRK_*` parameters are not the vehicle
    /// the blob was trained for (off by default: the firmware then stops in
    /// [`Phase::WrongVehicle`] and never arms).
    pub force_envelope: bool,
}

impl Default for FirmwareConfig {
    fn default() -> FirmwareConfig {
        FirmwareConfig {
            retry_ms: 200,
            stale_ms: 500,
            heartbeat_ms: 1000,
            hold_resend_ms: 100,
            offboard_stream_ms: 1100,
            sweep: true,
            force_envelope: false,
        }
    }
}

/// Where the firmware is in a flight.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Phase {
    /// No vehicle heartbeat yet.
    WaitVehicle,
    /// Reading the `TRK_*` parameters.
    Params,
    /// Downloading the fence before the flight.
    Fence,
    /// Waiting for MAV_CMD_COMPONENT_ARM_DISARM to be accepted.
    Arm,
    /// Waiting for MAV_CMD_NAV_TAKEOFF to be accepted.
    Takeoff,
    /// Streaming setpoints, then asking for offboard.
    Stream,
    /// In offboard: one decision per telemetry tick.
    Tracking,
    /// The vehicle powered off (its episodes are over).
    Finished,
    /// The vehicle's parameters are not the vehicle the blob was trained
    /// for ([`Firmware::envelope_mismatch`] says how): the firmware never
    /// arms it.
    WrongVehicle,
}

/// What the firmware did, for link statistics.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct FirmwareCounters {
    /// Received frames by fate.
    #[serde(rename = "received")]
    pub rx: RxCounters,
    /// Frames sent.
    pub frames_sent: u64,
    /// Frames that did not fit in the outbox.
    pub tx_overflow: u64,
    /// Decisions made (setpoints one move away).
    pub decisions: u64,
    /// Setpoints sent that hold position.
    pub hold_setpoints: u64,
    /// Telemetry frames older than the newest one (reordered or duplicated).
    pub stale_telemetry: u64,
    /// Times telemetry went stale and the firmware started holding.
    pub stale_events: u64,
    /// Times the vehicle left offboard under the firmware (a failsafe).
    pub offboard_lost: u64,
    /// Times offboard was engaged.
    pub offboard_engaged: u64,
    /// Requests and commands sent again for want of an answer.
    pub retries: u64,
    /// Fence downloads completed.
    pub fence_downloads: u64,
    /// Fence circles beyond [`MAX_OBSTACLES`], not kept.
    pub fence_items_dropped: u64,
    /// Commands the vehicle refused.
    pub commands_refused: u64,
    /// Flights completed (armed, tracked, disarmed by the vehicle).
    pub flights: u64,
}

/// What a flight's firmware hands back at the end: its counters, where it
/// stopped, and the shield's work. Serializable, so a firmware on another
/// processor (the QEMU Cortex-M4F of `tfdqn sitl run --firmware qemu`)
/// reports exactly what the one on the host would.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct FirmwareReport {
    /// Link and decision statistics.
    pub counters: FirmwareCounters,
    /// The phase it stopped in.
    pub phase: Phase,
    /// Shield interventions of the last flight.
    pub shield_interventions: u32,
    /// Of those, moves kept out of a known building.
    pub shield_collision_blocks: u32,
    /// The serial line's framing counters ([`SerialFramer`](crate::link::SerialFramer)),
    /// when the link is a byte stream (a UART) rather than datagrams.
    pub serial: Option<RxCounters>,
}

#[derive(Clone, Copy, Debug)]
struct Telemetry {
    time_ms: u32,
    uav_m: [f32; 3],
    rx_ms: u64,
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
    obstacles: heapless::Vec<Obstacle, MAX_OBSTACLES>,
}

/// The tracking firmware: an [`Agent`] behind a MAVLink link.
#[derive(Clone, Debug)]
pub struct Firmware<'a> {
    cfg: FirmwareConfig,
    agent: Agent<'a>,
    enc: Encoder,
    counters: FirmwareCounters,
    phase: Phase,
    vehicle_known: bool,
    armed: bool,
    offboard: bool,
    params: [Option<f32>; Param::COUNT],
    params_sent_ms: u64,
    envelope_mismatch: Option<crate::format::EnvelopeMismatch>,
    map: Option<Map>,
    download: Option<Download>,
    vehicle_fence_id: u32,
    telemetry: Option<Telemetry>,
    detection: Option<(u32, [f32; 3])>,
    pending_decision: Option<Telemetry>,
    last_answer: Option<(u32, [f32; 3])>,
    stream_start_ms: Option<u32>,
    command: Option<PendingCommand>,
    tick_origin_ms: Option<u32>,
    holding: bool,
    last_hold_ms: u64,
    next_heartbeat_ms: u64,
    last_decision: Option<Decision>,
}

impl<'a> Firmware<'a> {
    /// A firmware flying `agent`, speaking as system 1, component 191. The
    /// agent's sweep is switched as `cfg.sweep` says.
    pub fn new(mut agent: Agent<'a>, cfg: FirmwareConfig) -> Firmware<'a> {
        agent.set_sweep(cfg.sweep);
        Firmware {
            cfg,
            agent,
            enc: Encoder::new(wire::VEHICLE_SYSTEM, wire::FIRMWARE_COMPONENT),
            counters: FirmwareCounters::default(),
            phase: Phase::WaitVehicle,
            vehicle_known: false,
            armed: false,
            offboard: false,
            params: [None; Param::COUNT],
            params_sent_ms: 0,
            envelope_mismatch: None,
            map: None,
            download: None,
            vehicle_fence_id: 0,
            telemetry: None,
            detection: None,
            pending_decision: None,
            last_answer: None,
            stream_start_ms: None,
            command: None,
            tick_origin_ms: None,
            holding: false,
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

    /// Handles one received datagram at `now_ms`.
    pub fn on_datagram(&mut self, now_ms: u64, bytes: &[u8], out: &mut Outbox) {
        let mut frames = Frames::new(bytes);
        for item in frames.by_ref() {
            match item {
                Ok(frame) => {
                    self.counters.rx.frames += 1;
                    self.on_frame(now_ms, &frame, out);
                }
                Err(e) => self.counters.rx.count(e),
            }
        }
        self.counters.rx.garbage_bytes += frames.garbage_bytes();
    }

    /// Lets time pass: heartbeats, retries, staleness. Call it often (every
    /// few milliseconds) and whenever a receive times out.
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
        if !self.vehicle_known || self.phase == Phase::Finished {
            return;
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
                    self.send_setpoint(t.time_ms, wire::ned_from_world(t.uav_m), false, out);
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
                    Some(param) => {
                        self.params[param.index()] = Some(p.param_value);
                        if self.phase == Phase::Params && self.params.iter().all(Option::is_some) {
                            let envelope = self.agent.blob().metadata().envelope;
                            match envelope.check_vehicle(&self.vehicle_spec()) {
                                Err(m) if !self.cfg.force_envelope => {
                                    self.envelope_mismatch = Some(m);
                                    self.phase = Phase::WrongVehicle;
                                }
                                _ => {
                                    self.phase = Phase::Fence;
                                    self.start_download(now_ms, out);
                                }
                            }
                        }
                    }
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
            MavMessage::MISSION_CURRENT(m) if from_autopilot => self.vehicle_fence_id = m.fence_id,
            MavMessage::COMMAND_ACK(a) if from_autopilot => {
                self.on_ack(now_ms, a.command, a.result, out)
            }
            MavMessage::LANDING_TARGET(lt) => self.on_landing_target(&lt),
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
        self.armed = h
            .base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
        self.offboard = h
            .base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
            && px4::main_mode(h.custom_mode) == px4::MAIN_OFFBOARD;
        if h.system_status == MavState::MAV_STATE_POWEROFF {
            self.phase = Phase::Finished;
            self.command = None;
            self.download = None;
            return;
        }
        if !self.vehicle_known {
            self.vehicle_known = true;
            self.phase = Phase::Params;
            self.request_params(now_ms, out);
            return;
        }
        match self.phase {
            Phase::Stream | Phase::Tracking if !self.armed => {
                // The vehicle ended the flight (landed and disarmed): fly the
                // next one from a fresh map.
                self.counters.flights += 1;
                self.command = None;
                self.phase = Phase::Fence;
                self.start_download(now_ms, out);
            }
            Phase::Tracking if !self.offboard => {
                // A failsafe took the vehicle out of offboard: stream again, then ask.
                self.counters.offboard_lost += 1;
                self.phase = Phase::Stream;
                self.stream_start_ms = None;
            }
            Phase::Stream if self.offboard && self.armed => self.enter_tracking(),
            _ => {}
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

    fn vehicle_spec(&self) -> VehicleSpec {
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

    fn tick_ms(&self) -> u32 {
        let t = self.param(Param::TickMs);
        if t.is_finite() && t >= 1.0 {
            t.min(u32::MAX as f32) as u32
        } else {
            1000
        }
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

    fn on_mission_count(&mut self, now_ms: u64, c: &MISSION_COUNT_DATA, out: &mut Outbox) {
        let Some(d) = self.download.as_mut() else {
            self.counters.rx.ignored += 1;
            return;
        };
        if c.mission_type != MavMissionType::MAV_MISSION_TYPE_FENCE || d.count.is_some() {
            self.counters.rx.ignored += 1;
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
        let Some(d) = self.download.as_mut() else {
            self.counters.rx.ignored += 1;
            return;
        };
        let expected = d.count.is_some() && item.seq == d.next;
        if item.mission_type != MavMissionType::MAV_MISSION_TYPE_FENCE || !expected {
            // A duplicate or a late answer to a retried request.
            self.counters.rx.ignored += 1;
            return;
        }
        let north = wire::fence_m(item.x);
        let east = wire::fence_m(item.y);
        match item.command {
            MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION => {
                d.vertices += 1;
                d.arena_min = [d.arena_min[0].min(east), d.arena_min[1].min(north)];
                d.arena_max = [d.arena_max[0].max(east), d.arena_max[1].max(north)];
            }
            MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION => {
                // NED z is down: the top of the building is at -z.
                let obstacle = Obstacle::new(east, north, item.param1, -item.z);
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

    fn finish_download(&mut self, now_ms: u64, out: &mut Outbox) {
        let Some(d) = self.download.take() else {
            return;
        };
        let ack = MISSION_ACK_DATA {
            target_system: wire::VEHICLE_SYSTEM,
            target_component: wire::AUTOPILOT_COMPONENT,
            mavtype: MavMissionResult::MAV_MISSION_ACCEPTED,
            mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
            opaque_id: d.opaque_id,
        };
        self.send(&ack, out);
        self.counters.fence_downloads += 1;
        let arena = if d.vertices >= 3 {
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
            obstacles: d.obstacles,
        });
        match self.phase {
            Phase::Fence => {
                // A new flight: forget the last one.
                self.agent.reset();
                self.tick_origin_ms = None;
                self.last_answer = None;
                self.phase = Phase::Arm;
                self.send_command(
                    now_ms,
                    MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                    [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                    0,
                    out,
                );
            }
            Phase::Tracking => {
                if let Some(t) = self.pending_decision.take() {
                    self.decide(t, out);
                }
            }
            _ => {}
        }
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
        if result != MavResult::MAV_RESULT_ACCEPTED {
            // Keep it pending: `poll` asks again after `retry_ms`.
            self.counters.commands_refused += 1;
            return;
        }
        self.command = None;
        match (self.phase, command) {
            (Phase::Arm, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM) => {
                self.armed = true;
                self.phase = Phase::Takeoff;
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
                self.phase = Phase::Stream;
                self.stream_start_ms = None;
            }
            (Phase::Stream, MavCmd::MAV_CMD_DO_SET_MODE) => self.enter_tracking(),
            _ => {}
        }
    }

    fn enter_tracking(&mut self) {
        self.phase = Phase::Tracking;
        self.offboard = true;
        self.counters.offboard_engaged += 1;
    }

    fn on_landing_target(&mut self, lt: &LANDING_TARGET_DATA) {
        let valid =
            lt.position_valid.bits() != 0 && lt.frame == MavFrame::MAV_FRAME_LOCAL_OFFSET_NED;
        if !valid {
            self.counters.rx.ignored += 1;
            return;
        }
        let time_ms = (lt.time_usec / 1000).min(u64::from(u32::MAX)) as u32;
        self.detection = Some((time_ms, wire::world_from_ned([lt.x, lt.y, lt.z])));
    }

    fn on_telemetry(&mut self, now_ms: u64, lp: &LOCAL_POSITION_NED_DATA, out: &mut Outbox) {
        if let Some(last) = self.telemetry {
            if lp.time_boot_ms < last.time_ms {
                self.counters.stale_telemetry += 1;
                return;
            }
            if lp.time_boot_ms == last.time_ms {
                // The vehicle asks again (its answer was lost): answer the same.
                self.counters.stale_telemetry += 1;
                if let Some((t, sp)) = self.last_answer {
                    if t == lp.time_boot_ms {
                        self.send_shield_report(t, out);
                        self.send_setpoint(t, sp, false, out);
                    }
                }
                return;
            }
        }
        let t = Telemetry {
            time_ms: lp.time_boot_ms,
            uav_m: wire::world_from_ned([lp.x, lp.y, lp.z]),
            rx_ms: now_ms,
        };
        self.telemetry = Some(t);
        self.holding = false;
        let hold = wire::ned_from_world(t.uav_m);
        match self.phase {
            Phase::WaitVehicle | Phase::Finished | Phase::WrongVehicle => {}
            Phase::Params | Phase::Fence | Phase::Arm | Phase::Takeoff => {
                self.send_setpoint(t.time_ms, hold, true, out);
            }
            Phase::Stream => {
                let start = *self.stream_start_ms.get_or_insert(t.time_ms);
                self.send_setpoint(t.time_ms, hold, true, out);
                let streamed = t.time_ms.saturating_sub(start) >= self.cfg.offboard_stream_ms;
                if streamed && self.command.is_none() {
                    let main = f32::from(px4::MAIN_OFFBOARD);
                    self.send_command(
                        now_ms,
                        MavCmd::MAV_CMD_DO_SET_MODE,
                        [1.0, main, 0.0, 0.0, 0.0, 0.0, 0.0],
                        0,
                        out,
                    );
                }
            }
            Phase::Tracking => {
                let map_current = self
                    .map
                    .as_ref()
                    .is_some_and(|m| m.fence_id == self.vehicle_fence_id);
                if map_current || self.vehicle_fence_id == 0 {
                    self.decide(t, out);
                } else {
                    // Answer once the map is current, so the decision sees it.
                    self.pending_decision = Some(t);
                    if self.download.is_none() {
                        self.start_download(now_ms, out);
                    }
                }
            }
        }
    }

    fn decide(&mut self, t: Telemetry, out: &mut Outbox) {
        let origin = *self.tick_origin_ms.get_or_insert(t.time_ms);
        let tick = t.time_ms.saturating_sub(origin) / self.tick_ms();
        let spec = self.vehicle_spec();
        let (arena, obstacles) = match &self.map {
            Some(m) => (m.arena, m.obstacles.clone()),
            None => (Arena::square(0.0), heapless::Vec::new()),
        };
        let mut p = Perception::new(tick, t.uav_m, arena, spec);
        p.obstacles = obstacles;
        p.target_from_uav_m = match self.detection {
            Some((time_ms, rel)) if time_ms == t.time_ms => Some(rel),
            _ => None,
        };
        let decision = self.agent.step(&p);
        let target = move_target(t.uav_m, decision.action, &spec);
        self.last_decision = Some(decision);
        self.counters.decisions += 1;
        self.send_shield_report(t.time_ms, out);
        self.send_setpoint(t.time_ms, wire::ned_from_world(target), false, out);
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

    fn send_setpoint(&mut self, time_ms: u32, ned: [f32; 3], hold: bool, out: &mut Outbox) {
        if hold {
            self.counters.hold_setpoints += 1;
        }
        self.last_answer = Some((time_ms, ned));
        let sp = SET_POSITION_TARGET_LOCAL_NED_DATA {
            time_boot_ms: time_ms,
            x: ned[0],
            y: ned[1],
            z: ned[2],
            vx: 0.0,
            vy: 0.0,
            vz: 0.0,
            afx: 0.0,
            afy: 0.0,
            afz: 0.0,
            yaw: 0.0,
            yaw_rate: 0.0,
            type_mask: PositionTargetTypemask::from_bits_retain(wire::POSITION_ONLY_TYPE_MASK),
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
    let (dx, dy) = action.horizontal();
    let (dx, dy) = (f32::from(dx), f32::from(dy));
    let dz = action.level_delta() as f32 * spec.level_step_m();
    [
        uav_m[0] + dx * spec.step_m,
        uav_m[1] + dy * spec.step_m,
        uav_m[2] + dz,
    ]
}

#[cfg(all(test, feature = "std"))]
mod tests {
    use super::*;
    use crate::host::{default_blob, DEFAULT_SEED};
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
