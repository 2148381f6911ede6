//! The set-up sequence: what the vehicle's heartbeats say, whether its
//! parameters are a vehicle the blob can fly, and the commands that arm
//! it, take it off and put it in offboard (PX4) or GUIDED (ArduPilot).
//!
//! A heartbeat becomes a [`VehicleEvent`] and the parameter check a
//! [`VehicleCheck`]; the commands go through the command sender. What
//! follows from each (the next phase) is decided in [`super`] alone.

use mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavModeFlag, MavState, MavType, HEARTBEAT_DATA, HOME_POSITION_DATA,
};
use mavlink::MessageData;

use super::{Firmware, Outbox, Phase};
use crate::format::EnvelopeMismatch;
use crate::link::wire::{ardupilot, px4};

/// The autopilot families the firmware knows how to fly.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Autopilot {
    /// PX4: offboard mode (custom main mode 6), after a setpoint stream.
    Px4,
    /// ArduPilot (ArduCopter): GUIDED mode (custom mode 4), before arming.
    ArduPilot,
}

/// What the vehicle's heartbeats said (the newest one), and whether one
/// came at all. It outlives an autopilot reboot: the heartbeat goes on.
#[derive(Clone, Copy, Debug)]
pub(super) struct Vehicle {
    /// A vehicle heartbeat has come.
    pub(super) known: bool,
    /// Its autopilot family.
    pub(super) autopilot: Option<Autopilot>,
    /// Armed (MAV_MODE_FLAG_SAFETY_ARMED), or the arm command accepted.
    pub(super) armed: bool,
    /// In the mode setpoints fly in: PX4's offboard, ArduPilot's GUIDED.
    pub(super) offboard: bool,
    /// In PX4's AUTO.TAKEOFF or the Hold (AUTO.LOITER) it ends in: where
    /// the firmware's own takeoff leaves the vehicle before offboard.
    pub(super) taking_off: bool,
    /// In PX4's AUTO.TAKEOFF itself: still climbing, so the setpoint
    /// stream's holds are from part of the way up, and offboard waits.
    pub(super) climbing: bool,
    /// In a failsafe: HEARTBEAT.system_status MAV_STATE_CRITICAL or
    /// EMERGENCY ("a non-normal flight mode (failsafe)", as MAVLink
    /// defines them), which is how a failsafe's mode change differs from a
    /// pilot's or a ground station's.
    pub(super) failsafe: bool,
}

impl Vehicle {
    /// No heartbeat yet.
    pub(super) fn new() -> Vehicle {
        Vehicle {
            known: false,
            autopilot: None,
            armed: false,
            offboard: false,
            taking_off: false,
            climbing: false,
            failsafe: false,
        }
    }
}

/// Heartbeats in a row that must show another mode than offboard (with
/// no failsafe) before the firmware yields: one alone may be stale.
const OVERRIDE_HEARTBEATS: u8 = 2;

/// What a vehicle heartbeat means for the flight.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum VehicleEvent {
    /// Its autopilot is neither PX4 nor ArduPilot (MAV_AUTOPILOT value).
    Unsupported {
        /// The MAV_AUTOPILOT value.
        autopilot: u8,
    },
    /// MAV_STATE_POWEROFF: the vehicle is done.
    PoweredOff,
    /// The first heartbeat: a vehicle to set up.
    Appeared,
    /// Disarmed while flying: it landed, the flight is over.
    Landed,
    /// Out of offboard while tracking, in a failsafe: the autopilot took
    /// over because the setpoints stopped; the firmware may take it back.
    OffboardLost,
    /// Out of offboard, or out of the takeoff's hold before offboard, with
    /// no failsafe: a pilot or ground station chose another mode (LAND,
    /// RTL, Hold, a manual mode), and is in command now.
    Overridden,
    /// Armed and in offboard while streaming or yielded: the offboard
    /// request worked, or the pilot handed the vehicle back.
    OffboardEngaged,
}

/// Whether the vehicle the parameters describe can be flown.
#[derive(Clone, Copy, Debug)]
pub(super) enum VehicleCheck {
    /// A vehicle the blob was trained for.
    Trained,
    /// A vehicle, but not one of the blob's envelope: how it differs.
    Untrained(EnvelopeMismatch),
    /// No vehicle at all: the lowest level above the highest.
    Impossible,
}

impl Firmware<'_> {
    /// Reads a HEARTBEAT from the autopilot into [`Vehicle`], and says what
    /// it means in the current phase. Ground stations' and companions'
    /// heartbeats are ignored; after a final phase nothing is read.
    pub(super) fn on_heartbeat(&mut self, h: &HEARTBEAT_DATA) -> Option<VehicleEvent> {
        if matches!(
            h.mavtype,
            MavType::MAV_TYPE_GCS | MavType::MAV_TYPE_ONBOARD_CONTROLLER
        ) {
            self.port.counters.rx.ignored += 1;
            return None;
        }
        if self.phase.is_final() {
            return None;
        }
        let named = match h.autopilot {
            MavAutopilot::MAV_AUTOPILOT_PX4 => Some(Autopilot::Px4),
            MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA => Some(Autopilot::ArduPilot),
            _ => None,
        };
        // The autopilot is the first heartbeat's: one that names another
        // later (forged, or a second system on the link) is counted and
        // ignored, never a reason to stop flying the vehicle it knows.
        if let Some(known) = self.vehicle.autopilot {
            if named != Some(known) {
                self.port.counters.foreign_heartbeats += 1;
                return None;
            }
        }
        let Some(autopilot) = named else {
            return Some(VehicleEvent::Unsupported {
                autopilot: h.autopilot as u8,
            });
        };
        let v = &mut self.vehicle;
        v.autopilot = Some(autopilot);
        v.armed = h
            .base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
        let custom = h
            .base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED);
        v.offboard = custom
            && match autopilot {
                Autopilot::Px4 => px4::main_mode(h.custom_mode) == px4::MAIN_OFFBOARD,
                Autopilot::ArduPilot => h.custom_mode == ardupilot::COPTER_GUIDED,
            };
        v.taking_off = custom
            && autopilot == Autopilot::Px4
            && [px4::SUB_AUTO_TAKEOFF, px4::SUB_AUTO_LOITER]
                .iter()
                .any(|&sub| h.custom_mode == px4::custom_mode(px4::MAIN_AUTO, sub));
        v.climbing = custom
            && autopilot == Autopilot::Px4
            && h.custom_mode == px4::custom_mode(px4::MAIN_AUTO, px4::SUB_AUTO_TAKEOFF);
        v.failsafe = matches!(
            h.system_status,
            MavState::MAV_STATE_CRITICAL | MavState::MAV_STATE_EMERGENCY
        );
        if h.system_status == MavState::MAV_STATE_POWEROFF {
            return Some(VehicleEvent::PoweredOff);
        }
        if !v.known {
            v.known = true;
            return Some(VehicleEvent::Appeared);
        }
        // Streaming to resume after a failsafe, the firmware waits in the
        // failsafe; streaming after its takeoff, in the takeoff and its
        // hold, once a heartbeat has shown them (an older one may still
        // show the mode before the takeoff). Leaving them for another mode
        // than offboard, with no failsafe, is somebody else's choice.
        if self.phase == Phase::Stream && v.taking_off {
            self.takeoff_seen = true;
        }
        let stream_overridden = if self.resuming {
            !v.failsafe
        } else {
            self.takeoff_seen && !v.taking_off && !v.failsafe
        };
        let overridden = match self.phase {
            Phase::Tracking => !v.offboard && !v.failsafe,
            Phase::Stream => !v.offboard && stream_overridden,
            _ => false,
        };
        // A mode change is somebody's choice only when two heartbeats in a
        // row say so: one alone may be an old one, reordered on the link.
        self.override_heartbeats = if overridden {
            self.override_heartbeats.saturating_add(1)
        } else {
            0
        };
        match self.phase {
            Phase::Stream | Phase::Tracking | Phase::Yielded if !v.armed => {
                Some(VehicleEvent::Landed)
            }
            Phase::Tracking if !v.offboard && v.failsafe => Some(VehicleEvent::OffboardLost),
            Phase::Stream | Phase::Yielded if v.offboard => Some(VehicleEvent::OffboardEngaged),
            Phase::Stream | Phase::Tracking if self.override_heartbeats >= OVERRIDE_HEARTBEATS => {
                Some(VehicleEvent::Overridden)
            }
            _ => None,
        }
    }

    /// Checks the vehicle the parameters describe against the blob's
    /// training envelope.
    pub(super) fn check_vehicle(&self) -> VehicleCheck {
        let spec = self.vehicle_spec();
        if spec.h_min_m > spec.h_max_m {
            return VehicleCheck::Impossible;
        }
        match self.agent.blob().metadata().envelope.check_vehicle(&spec) {
            Ok(()) => VehicleCheck::Trained,
            Err(m) => VehicleCheck::Untrained(m),
        }
    }

    /// One tick of the setpoint stream, its hold already sent: once the
    /// stream has lasted `offboard_stream_ms` of vehicle time (PX4 accepts
    /// offboard only after a setpoint stream; ArduPilot, in GUIDED already,
    /// needs none), the takeoff's climb is over (the last heartbeat is not
    /// AUTO.TAKEOFF: the hold it streams is then where the episode starts)
    /// and no command is in flight, asks for offboard. Until the answer,
    /// the next tick is in doubt (see `answer.rs`).
    pub(super) fn stream(&mut self, now_ms: u64, time_ms: u32, out: &mut Outbox) {
        let start = *self.stream_start_ms.get_or_insert(time_ms);
        let streamed = self.vehicle.autopilot == Some(Autopilot::ArduPilot)
            || time_ms.saturating_sub(start) >= self.cfg.offboard_stream_ms;
        if streamed && !self.vehicle.climbing && self.command.idle() {
            self.request_mode(now_ms, out);
            self.mode_doubt_since = Some(now_ms);
        }
    }

    /// MAV_CMD_COMPONENT_ARM_DISARM: arm.
    pub(super) fn send_arm(&mut self, now_ms: u64, out: &mut Outbox) {
        let arm = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let cmd = MavCmd::MAV_CMD_COMPONENT_ARM_DISARM;
        self.command.send(now_ms, cmd, arm, &mut self.port, out);
    }

    /// MAV_CMD_NAV_TAKEOFF to the height the vehicle is at (NaN, the
    /// autopilot's default, without telemetry yet).
    pub(super) fn send_takeoff(&mut self, now_ms: u64, out: &mut Outbox) {
        let alt = self.ticks.telemetry.map_or(f32::NAN, |t| t.uav_m[2]);
        let params = [0.0, 0.0, 0.0, f32::NAN, f32::NAN, f32::NAN, alt];
        let cmd = MavCmd::MAV_CMD_NAV_TAKEOFF;
        self.command.send(now_ms, cmd, params, &mut self.port, out);
    }

    /// MAV_CMD_DO_SET_MODE to the autopilot's offboard: PX4's OFFBOARD main
    /// mode, ArduCopter's GUIDED.
    pub(super) fn request_mode(&mut self, now_ms: u64, out: &mut Outbox) {
        let custom = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32;
        let mode = match self.vehicle.autopilot {
            Some(Autopilot::ArduPilot) => ardupilot::COPTER_GUIDED as f32,
            _ => f32::from(px4::MAIN_OFFBOARD),
        };
        let params = [custom, mode, 0.0, 0.0, 0.0, 0.0, 0.0];
        let cmd = MavCmd::MAV_CMD_DO_SET_MODE;
        self.command.send(now_ms, cmd, params, &mut self.port, out);
    }

    /// MAV_CMD_REQUEST_MESSAGE for HOME_POSITION (#242), which a global
    /// fence is placed through.
    pub(super) fn request_home(&mut self, now_ms: u64, out: &mut Outbox) {
        let id = f32::from(HOME_POSITION_DATA::ID as u16);
        let params = [id, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let cmd = MavCmd::MAV_CMD_REQUEST_MESSAGE;
        self.command.send(now_ms, cmd, params, &mut self.port, out);
    }
}

#[cfg(all(test, feature = "std"))]
mod tests {
    use mavlink::dialects::common::{MavAutopilot, MavCmd, MavMessage, MavState};

    use crate::link::firmware::harness::{firmware, sent_ids, vehicle_heartbeat, Harness};
    use crate::link::firmware::{FirmwareConfig, Outbox, Phase, SetupFailure};
    use crate::link::wire::{ardupilot, px4};

    const ACTIVE: MavState = MavState::MAV_STATE_ACTIVE;
    const CRITICAL: MavState = MavState::MAV_STATE_CRITICAL;

    /// Whether the firmware asked for offboard among `msgs`.
    fn asks_offboard(msgs: &[MavMessage]) -> bool {
        msgs.iter().any(|m| {
            matches!(m, MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_DO_SET_MODE)
        })
    }

    /// A ground station's LAND, RTL or Hold while tracking (no failsafe):
    /// the firmware yields, streams holds and never asks for offboard
    /// again, however long it waits; when somebody puts the vehicle back
    /// in offboard, it tracks again. Before, it asked for offboard
    /// `offboard_stream_ms` later, overriding the pilot.
    #[test]
    fn a_ground_stations_mode_change_is_obeyed_until_offboard_comes_back() {
        for sub in [px4::SUB_AUTO_LAND, px4::SUB_AUTO_RTL, px4::SUB_AUTO_LOITER] {
            let cfg = FirmwareConfig::default();
            let mut b = Harness::px4_tracking(cfg);
            b.px4_mode(px4::MAIN_AUTO, sub, ACTIVE);
            assert_eq!(b.fw.phase(), Phase::Tracking, "one heartbeat may be stale");
            b.px4_mode(px4::MAIN_AUTO, sub, ACTIVE);
            assert_eq!(b.fw.phase(), Phase::Yielded, "sub mode {sub}");
            let answers = b.fly_for(0, 20 * cfg.offboard_stream_ms);
            assert!(
                !asks_offboard(&answers),
                "sub mode {sub}: asked for offboard"
            );
            assert!(!crate::link::firmware::harness::setpoints(&answers).is_empty());
            assert_eq!(b.fw.phase(), Phase::Yielded);
            assert_eq!(b.fw.counters().yielded, 1);
            b.px4_mode(px4::MAIN_OFFBOARD, 0, ACTIVE);
            assert_eq!(b.fw.phase(), Phase::Tracking);
            assert_eq!(b.fw.counters().offboard_engaged, 2);
        }
    }

    /// Stale heartbeats (reordered on the link, and duplicated: two in a
    /// row) from before offboard make the firmware yield for a moment and
    /// answer a tick with a hold; when the next heartbeat shows offboard
    /// again, that tick asked again gets a decision, not the hold once
    /// more. Before, a lockstep session waited for that decision for ever
    /// (the fault proptest's deadlock, found by this stop's CI run).
    #[test]
    fn a_tick_held_while_yielded_is_decided_once_tracking_again() {
        let is_report = |m: &MavMessage| matches!(m, MavMessage::DEBUG_FLOAT_ARRAY(_));
        let mut b = Harness::px4_tracking(FirmwareConfig::default());
        b.px4_mode(px4::MAIN_AUTO, px4::SUB_AUTO_LOITER, ACTIVE);
        b.px4_mode(px4::MAIN_AUTO, px4::SUB_AUTO_LOITER, ACTIVE);
        assert_eq!(b.fw.phase(), Phase::Yielded);
        let held = b.position(1000, [50.0, 50.0, 20.0]);
        assert!(!held.iter().any(is_report), "a hold, no decision: {held:?}");
        b.px4_mode(px4::MAIN_OFFBOARD, 0, ACTIVE);
        assert_eq!(b.fw.phase(), Phase::Tracking);
        let again = b.position(1000, [50.0, 50.0, 20.0]);
        assert!(again.iter().any(is_report), "the tick decided: {again:?}");
    }

    /// The autopilot's failsafe (MAV_STATE_CRITICAL) is the firmware's own
    /// loss: it streams and takes the vehicle back, as before. But a
    /// pilot's mode change during the failsafe (the failsafe ends, the
    /// vehicle is not in offboard) is obeyed.
    #[test]
    fn a_failsafe_is_taken_back_but_a_pilots_choice_during_it_is_not() {
        let cfg = FirmwareConfig::default();
        let mut b = Harness::px4_tracking(cfg);
        b.px4_mode(px4::MAIN_AUTO, px4::SUB_AUTO_LOITER, CRITICAL);
        assert_eq!(b.fw.phase(), Phase::Stream);
        assert!(asks_offboard(&b.fly_for(0, 2 * cfg.offboard_stream_ms)));
        assert_eq!(b.fw.counters().offboard_lost, 1);

        let mut b = Harness::px4_tracking(cfg);
        b.px4_mode(px4::MAIN_AUTO, px4::SUB_AUTO_LOITER, CRITICAL);
        b.px4_mode(px4::MAIN_AUTO, px4::SUB_AUTO_RTL, ACTIVE);
        b.px4_mode(px4::MAIN_AUTO, px4::SUB_AUTO_RTL, ACTIVE);
        assert_eq!(b.fw.phase(), Phase::Yielded);
        assert!(!asks_offboard(&b.fly_for(0, 20 * cfg.offboard_stream_ms)));
    }

    /// Before the first offboard: a heartbeat still showing the mode from
    /// before the takeoff is no override, but leaving the takeoff's hold
    /// for LAND is; and a vehicle that lands while yielded ends the flight
    /// as any landing does.
    #[test]
    fn a_land_after_the_takeoff_is_obeyed_and_landing_ends_the_flight() {
        let cfg = FirmwareConfig::default();
        let mut b = Harness::px4_streaming(cfg);
        // POSCTL (main mode 3), from before the takeoff.
        b.px4_mode(3, 0, ACTIVE);
        assert_eq!(b.fw.phase(), Phase::Stream);
        b.px4_mode(px4::MAIN_AUTO, px4::SUB_AUTO_TAKEOFF, ACTIVE);
        b.px4_mode(px4::MAIN_AUTO, px4::SUB_AUTO_LOITER, ACTIVE);
        assert_eq!(b.fw.phase(), Phase::Stream);
        b.px4_mode(px4::MAIN_AUTO, px4::SUB_AUTO_LAND, ACTIVE);
        b.px4_mode(px4::MAIN_AUTO, px4::SUB_AUTO_LAND, ACTIVE);
        assert_eq!(b.fw.phase(), Phase::Yielded);
        assert!(!asks_offboard(&b.fly_for(0, 20 * cfg.offboard_stream_ms)));
        let land = px4::custom_mode(px4::MAIN_AUTO, px4::SUB_AUTO_LAND);
        b.heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, land, false);
        assert_eq!(b.fw.phase(), Phase::Fence, "the next flight");
        assert_eq!(b.fw.counters().flights, 1);
    }

    /// While the heartbeat shows AUTO.TAKEOFF the climb is not over: the
    /// stream goes on however long, and offboard is asked only once the
    /// vehicle holds at the top (AUTO.LOITER).
    #[test]
    fn offboard_waits_until_the_takeoffs_climb_is_over() {
        let cfg = FirmwareConfig::default();
        let mut b = Harness::px4_streaming(cfg);
        b.px4_mode(px4::MAIN_AUTO, px4::SUB_AUTO_TAKEOFF, ACTIVE);
        assert!(!asks_offboard(&b.fly_for(0, 5 * cfg.offboard_stream_ms)));
        assert_eq!(b.fw.phase(), Phase::Stream);
        b.px4_mode(px4::MAIN_AUTO, px4::SUB_AUTO_LOITER, ACTIVE);
        let from = 5 * cfg.offboard_stream_ms;
        assert!(asks_offboard(&b.fly_for(from, 200)));
    }

    /// A heartbeat naming another autopilot once the vehicle is known (a
    /// forged one, autopilot 0) is counted and changes nothing; before,
    /// it ended the session as a vehicle the firmware must not fly.
    #[test]
    fn a_forged_heartbeat_of_another_autopilot_is_counted_not_obeyed() {
        let mut b = Harness::px4_tracking(FirmwareConfig::default());
        b.heartbeat(MavAutopilot::MAV_AUTOPILOT_GENERIC, 0, true);
        b.heartbeat(MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA, 0, true);
        assert_eq!(b.fw.phase(), Phase::Tracking);
        assert_eq!(b.fw.counters().foreign_heartbeats, 2);
        // The vehicle's own heartbeats still count.
        b.heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, 0, false);
        assert_ne!(b.fw.phase(), Phase::Tracking, "disarmed: the flight ended");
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
    fn an_autopilot_that_is_neither_px4_nor_ardupilot_is_refused() {
        let mut b = Harness::new(FirmwareConfig::default());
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
        let mut b = Harness::new(cfg);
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
}
