//! The one test harness of the firmware and its services: a blob, a
//! firmware flying it, and [`Harness`], a hand-driven autopilot (frames in,
//! the firmware's answers decoded), and [`port`] for a service driven on
//! its own. Every unit test of `link::firmware`, `link::params`,
//! `link::fence` and `link::command` uses it, and it is their one window on
//! the firmware's private state ([`Harness::tick_ms`], [`Harness::param_values`],
//! [`Harness::map`]).

use mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavFrame, MavMessage, MavMissionType, MavModeFlag, MavResult, MavState,
    MavType, HEARTBEAT_DATA, LANDING_TARGET_DATA, LOCAL_POSITION_NED_DATA, MISSION_COUNT_DATA,
    MISSION_ITEM_INT_DATA, SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use mavlink::MessageData;

use super::{Firmware, FirmwareConfig, Outbox, Phase, Port};
use crate::host::{default_blob, DEFAULT_SEED};
use crate::link::fence::Map;
use crate::link::frame::{Encoder, Frames};
use crate::link::wire::{self, px4, Param};
use crate::{ActionSet, Agent, Blob};

/// The default blob's bytes (the paper's action set), leaked so a
/// firmware can borrow them for the whole test.
pub(crate) fn bytes() -> &'static [u8] {
    let (_, _, b) = default_blob(ActionSet::Paper, DEFAULT_SEED);
    Box::leak(b.into_boxed_slice())
}

/// A firmware flying the default blob with the default configuration.
pub(crate) fn firmware() -> Firmware<'static> {
    Firmware::new(
        Agent::new(Blob::load(bytes()).unwrap()),
        FirmwareConfig::default(),
    )
}

/// A port as the firmware's own (system 1, component 191), for a service
/// driven on its own.
pub(crate) fn port() -> Port {
    Port::new(Encoder::new(wire::VEHICLE_SYSTEM, wire::FIRMWARE_COMPONENT))
}

/// A PX4 quadrotor's HEARTBEAT from its autopilot, as a datagram.
pub(crate) fn vehicle_heartbeat(custom_mode: u32, armed: bool, state: MavState) -> Outbox {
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

/// The message ids of the frames in `out`, in order.
pub(crate) fn sent_ids(out: &Outbox) -> heapless::Vec<u32, 16> {
    let mut ids = heapless::Vec::new();
    for f in Frames::new(out).flatten() {
        let _ = ids.push(f.message_id);
    }
    ids
}

/// A hand-driven autopilot: frames in, the firmware's answers decoded.
pub(crate) struct Harness {
    pub(crate) fw: Firmware<'static>,
    pub(crate) ap: Encoder,
    pub(crate) camera: Encoder,
    pub(crate) now: u64,
}

impl Harness {
    pub(crate) fn new(cfg: FirmwareConfig) -> Harness {
        Harness {
            fw: Firmware::new(Agent::new(Blob::load(bytes()).unwrap()), cfg),
            ap: Encoder::new(1, 1),
            camera: Encoder::new(1, 100),
            now: 0,
        }
    }

    pub(crate) fn answers(out: &Outbox) -> Vec<MavMessage> {
        Frames::new(out)
            .flatten()
            .filter_map(|f| f.decode().ok())
            .collect()
    }

    pub(crate) fn from<D: MessageData>(&mut self, camera: bool, msg: &D) -> Vec<MavMessage> {
        let mut frame = Outbox::new();
        let enc = if camera {
            &mut self.camera
        } else {
            &mut self.ap
        };
        enc.push(msg, &mut frame).unwrap();
        let mut out = Outbox::new();
        self.fw.on_datagram(self.now, &frame, &mut out);
        Harness::answers(&out)
    }

    pub(crate) fn send<D: MessageData>(&mut self, msg: &D) -> Vec<MavMessage> {
        self.from(false, msg)
    }

    pub(crate) fn poll(&mut self, ms: u64) -> Vec<MavMessage> {
        self.now += ms;
        let mut out = Outbox::new();
        self.fw.poll(self.now, &mut out);
        Harness::answers(&out)
    }

    pub(crate) fn heartbeat(
        &mut self,
        autopilot: MavAutopilot,
        custom_mode: u32,
        armed: bool,
    ) -> Vec<MavMessage> {
        self.heartbeat_in(autopilot, custom_mode, armed, MavState::MAV_STATE_ACTIVE)
    }

    /// A heartbeat with `system_status` `state` (MAV_STATE_CRITICAL: a
    /// failsafe).
    pub(crate) fn heartbeat_in(
        &mut self,
        autopilot: MavAutopilot,
        custom_mode: u32,
        armed: bool,
        state: MavState,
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
            system_status: state,
            mavlink_version: 3,
        })
    }

    /// A PX4 heartbeat, armed, in `main`.`sub` with `system_status` `state`.
    pub(crate) fn px4_mode(&mut self, main: u8, sub: u8, state: MavState) -> Vec<MavMessage> {
        let mode = px4::custom_mode(main, sub);
        self.heartbeat_in(MavAutopilot::MAV_AUTOPILOT_PX4, mode, true, state)
    }

    /// Telemetry every 100 ms of vehicle time from `from_ms` for `ms`: every
    /// answer.
    pub(crate) fn fly_for(&mut self, from_ms: u32, ms: u32) -> Vec<MavMessage> {
        let mut all = Vec::new();
        for t in (from_ms..from_ms + ms).step_by(100) {
            all.extend(self.poll(100));
            all.extend(self.position(t, [50.0, 50.0, 20.0]));
        }
        all
    }

    pub(crate) fn position(&mut self, time_ms: u32, world: [f32; 3]) -> Vec<MavMessage> {
        let ned = wire::ned_from_world(world);
        self.send(&LOCAL_POSITION_NED_DATA {
            time_boot_ms: time_ms,
            x: ned[0],
            y: ned[1],
            z: ned[2],
            ..Default::default()
        })
    }

    pub(crate) fn camera(&mut self, time_ms: u32, rel_world: Option<[f32; 3]>) -> Vec<MavMessage> {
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

    pub(crate) fn ack(&mut self, command: MavCmd) -> Vec<MavMessage> {
        self.send(&mavlink::dialects::common::COMMAND_ACK_DATA {
            command,
            result: MavResult::MAV_RESULT_ACCEPTED,
            ..Default::default()
        })
    }

    pub(crate) fn fence_count(&mut self, count: u16) -> Vec<MavMessage> {
        self.send(&MISSION_COUNT_DATA {
            count,
            target_system: 1,
            target_component: 191,
            mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
            opaque_id: 0,
        })
    }

    #[allow(clippy::too_many_arguments)]
    pub(crate) fn fence_item(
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

    /// A PX4 set up, armed and taken off: streaming before offboard.
    pub(crate) fn px4_streaming(cfg: FirmwareConfig) -> Harness {
        let mut b = Harness::new(cfg);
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

    /// A foreign PX4 (no `TRK_*` parameters) up to tracking, with an
    /// empty fence: the firmware flies the blob's envelope.
    pub(crate) fn px4_tracking(cfg: FirmwareConfig) -> Harness {
        let mut b = Harness::px4_streaming(cfg);
        b.heartbeat(
            MavAutopilot::MAV_AUTOPILOT_PX4,
            px4::custom_mode(px4::MAIN_OFFBOARD, 0),
            true,
        );
        assert_eq!(b.fw.phase(), Phase::Tracking);
        b
    }
}

/// The firmware's private state, as the tests look at it.
impl Harness {
    /// The decision period the firmware uses.
    pub(crate) fn tick_ms(&self) -> u32 {
        self.fw.tick_ms()
    }

    /// The `TRK_*` values the firmware holds, by [`Param::index`].
    pub(crate) fn param_values(&self) -> &[Option<f32>; Param::COUNT] {
        self.fw.params.values()
    }

    /// The map of the last completed fence download.
    pub(crate) fn map(&self) -> Option<&Map> {
        self.fw.fence.map()
    }
}

/// The SET_POSITION_TARGET_LOCAL_NED among `msgs`.
pub(crate) fn setpoints(msgs: &[MavMessage]) -> Vec<SET_POSITION_TARGET_LOCAL_NED_DATA> {
    msgs.iter()
        .filter_map(|m| match m {
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp) => Some(sp.clone()),
            _ => None,
        })
        .collect()
}
