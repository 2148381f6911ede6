//! The simulated autopilot: the world model behind MAVLink 2, system 1.
//!
//! [`Vehicle`] is the protocol core: it is fed datagrams and ticks and
//! produces datagrams, with no socket and no clock. [`serve`] runs it on a UDP
//! socket under one of two clocks ([`Clock`]).
//!
//! One tick of the vehicle is one tick of the world. Per tick it first flies
//! the latest setpoint (one discrete move toward it, by the world's rules),
//! then advances its boot time by `tick_ms` and sends the tick's telemetry in
//! one datagram: HEARTBEAT when due (1 Hz, and at once on any change of arm
//! state or mode), SYS_STATUS, MISSION_CURRENT when due or when the fence
//! changed, the camera's LANDING_TARGET when the world says the target is
//! visible, and LOCAL_POSITION_NED last. An episode starts when offboard is
//! first engaged and ends when the world says so: the vehicle then lands
//! (disarms), resets the world with the next seed, and publishes the new
//! fence.

use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use runtime::link::mavlink::dialects::common::{
    LandingTargetType, MavAutopilot, MavBool, MavCmd, MavFrame, MavMessage, MavMissionResult,
    MavMissionType, MavModeFlag, MavParamType, MavResult, MavSeverity, MavState,
    MavSysStatusSensor, MavSysStatusSensorExtended, MavType, MissionState, COMMAND_ACK_DATA,
    COMMAND_LONG_DATA, HEARTBEAT_DATA, LANDING_TARGET_DATA, LOCAL_POSITION_NED_DATA,
    MISSION_ACK_DATA, MISSION_COUNT_DATA, MISSION_CURRENT_DATA, MISSION_ITEM_INT_DATA,
    NAMED_VALUE_INT_DATA, PARAM_VALUE_DATA, SET_POSITION_TARGET_LOCAL_NED_DATA, STATUSTEXT_DATA,
    SYS_STATUS_DATA,
};
use runtime::link::mavlink::MessageData;
use runtime::link::wire::{self, px4, Param};
use runtime::link::{Encoder, Frames, RawFrame, RxCounters};
use world::metrics::EpisodeMetrics;
use world::policy::PolicyCounters;
use world::{Action, Scenario, World};

/// Bytes of one outgoing datagram (a tick's telemetry, or a batch of replies).
pub const DATAGRAM_CAPACITY: usize = 8 * runtime::link::MAX_FRAME_LEN;

/// One outgoing datagram.
pub type Datagram = heapless::Vec<u8, DATAGRAM_CAPACITY>;

/// Most peers (ground stations, the firmware) telemetry is sent to.
pub const MAX_PEERS: usize = 8;

/// What drives the vehicle's ticks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Clock {
    /// The world advances one tick each time the firmware has answered the
    /// last one (a SET_POSITION_TARGET_LOCAL_NED carrying the telemetry's
    /// `time_boot_ms`); an unanswered tick is sent again after
    /// `retransmit_ms` of wall time. Deterministic at any speed.
    Lockstep {
        /// Wall time before an unanswered tick's telemetry is sent again.
        retransmit_ms: u64,
    },
    /// Ticks at `rate_hz * speed` per wall second, answered or not (PX4's
    /// `PX4_SIM_SPEED_FACTOR`).
    RealTime {
        /// Speed factor: 2 runs twice as fast as real time.
        speed: f64,
    },
}

/// How the vehicle is set up.
#[derive(Clone, Debug)]
pub struct VehicleConfig {
    /// The world it flies in.
    pub scenario: Scenario,
    /// One seed per episode; after the last episode the vehicle powers off.
    pub seeds: Vec<u64>,
    /// Vehicle time per world tick, milliseconds (100 for a 10 Hz tick rate).
    pub tick_ms: u32,
    /// Setpoints older than this in offboard make the vehicle fail safe to
    /// hold (PX4's COM_OF_LOSS_T), vehicle milliseconds.
    pub offboard_loss_ms: u32,
    /// Setpoints must have streamed this long before offboard is accepted,
    /// vehicle milliseconds.
    pub offboard_stream_ms: u32,
}

impl VehicleConfig {
    /// Defaults: 10 Hz ticks, 1 s offboard-loss timeout, 1 s of setpoints before offboard.
    pub fn new(scenario: Scenario, seeds: Vec<u64>) -> VehicleConfig {
        VehicleConfig {
            scenario,
            seeds,
            tick_ms: 100,
            offboard_loss_ms: 1000,
            offboard_stream_ms: 1000,
        }
    }
}

/// What the vehicle did, for link statistics.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct VehicleCounters {
    /// Received frames by fate.
    #[serde(rename = "received")]
    pub rx: RxCounters,
    /// Frames sent.
    pub frames_sent: u64,
    /// Frames that did not fit in a datagram.
    pub tx_overflow: u64,
    /// Datagrams that could not be sent (socket errors).
    pub send_errors: u64,
    /// World ticks flown.
    pub ticks: u64,
    /// Setpoints accepted.
    pub setpoints: u64,
    /// Setpoints refused (wrong frame, type mask, target or non-finite values).
    pub setpoints_rejected: u64,
    /// Commands accepted.
    pub commands_accepted: u64,
    /// Commands refused (denied or temporarily rejected).
    pub commands_refused: u64,
    /// Commands answered MAV_RESULT_UNSUPPORTED.
    pub commands_unsupported: u64,
    /// Times offboard was lost for want of setpoints (failsafe to hold).
    pub failsafe_events: u64,
    /// Fence items served.
    pub fence_items_served: u64,
    /// Lockstep ticks whose telemetry had to be sent again.
    pub lockstep_retransmits: u64,
}

#[derive(Clone, Copy, Debug)]
struct Setpoint {
    time_ms: u32,
    ned: [f32; 3],
}

/// Streams the vehicle sends, with their intervals (SET_MESSAGE_INTERVAL).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Stream {
    Heartbeat = 0,
    SysStatus = 1,
    MissionCurrent = 2,
    LocalPosition = 3,
}

impl Stream {
    fn of_message(id: u32) -> Option<Stream> {
        match id {
            HEARTBEAT_DATA::ID => Some(Stream::Heartbeat),
            SYS_STATUS_DATA::ID => Some(Stream::SysStatus),
            MISSION_CURRENT_DATA::ID => Some(Stream::MissionCurrent),
            LOCAL_POSITION_NED_DATA::ID => Some(Stream::LocalPosition),
            _ => None,
        }
    }
}

/// The simulated autopilot, without a socket.
#[derive(Debug)]
pub struct Vehicle {
    cfg: VehicleConfig,
    lockstep: bool,
    world: World,
    episode: usize,
    results: Vec<EpisodeMetrics>,
    time_ms: u32,
    armed: bool,
    airborne: bool,
    offboard: bool,
    started: bool,
    skip_step: bool,
    finished: bool,
    setpoint: Option<Setpoint>,
    setpoint_rx_ms: Option<u32>,
    stream_start_ms: Option<u32>,
    fence_id: u32,
    fence_changed: bool,
    /// The firmware's latest shield counts (`TRK_SHIELD`, `TRK_BLOCKS`).
    shield_reported: PolicyCounters,
    /// Interval per stream, vehicle milliseconds; `None` is off.
    intervals: [Option<u32>; 4],
    last_sent_ms: [Option<u32>; 4],
    state_changed: bool,
    statustext: Option<(MavSeverity, String)>,
    answered: bool,
    ap: Encoder,
    camera: Encoder,
    counters: VehicleCounters,
}

impl Vehicle {
    /// A vehicle on the ground, disarmed, its world reset for the first episode.
    pub fn new(cfg: VehicleConfig, lockstep: bool) -> Vehicle {
        let mut world = World::new(cfg.scenario.clone());
        if let Some(&seed) = cfg.seeds.first() {
            world.reset(seed);
        }
        let tick = cfg.tick_ms.max(1);
        Vehicle {
            lockstep,
            world,
            episode: 0,
            results: Vec::new(),
            time_ms: 0,
            armed: false,
            airborne: false,
            offboard: false,
            started: false,
            skip_step: false,
            finished: cfg.seeds.is_empty(),
            setpoint: None,
            setpoint_rx_ms: None,
            stream_start_ms: None,
            fence_id: 1,
            fence_changed: true,
            shield_reported: PolicyCounters::default(),
            intervals: [Some(1000), Some(tick), Some(1000), Some(tick)],
            last_sent_ms: [None; 4],
            state_changed: true,
            statustext: None,
            answered: false,
            ap: Encoder::new(wire::VEHICLE_SYSTEM, wire::AUTOPILOT_COMPONENT),
            camera: Encoder::new(wire::VEHICLE_SYSTEM, wire::CAMERA_COMPONENT),
            counters: VehicleCounters::default(),
            cfg,
        }
    }

    /// Episode metrics so far, one per finished episode.
    pub fn results(&self) -> &[EpisodeMetrics] {
        &self.results
    }

    /// What happened so far.
    pub fn counters(&self) -> &VehicleCounters {
        &self.counters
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
        self.offboard
    }

    /// Whether it is armed.
    pub fn armed(&self) -> bool {
        self.armed
    }

    /// One tick: fly the latest setpoint, advance the clock, fail safe if the
    /// setpoints stopped, then write the tick's telemetry to `out`.
    pub fn tick(&mut self, out: &mut Datagram) {
        if self.finished {
            self.push_heartbeat(out);
            return;
        }
        if self.started {
            if self.skip_step {
                // The tick that engaged offboard: the world is still at tick 0,
                // and the first decision is the answer to the telemetry below.
                self.skip_step = false;
            } else {
                self.step_world();
            }
        }
        self.time_ms = self.time_ms.saturating_add(self.cfg.tick_ms.max(1));
        if self.offboard {
            let age = self
                .setpoint_rx_ms
                .map_or(u32::MAX, |t| self.time_ms.saturating_sub(t));
            if age > self.cfg.offboard_loss_ms {
                self.offboard = false;
                self.state_changed = true;
                self.counters.failsafe_events += 1;
                self.statustext = Some((
                    MavSeverity::MAV_SEVERITY_WARNING,
                    "Failsafe: offboard setpoints lost, holding".into(),
                ));
            }
        }
        self.answered = false;
        self.emit_telemetry(out);
    }

    fn step_world(&mut self) {
        let action = if self.offboard {
            self.action_toward_setpoint()
        } else {
            Action::Hold
        };
        self.world.step(action);
        self.counters.ticks += 1;
        if self.world.layout().iter().any(|o| o.is_dynamic()) {
            // Moving buildings: the map is new every tick.
            self.fence_id = self.fence_id.wrapping_add(1).max(1);
            self.fence_changed = true;
        }
        if self.world.done() {
            self.end_episode();
        }
    }

    /// One discrete move toward the setpoint: along the axis with the largest
    /// offset in moves (steps horizontally, levels vertically), or hold when
    /// the setpoint is less than half a move away on every axis.
    fn action_toward_setpoint(&self) -> Action {
        let Some(sp) = self.setpoint else {
            return Action::Hold;
        };
        let spec = &self.cfg.scenario.uav;
        let target = wire::world_from_ned(sp.ned);
        let now = self.world.uav_position();
        let step = spec.step_m.max(1e-9);
        let level = spec.level_step_m().max(1e-9);
        let moves = [
            (f64::from(target[0]) - now.x) / step,
            (f64::from(target[1]) - now.y) / step,
            (f64::from(target[2]) - now.z) / level,
        ];
        let (axis, offset) = moves
            .iter()
            .copied()
            .enumerate()
            .fold((0, 0.0f64), |best, (i, m)| {
                if m.abs() > best.1.abs() {
                    (i, m)
                } else {
                    best
                }
            });
        if offset.abs() < 0.5 {
            return Action::Hold;
        }
        match (axis, offset > 0.0) {
            (0, true) => Action::East,
            (0, false) => Action::West,
            (1, true) => Action::North,
            (1, false) => Action::South,
            (_, true) => Action::Up,
            (_, false) => Action::Down,
        }
    }

    fn end_episode(&mut self) {
        self.results
            .push(self.world.tally().metrics(self.shield_reported));
        self.episode += 1;
        self.started = false;
        self.armed = false;
        self.airborne = false;
        self.offboard = false;
        self.setpoint = None;
        self.setpoint_rx_ms = None;
        self.stream_start_ms = None;
        self.shield_reported = PolicyCounters::default();
        self.state_changed = true;
        match self.cfg.seeds.get(self.episode) {
            Some(&seed) => {
                self.world.reset(seed);
                self.fence_id = self.fence_id.wrapping_add(1).max(1);
                self.fence_changed = true;
                self.statustext = Some((
                    MavSeverity::MAV_SEVERITY_INFO,
                    format!("Episode {} done, landed", self.episode),
                ));
            }
            None => {
                self.finished = true;
                self.statustext = Some((
                    MavSeverity::MAV_SEVERITY_INFO,
                    "All episodes done, powering off".into(),
                ));
            }
        }
    }

    fn due(&mut self, s: Stream) -> bool {
        let i = s as usize;
        let Some(interval) = self.intervals[i] else {
            return false;
        };
        let due = self.last_sent_ms[i].is_none_or(|t| self.time_ms.saturating_sub(t) >= interval);
        if due {
            self.last_sent_ms[i] = Some(self.time_ms);
        }
        due
    }

    fn push<D: MessageData>(&mut self, msg: &D, out: &mut Datagram) {
        match self.ap.push(msg, out) {
            Ok(()) => self.counters.frames_sent += 1,
            Err(_) => self.counters.tx_overflow += 1,
        }
    }

    fn heartbeat(&self) -> HEARTBEAT_DATA {
        let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if self.armed {
            base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
                | MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED;
        }
        let custom_mode = if self.offboard {
            base |= MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED;
            px4::custom_mode(px4::MAIN_OFFBOARD, 0)
        } else {
            base |= MavModeFlag::MAV_MODE_FLAG_AUTO_ENABLED;
            px4::custom_mode(px4::MAIN_AUTO, px4::SUB_AUTO_LOITER)
        };
        let system_status = if self.finished {
            MavState::MAV_STATE_POWEROFF
        } else if self.armed {
            MavState::MAV_STATE_ACTIVE
        } else {
            MavState::MAV_STATE_STANDBY
        };
        HEARTBEAT_DATA {
            custom_mode,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: base,
            system_status,
            mavlink_version: 3,
        }
    }

    fn push_heartbeat(&mut self, out: &mut Datagram) {
        let hb = self.heartbeat();
        self.push(&hb, out);
    }

    /// The current tick's telemetry again (lockstep's retransmission), built
    /// from the vehicle's state now, its heartbeat first: a datagram saved
    /// from the tick would repeat a heartbeat from before an arm or a mode
    /// change that happened while the vehicle waited, and the firmware would
    /// see the flight end; and a peer that lost the first heartbeat must
    /// get one.
    pub fn repeat_tick(&mut self, out: &mut Datagram) {
        self.state_changed = true;
        if !self.finished {
            self.emit_telemetry(out);
        } else {
            self.push_heartbeat(out);
        }
    }

    fn emit_telemetry(&mut self, out: &mut Datagram) {
        if self.due(Stream::Heartbeat) || self.state_changed {
            self.state_changed = false;
            self.push_heartbeat(out);
        }
        if let Some((severity, text)) = self.statustext.take() {
            let st = STATUSTEXT_DATA {
                severity,
                text: text.as_str().into(),
                id: 0,
                chunk_seq: 0,
            };
            self.push(&st, out);
        }
        if self.due(Stream::SysStatus) {
            let sensors = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO
                | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_ACCEL
                | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS;
            let status = SYS_STATUS_DATA {
                onboard_control_sensors_present: sensors,
                onboard_control_sensors_enabled: sensors,
                onboard_control_sensors_health: sensors,
                load: 0,
                voltage_battery: 16_800,
                current_battery: -1,
                drop_rate_comm: 0,
                errors_comm: u16::try_from(self.counters.rx.crc_errors).unwrap_or(u16::MAX),
                errors_count1: 0,
                errors_count2: 0,
                errors_count3: 0,
                errors_count4: 0,
                battery_remaining: -1,
                onboard_control_sensors_present_extended: MavSysStatusSensorExtended::empty(),
                onboard_control_sensors_enabled_extended: MavSysStatusSensorExtended::empty(),
                onboard_control_sensors_health_extended: MavSysStatusSensorExtended::empty(),
            };
            self.push(&status, out);
        }
        if self.due(Stream::MissionCurrent) || self.fence_changed {
            self.fence_changed = false;
            let mc = MISSION_CURRENT_DATA {
                seq: 0,
                total: 0,
                mission_state: MissionState::MISSION_STATE_NO_MISSION,
                mission_mode: 0,
                mission_id: 0,
                fence_id: self.fence_id,
                rally_points_id: 0,
            };
            self.push(&mc, out);
        }
        // Every tick: the camera's report (invalid when the target is not
        // seen) and the fence id in force, stamped with the tick, so the
        // firmware can tell a lost report from "not seen" (TRK_TICK_RPT).
        let sensed = self.world.sense();
        let rel = sensed.target_from_uav;
        let rel_world = rel.map_or([0.0; 3], |r| [r.x as f32, r.y as f32, r.z as f32]);
        // The camera reports the target's offset from the vehicle, NED.
        let ned = wire::ned_from_world(rel_world);
        let (angle_x, angle_y, distance) = rel.map_or((0.0, 0.0, 0.0), |r| {
            let depth = -r.z;
            (
                r.x.atan2(depth) as f32,
                r.y.atan2(depth) as f32,
                r.norm() as f32,
            )
        });
        let lt = LANDING_TARGET_DATA {
            time_usec: u64::from(self.time_ms) * 1000,
            angle_x,
            angle_y,
            distance,
            size_x: 0.0,
            size_y: 0.0,
            target_num: 0,
            frame: MavFrame::MAV_FRAME_LOCAL_OFFSET_NED,
            x: ned[0],
            y: ned[1],
            z: ned[2],
            q: [1.0, 0.0, 0.0, 0.0],
            mavtype: LandingTargetType::LANDING_TARGET_TYPE_VISION_OTHER,
            position_valid: if rel.is_some() {
                MavBool::MAV_BOOL_TRUE
            } else {
                MavBool::MAV_BOOL_FALSE
            },
        };
        match self.camera.push(&lt, out) {
            Ok(()) => self.counters.frames_sent += 1,
            Err(_) => self.counters.tx_overflow += 1,
        }
        let stamp = NAMED_VALUE_INT_DATA {
            time_boot_ms: self.time_ms,
            value: i32::from_ne_bytes(self.fence_id.to_ne_bytes()),
            name: wire::FENCE_VALUE_NAME.into(),
        };
        self.push(&stamp, out);
        if self.due(Stream::LocalPosition) || self.lockstep {
            let p = self.world.uav_position();
            let ned = wire::ned_from_world([p.x as f32, p.y as f32, p.z as f32]);
            let lp = LOCAL_POSITION_NED_DATA {
                time_boot_ms: self.time_ms,
                x: ned[0],
                y: ned[1],
                z: ned[2],
                vx: 0.0,
                vy: 0.0,
                vz: 0.0,
            };
            self.push(&lp, out);
        }
    }

    /// Handles a datagram from a peer; replies for that peer go to `reply`.
    pub fn on_datagram(&mut self, bytes: &[u8], reply: &mut Datagram) {
        let mut frames = Frames::new(bytes);
        for item in frames.by_ref() {
            match item {
                Ok(frame) => {
                    self.counters.rx.frames += 1;
                    self.on_frame(&frame, reply);
                }
                Err(e) => self.counters.rx.count(e),
            }
        }
        self.counters.rx.garbage_bytes += frames.garbage_bytes();
    }

    fn for_me(system: u8, component: u8) -> bool {
        (system == wire::VEHICLE_SYSTEM || system == 0)
            && (component == wire::AUTOPILOT_COMPONENT || component == 0)
    }

    fn on_frame(&mut self, frame: &RawFrame<'_>, reply: &mut Datagram) {
        let msg = match frame.decode() {
            Ok(m) => m,
            Err(_) if frame.message_id == COMMAND_LONG_DATA::ID => {
                // A command this dialect does not know (an unknown enum value):
                // still answered, from the raw payload.
                self.on_raw_command(frame, reply);
                return;
            }
            Err(_) => {
                self.counters.rx.malformed += 1;
                return;
            }
        };
        match msg {
            MavMessage::COMMAND_LONG(c) if Self::for_me(c.target_system, c.target_component) => {
                let result = self.on_command(&c);
                self.ack(c.command as u16, result, frame, reply);
            }
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp)
                if Self::for_me(sp.target_system, sp.target_component) =>
            {
                self.on_setpoint(&sp)
            }
            MavMessage::PARAM_REQUEST_LIST(p)
                if Self::for_me(p.target_system, p.target_component) =>
            {
                for param in Param::ALL {
                    self.push_param(param, reply);
                }
            }
            MavMessage::PARAM_REQUEST_READ(p)
                if Self::for_me(p.target_system, p.target_component) =>
            {
                let by_index = usize::try_from(p.param_index)
                    .ok()
                    .and_then(|i| Param::ALL.get(i).copied());
                let by_name = || Param::from_name(p.param_id.to_str().unwrap_or("").as_bytes());
                match by_index.or_else(by_name) {
                    Some(param) => self.push_param(param, reply),
                    None => self.counters.rx.ignored += 1,
                }
            }
            MavMessage::PARAM_SET(p) if Self::for_me(p.target_system, p.target_component) => {
                // The rules are the scenario's: read-only, answered with the value in force.
                match Param::from_name(p.param_id.to_str().unwrap_or("").as_bytes()) {
                    Some(param) => self.push_param(param, reply),
                    None => self.counters.rx.ignored += 1,
                }
            }
            MavMessage::MISSION_REQUEST_LIST(r)
                if Self::for_me(r.target_system, r.target_component) =>
            {
                let count = match r.mission_type {
                    MavMissionType::MAV_MISSION_TYPE_FENCE => self.fence_len(),
                    _ => 0,
                };
                let mc = MISSION_COUNT_DATA {
                    count,
                    target_system: frame.system_id,
                    target_component: frame.component_id,
                    mission_type: r.mission_type,
                    opaque_id: if r.mission_type == MavMissionType::MAV_MISSION_TYPE_FENCE {
                        self.fence_id
                    } else {
                        0
                    },
                };
                self.push(&mc, reply);
            }
            MavMessage::MISSION_REQUEST_INT(r)
                if Self::for_me(r.target_system, r.target_component) =>
            {
                let item = (r.mission_type == MavMissionType::MAV_MISSION_TYPE_FENCE)
                    .then(|| self.fence_item(r.seq, frame))
                    .flatten();
                match item {
                    Some(item) => {
                        self.counters.fence_items_served += 1;
                        self.push(&item, reply);
                    }
                    None => {
                        let nack = MISSION_ACK_DATA {
                            target_system: frame.system_id,
                            target_component: frame.component_id,
                            mavtype: MavMissionResult::MAV_MISSION_INVALID_SEQUENCE,
                            mission_type: r.mission_type,
                            opaque_id: 0,
                        };
                        self.push(&nack, reply);
                    }
                }
            }
            MavMessage::NAMED_VALUE_INT(v) => {
                let count = u64::try_from(v.value).unwrap_or(0);
                let r = &mut self.shield_reported;
                match v.name.to_str() {
                    Ok(wire::SHIELD_VALUE_NAME) => r.shield_interventions = count,
                    Ok(wire::SHIELD_BLOCKS_VALUE_NAME) => r.shield_collision_blocks = count,
                    Ok(wire::SHIELD_MOVING_VALUE_NAME) => r.shield_moving_blocks = count,
                    Ok(wire::SHIELD_ALTITUDE_VALUE_NAME) => r.shield_altitude_masks = count,
                    Ok(wire::SHIELD_FORCED_VALUE_NAME) => r.shield_forced = count,
                    _ => {
                        self.counters.rx.ignored += 1;
                        return;
                    }
                }
                r.shield_static_blocks = r
                    .shield_collision_blocks
                    .saturating_sub(r.shield_moving_blocks);
            }
            MavMessage::HEARTBEAT(_) | MavMessage::MISSION_ACK(_) => {}
            _ => self.counters.rx.ignored += 1,
        }
    }

    fn on_raw_command(&mut self, frame: &RawFrame<'_>, reply: &mut Datagram) {
        // COMMAND_LONG: seven f32 params, then command (u16), target system, target component.
        let mut p = [0u8; COMMAND_LONG_DATA::ENCODED_LEN];
        let n = frame.payload.len().min(p.len());
        p[..n].copy_from_slice(&frame.payload[..n]);
        if !Self::for_me(p[30], p[31]) {
            self.counters.rx.ignored += 1;
            return;
        }
        let command = u16::from_le_bytes([p[28], p[29]]);
        self.ack(command, MavResult::MAV_RESULT_UNSUPPORTED, frame, reply);
    }

    fn ack(&mut self, command: u16, result: MavResult, frame: &RawFrame<'_>, reply: &mut Datagram) {
        match result {
            MavResult::MAV_RESULT_ACCEPTED => self.counters.commands_accepted += 1,
            MavResult::MAV_RESULT_UNSUPPORTED => self.counters.commands_unsupported += 1,
            _ => self.counters.commands_refused += 1,
        }
        let ack = COMMAND_ACK_DATA {
            command: MavCmd::default(),
            result,
            progress: 0,
            result_param2: 0,
            target_system: frame.system_id,
            target_component: frame.component_id,
        };
        let mut payload = [0u8; COMMAND_ACK_DATA::ENCODED_LEN];
        ack.ser(runtime::link::mavlink::MavlinkVersion::V2, &mut payload);
        // The command id is the first field on the wire; written raw so that
        // ids the dialect does not know are echoed too.
        payload[..2].copy_from_slice(&command.to_le_bytes());
        match self.ap.push_raw(
            COMMAND_ACK_DATA::ID,
            COMMAND_ACK_DATA::EXTRA_CRC,
            &payload,
            reply,
        ) {
            Ok(()) => self.counters.frames_sent += 1,
            Err(_) => self.counters.tx_overflow += 1,
        }
    }

    fn on_command(&mut self, c: &COMMAND_LONG_DATA) -> MavResult {
        match c.command {
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                if c.param1 == 1.0 {
                    if self.finished {
                        return MavResult::MAV_RESULT_DENIED;
                    }
                    if !self.armed {
                        self.armed = true;
                        self.state_changed = true;
                    }
                    MavResult::MAV_RESULT_ACCEPTED
                } else if c.param1 == 0.0 {
                    if self.started {
                        // In the air: PX4 refuses, and a forced disarm would
                        // drop the vehicle out of the episode.
                        return MavResult::MAV_RESULT_DENIED;
                    }
                    if self.armed {
                        self.armed = false;
                        self.airborne = false;
                        self.offboard = false;
                        self.state_changed = true;
                    }
                    MavResult::MAV_RESULT_ACCEPTED
                } else {
                    MavResult::MAV_RESULT_DENIED
                }
            }
            MavCmd::MAV_CMD_NAV_TAKEOFF => {
                if !self.armed {
                    return MavResult::MAV_RESULT_DENIED;
                }
                // The world has no ground phase: the UAV hovers at its start
                // level, which is the takeoff altitude.
                self.airborne = true;
                MavResult::MAV_RESULT_ACCEPTED
            }
            MavCmd::MAV_CMD_DO_SET_MODE => {
                let custom = (c.param1 as u32) & 1 == 1;
                let main = c.param2 as u32;
                let sub = c.param3 as u32;
                if !custom {
                    return MavResult::MAV_RESULT_DENIED;
                }
                if main == u32::from(px4::MAIN_OFFBOARD) {
                    self.request_offboard()
                } else if main == u32::from(px4::MAIN_AUTO)
                    && sub == u32::from(px4::SUB_AUTO_LOITER)
                {
                    if self.offboard {
                        self.offboard = false;
                        self.state_changed = true;
                    }
                    MavResult::MAV_RESULT_ACCEPTED
                } else {
                    MavResult::MAV_RESULT_DENIED
                }
            }
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                let Some(stream) = Stream::of_message(c.param1 as u32) else {
                    return MavResult::MAV_RESULT_DENIED;
                };
                if stream == Stream::LocalPosition && self.lockstep {
                    // LOCAL_POSITION_NED is the lockstep clock: one per tick, always.
                    return MavResult::MAV_RESULT_DENIED;
                }
                let interval_us = c.param2;
                let default = match stream {
                    Stream::Heartbeat | Stream::MissionCurrent => 1000,
                    Stream::SysStatus | Stream::LocalPosition => self.cfg.tick_ms,
                };
                self.intervals[stream as usize] = if interval_us < 0.0 {
                    None
                } else if interval_us == 0.0 {
                    Some(default)
                } else {
                    Some((interval_us / 1000.0).clamp(1.0, 3.6e6) as u32)
                };
                MavResult::MAV_RESULT_ACCEPTED
            }
            _ => MavResult::MAV_RESULT_UNSUPPORTED,
        }
    }

    fn request_offboard(&mut self) -> MavResult {
        if self.offboard {
            return MavResult::MAV_RESULT_ACCEPTED;
        }
        let streaming = match (self.stream_start_ms, self.setpoint_rx_ms) {
            (Some(start), Some(last)) => {
                last.saturating_sub(start) >= self.cfg.offboard_stream_ms
                    && self.time_ms.saturating_sub(last) <= self.cfg.offboard_loss_ms
            }
            _ => false,
        };
        if !self.armed || !streaming || self.finished {
            return MavResult::MAV_RESULT_TEMPORARILY_REJECTED;
        }
        self.offboard = true;
        self.state_changed = true;
        if !self.started {
            self.started = true;
            self.skip_step = true;
        }
        MavResult::MAV_RESULT_ACCEPTED
    }

    fn on_setpoint(&mut self, sp: &SET_POSITION_TARGET_LOCAL_NED_DATA) {
        let position_bits = sp.type_mask.bits() & 0b111;
        let finite = sp.x.is_finite() && sp.y.is_finite() && sp.z.is_finite();
        if sp.coordinate_frame != MavFrame::MAV_FRAME_LOCAL_NED || position_bits != 0 || !finite {
            self.counters.setpoints_rejected += 1;
            return;
        }
        if self
            .setpoint
            .is_some_and(|last| sp.time_boot_ms < last.time_ms)
        {
            // Older than the one in force: a late or reordered frame.
            self.counters.setpoints_rejected += 1;
            return;
        }
        self.counters.setpoints += 1;
        let gap = self.setpoint_rx_ms.map(|t| self.time_ms.saturating_sub(t));
        if self.stream_start_ms.is_none() || gap.is_some_and(|g| g > self.cfg.offboard_loss_ms) {
            self.stream_start_ms = Some(self.time_ms);
        }
        self.setpoint = Some(Setpoint {
            time_ms: sp.time_boot_ms,
            ned: [sp.x, sp.y, sp.z],
        });
        self.setpoint_rx_ms = Some(self.time_ms);
        if sp.time_boot_ms == self.time_ms {
            self.answered = true;
        }
    }

    fn push_param(&mut self, param: Param, reply: &mut Datagram) {
        let s = &self.cfg.scenario;
        let value = match param {
            Param::StepM => s.uav.step_m as f32,
            Param::HMinM => s.uav.h_min_m as f32,
            Param::HMaxM => s.uav.h_max_m as f32,
            Param::NLevels => s.uav.n_levels as f32,
            Param::FovRad => s.fov.half_angle_rad as f32,
            Param::MarginM => s.uav.margin_m as f32,
            Param::Hold => f32::from(u8::from(s.uav.hold_enabled)),
            Param::TickMs => self.cfg.tick_ms as f32,
            // Every tick carries its camera report and fence stamp.
            Param::TickReports => 1.0,
        };
        let pv = PARAM_VALUE_DATA {
            param_value: value,
            param_count: Param::COUNT as u16,
            param_index: param.index() as u16,
            param_id: param.name().into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        };
        self.push(&pv, reply);
    }

    /// Fence items: the arena's four corners as an inclusion polygon, then
    /// one circular exclusion per building.
    fn fence_len(&self) -> u16 {
        u16::try_from(4 + self.world.obstacles().len()).unwrap_or(u16::MAX)
    }

    fn fence_item(&self, seq: u16, frame: &RawFrame<'_>) -> Option<MISSION_ITEM_INT_DATA> {
        let side = self.cfg.scenario.side_m;
        let corners = [(0.0, 0.0), (side, 0.0), (side, side), (0.0, side)];
        let (command, x_east, y_north, param1, z) = match usize::from(seq) {
            i @ 0..=3 => (
                MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                corners[i].0,
                corners[i].1,
                4.0,
                0.0,
            ),
            i => {
                let c = self.world.obstacles().get(i - 4)?;
                // NED z is down: the top of the building is at z = -height.
                (
                    MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
                    c.center.x,
                    c.center.y,
                    c.radius_m as f32,
                    -(c.height_m as f32),
                )
            }
        };
        Some(MISSION_ITEM_INT_DATA {
            param1,
            param2: 0.0,
            param3: 0.0,
            param4: 0.0,
            x: wire::fence_from_m(y_north),
            y: wire::fence_from_m(x_east),
            z,
            seq,
            command,
            target_system: frame.system_id,
            target_component: frame.component_id,
            frame: MavFrame::MAV_FRAME_LOCAL_NED,
            current: 0,
            autocontinue: 0,
            mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
        })
    }
}

/// What [`serve`] hands back.
#[derive(Clone, Debug)]
pub struct VehicleReport {
    /// Metrics of every finished episode.
    pub episodes: Vec<EpisodeMetrics>,
    /// Link statistics.
    pub counters: VehicleCounters,
    /// Wall time from the first tick to the last, seconds.
    pub wall_s: f64,
}

/// Why [`serve`] stopped early.
#[derive(Debug)]
pub enum ServeError {
    /// The socket failed.
    Io(io::Error),
    /// The wall-clock limit passed before every episode was flown.
    TimedOut {
        /// Episodes finished.
        episodes_done: usize,
        /// World tick of the episode in progress.
        tick: u32,
    },
}

impl std::fmt::Display for ServeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ServeError::Io(e) => write!(f, "vehicle socket: {e}"),
            ServeError::TimedOut { episodes_done, tick } => write!(
                f,
                "the vehicle ran out of wall time after {episodes_done} episodes (tick {tick} of the next): is the firmware connected?"
            ),
        }
    }
}

impl std::error::Error for ServeError {}

impl From<io::Error> for ServeError {
    fn from(e: io::Error) -> ServeError {
        ServeError::Io(e)
    }
}

fn remember(peers: &mut Vec<SocketAddr>, from: SocketAddr) {
    if !peers.contains(&from) {
        if peers.len() == MAX_PEERS {
            peers.remove(0);
        }
        peers.push(from);
    }
}

fn is_timeout(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut | io::ErrorKind::Interrupted
    )
}

/// Runs `vehicle` on `socket` until every episode is flown, `stop` is set or
/// `wall_limit` passes. Telemetry goes to every peer that has sent a datagram
/// (like PX4's `udpin`); replies go to the peer that asked. `on_episode` is
/// called with each finished episode's metrics.
pub fn serve(
    socket: &UdpSocket,
    mut vehicle: Vehicle,
    clock: Clock,
    stop: &AtomicBool,
    wall_limit: Duration,
    mut on_episode: impl FnMut(usize, &EpisodeMetrics),
) -> Result<VehicleReport, ServeError> {
    let mut buf = vec![0u8; 65_536];
    let mut peers: Vec<SocketAddr> = Vec::new();
    let mut reply = Datagram::new();
    let mut telemetry = Datagram::new();
    let started = Instant::now();
    let deadline = started + wall_limit;
    let poll = Duration::from_millis(50);
    let tick_wall = match clock {
        Clock::RealTime { speed } => {
            let speed = if speed.is_finite() && speed > 0.0 {
                speed
            } else {
                1.0
            };
            Some(Duration::from_secs_f64(
                f64::from(vehicle.cfg.tick_ms.max(1)) / 1000.0 / speed,
            ))
        }
        Clock::Lockstep { .. } => None,
    };
    let retransmit = match clock {
        Clock::Lockstep { retransmit_ms } => Duration::from_millis(retransmit_ms.max(1)),
        Clock::RealTime { .. } => poll,
    };

    let mut receive = |vehicle: &mut Vehicle,
                       peers: &mut Vec<SocketAddr>,
                       timeout: Duration|
     -> io::Result<bool> {
        socket.set_read_timeout(Some(timeout.max(Duration::from_micros(100))))?;
        match socket.recv_from(&mut buf) {
            Ok((n, from)) => {
                remember(peers, from);
                reply.clear();
                vehicle.on_datagram(&buf[..n], &mut reply);
                if !reply.is_empty() && socket.send_to(&reply, from).is_err() {
                    vehicle.counters.send_errors += 1;
                }
                Ok(true)
            }
            Err(e) if is_timeout(&e) => Ok(false),
            // A peer that went away (ICMP port unreachable) is not our failure.
            Err(e)
                if e.kind() == io::ErrorKind::ConnectionRefused
                    || e.kind() == io::ErrorKind::ConnectionReset =>
            {
                Ok(false)
            }
            Err(e) => Err(e),
        }
    };
    let broadcast = |vehicle: &mut Vehicle, peers: &[SocketAddr], d: &Datagram| {
        for p in peers {
            if socket.send_to(d, p).is_err() {
                vehicle.counters.send_errors += 1;
            }
        }
    };

    let mut next_tick = Instant::now();
    let mut episodes_seen = 0;
    loop {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        if Instant::now() > deadline {
            return Err(ServeError::TimedOut {
                episodes_done: vehicle.results().len(),
                tick: vehicle.world().tick(),
            });
        }
        if tick_wall.is_none() && peers.is_empty() {
            // Lockstep: no simulated time passes before someone listens.
            receive(&mut vehicle, &mut peers, poll)?;
            continue;
        }
        telemetry.clear();
        vehicle.tick(&mut telemetry);
        while episodes_seen < vehicle.results().len() {
            on_episode(episodes_seen, &vehicle.results()[episodes_seen]);
            episodes_seen += 1;
        }
        broadcast(&mut vehicle, &peers, &telemetry);
        if vehicle.finished() {
            // Say so a few times: UDP may lose one.
            for _ in 0..3 {
                telemetry.clear();
                vehicle.push_heartbeat(&mut telemetry);
                broadcast(&mut vehicle, &peers, &telemetry);
            }
            break;
        }
        match tick_wall {
            None => {
                let mut sent_at = Instant::now();
                while !vehicle.answered()
                    && !stop.load(Ordering::Relaxed)
                    && Instant::now() < deadline
                {
                    let wait = retransmit.saturating_sub(sent_at.elapsed());
                    if !receive(&mut vehicle, &mut peers, wait)? && sent_at.elapsed() >= retransmit
                    {
                        vehicle.counters.lockstep_retransmits += 1;
                        telemetry.clear();
                        vehicle.repeat_tick(&mut telemetry);
                        broadcast(&mut vehicle, &peers, &telemetry);
                        sent_at = Instant::now();
                    }
                }
            }
            Some(period) => {
                next_tick += period;
                let now = Instant::now();
                if next_tick < now {
                    // Running late (a slow machine): do not try to catch up in a burst.
                    next_tick = now;
                }
                while Instant::now() < next_tick {
                    let wait = next_tick.saturating_duration_since(Instant::now());
                    receive(&mut vehicle, &mut peers, wait)?;
                }
            }
        }
    }
    Ok(VehicleReport {
        episodes: vehicle.results().to_vec(),
        counters: vehicle.counters,
        wall_s: started.elapsed().as_secs_f64(),
    })
}
