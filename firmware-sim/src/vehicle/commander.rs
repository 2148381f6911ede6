//! The command receiver (MAVLink's command protocol): COMMAND_LONG and
//! COMMAND_INT are acked once each with COMMAND_ACK, and what a command
//! asks to be sent after its ack ([`Then`]: a stream's message,
//! AUTOPILOT_VERSION) follows in the same datagram. A command the dialect
//! does not know is still acked MAV_RESULT_UNSUPPORTED, from its raw
//! payload.
//!
//! Every refusal says why in a STATUSTEXT besides its ack. Arming,
//! takeoff, land, return to launch, a reposition (DO_REPOSITION, a "go
//! to") and the modes (DO_SET_MODE with PX4's custom modes, offboard
//! by PX4's rule) change the vehicle's flight state here; the flight itself is [`super::flight`]'s. The receiver has
//! no state of its own: a command is answered at once, and nothing is
//! pending between two.

use runtime::link::mavlink::dialects::common::{
    MavCmd, MavFrame, MavResult, MavSeverity, AUTOPILOT_VERSION_DATA, COMMAND_ACK_DATA,
    COMMAND_INT_DATA, COMMAND_LONG_DATA,
};
use runtime::link::mavlink::MessageData;
use runtime::link::wire::px4;
use runtime::link::RawFrame;

use super::output::Sender;
use super::{Datagram, Mode, Vehicle};
use crate::peers::TelemetryStream;

/// Why DO_SET_MODE refused a mode: the ones this vehicle flies.
const MODES_FLOWN: &str = "Mode refused: flies offboard, hold, land, RTL";

/// A command, from COMMAND_LONG or COMMAND_INT (whose x and y become
/// params 5 and 6 as numbers, z param 7).
#[derive(Clone, Copy, Debug)]
struct Command {
    id: MavCmd,
    params: [f32; 7],
    /// A place, latitude and longitude in degrees × 10⁷: COMMAND_INT's x
    /// and y as they came (params 5 and 6 of COMMAND_LONG, in degrees, are
    /// converted), for the commands that take one.
    place_e7: [i64; 2],
    /// Whether param 7 is an altitude above home (a relative frame) rather
    /// than above mean sea level.
    relative_alt: bool,
}

/// What a command asks to be sent after its ack.
#[derive(Clone, Copy, Debug)]
enum Then {
    Nothing,
    Stream(TelemetryStream),
    AutopilotVersion,
}

impl Vehicle {
    /// COMMAND_LONG: its seven params as they are.
    pub(super) fn on_command_long(
        &mut self,
        peer: usize,
        c: &COMMAND_LONG_DATA,
        frame: &RawFrame<'_>,
        reply: &mut Datagram,
    ) {
        let e7 = |deg: f32| (f64::from(deg) * 1e7).round() as i64;
        let cmd = Command {
            id: c.command,
            params: [
                c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7,
            ],
            place_e7: [e7(c.param5), e7(c.param6)],
            // PX4 reads COMMAND_LONG's DO_REPOSITION altitude as AMSL.
            relative_alt: false,
        };
        self.command(peer, cmd, frame, reply);
    }

    /// COMMAND_INT: x and y become params 5 and 6 as numbers, z param 7.
    #[allow(
        deprecated,
        reason = "MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: superseded, still sent by older clients"
    )]
    pub(super) fn on_command_int(
        &mut self,
        peer: usize,
        c: &COMMAND_INT_DATA,
        frame: &RawFrame<'_>,
        reply: &mut Datagram,
    ) {
        let cmd = Command {
            id: c.command,
            params: [
                c.param1, c.param2, c.param3, c.param4, c.x as f32, c.y as f32, c.z,
            ],
            place_e7: [i64::from(c.x), i64::from(c.y)],
            relative_alt: matches!(
                c.frame,
                MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT
                    | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
            ),
        };
        self.command(peer, cmd, frame, reply);
    }

    /// A COMMAND_LONG or COMMAND_INT the dialect could not decode (an
    /// unknown command id): acked MAV_RESULT_UNSUPPORTED from its raw
    /// payload, when it is for this autopilot.
    pub(super) fn on_raw_command(
        &mut self,
        peer: usize,
        frame: &RawFrame<'_>,
        reply: &mut Datagram,
    ) {
        // COMMAND_LONG and COMMAND_INT: 28 bytes of params, then command
        // (u16), target system, target component.
        let mut p = [0u8; COMMAND_INT_DATA::ENCODED_LEN];
        let n = frame.payload.len().min(p.len());
        p[..n].copy_from_slice(&frame.payload[..n]);
        if !Self::for_me(p[30], p[31]) {
            self.counters.rx.ignored += 1;
            return;
        }
        let command = u16::from_le_bytes([p[28], p[29]]);
        self.ack(
            peer,
            command,
            MavResult::MAV_RESULT_UNSUPPORTED,
            frame,
            reply,
        );
    }

    /// Carries out `cmd`, acks it, then sends what it asked for.
    fn command(&mut self, peer: usize, cmd: Command, frame: &RawFrame<'_>, reply: &mut Datagram) {
        let (result, then) = self.on_command(peer, &cmd);
        self.ack(peer, cmd.id as u16, result, frame, reply);
        match then {
            Then::Nothing => {}
            Then::Stream(s) => self.push_stream(peer, s, reply, true),
            Then::AutopilotVersion => self.reply_to(peer, &self.autopilot_version(), reply),
        }
    }

    /// COMMAND_ACK for `command`, counted by its result.
    fn ack(
        &mut self,
        peer: usize,
        command: u16,
        result: MavResult,
        frame: &RawFrame<'_>,
        reply: &mut Datagram,
    ) {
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
        // Never out of the reply budget: an ack is smaller than its command
        // (no amplification), and a lost DO_SET_MODE ack would leave the
        // firmware unsure whether its flight has begun.
        self.send_frame(peer, Sender::Autopilot, reply, |enc, out| {
            enc.push_raw(
                COMMAND_ACK_DATA::ID,
                COMMAND_ACK_DATA::EXTRA_CRC,
                &payload,
                out,
            )
        });
    }

    /// What `c` does to the vehicle: its result, and what to send after
    /// the ack.
    #[allow(
        deprecated,
        reason = "MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: superseded, still sent by older clients"
    )]
    fn on_command(&mut self, peer: usize, c: &Command) -> (MavResult, Then) {
        let [p1, p2, p3, ..] = c.params;
        let result = match c.id {
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                if p1 == 1.0 {
                    if self.finished {
                        return (
                            self.refused("Arming refused: all episodes done"),
                            Then::Nothing,
                        );
                    }
                    if !self.armed {
                        self.armed = true;
                        self.disarm_at_ms = None;
                        self.state_changed = true;
                    }
                    MavResult::MAV_RESULT_ACCEPTED
                } else if p1 == 0.0 {
                    if self.started || self.airborne {
                        // In the air: PX4 refuses, and a forced disarm would
                        // drop the vehicle out of the episode.
                        return (self.refused("Disarming refused: in the air"), Then::Nothing);
                    }
                    if self.armed {
                        self.armed = false;
                        self.disarm_at_ms = None;
                        self.set_mode(Mode::Hold);
                        self.state_changed = true;
                    }
                    MavResult::MAV_RESULT_ACCEPTED
                } else {
                    self.refused("Arming refused: param1 is 1 (arm) or 0")
                }
            }
            MavCmd::MAV_CMD_NAV_TAKEOFF => self.takeoff(),
            MavCmd::MAV_CMD_DO_REPOSITION => self.reposition(c),
            MavCmd::MAV_CMD_NAV_LAND => self.land(),
            MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH => self.return_to_launch(),
            MavCmd::MAV_CMD_DO_SET_MODE => {
                let custom = (p1 as u32) & 1 == 1;
                let (main, sub) = (p2 as u32, p3 as u32);
                if !custom {
                    self.refused(MODES_FLOWN)
                } else if main == u32::from(px4::MAIN_OFFBOARD) {
                    self.request_offboard(peer)
                } else if main != u32::from(px4::MAIN_AUTO) {
                    self.refused(MODES_FLOWN)
                } else if sub == u32::from(px4::SUB_AUTO_LOITER) {
                    // A pilot's hold, even over the failsafe's.
                    if self.mode != Mode::Hold || self.failsafe {
                        self.set_mode(Mode::Hold);
                        self.state_changed = true;
                    }
                    MavResult::MAV_RESULT_ACCEPTED
                } else if sub == u32::from(px4::SUB_AUTO_LAND) {
                    self.land()
                } else if sub == u32::from(px4::SUB_AUTO_RTL) {
                    self.return_to_launch()
                } else if sub == u32::from(px4::SUB_AUTO_TAKEOFF) {
                    self.takeoff()
                } else {
                    self.refused(MODES_FLOWN)
                }
            }
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => self.set_interval(peer, p1, p2),
            MavCmd::MAV_CMD_REQUEST_MESSAGE => {
                let id = p1 as u32;
                return if id == AUTOPILOT_VERSION_DATA::ID {
                    (MavResult::MAV_RESULT_ACCEPTED, Then::AutopilotVersion)
                } else if let Some(s) = TelemetryStream::of_message(id) {
                    (MavResult::MAV_RESULT_ACCEPTED, Then::Stream(s))
                } else {
                    (MavResult::MAV_RESULT_DENIED, Then::Nothing)
                };
            }
            MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => {
                return if p1 == 1.0 {
                    (MavResult::MAV_RESULT_ACCEPTED, Then::AutopilotVersion)
                } else {
                    (MavResult::MAV_RESULT_ACCEPTED, Then::Nothing)
                };
            }
            _ => MavResult::MAV_RESULT_UNSUPPORTED,
        };
        (result, Then::Nothing)
    }

    /// A refused command: `why` in a STATUSTEXT to every peer, and
    /// MAV_RESULT_DENIED for its ack.
    fn refused(&mut self, why: &str) -> MavResult {
        self.refused_as(MavResult::MAV_RESULT_DENIED, why)
    }

    /// [`Vehicle::refused`] with another `result` for the ack.
    fn refused_as(&mut self, result: MavResult, why: &str) -> MavResult {
        self.statustext = Some((MavSeverity::MAV_SEVERITY_WARNING, why.into()));
        result
    }

    /// MAV_CMD_NAV_TAKEOFF, or AUTO.TAKEOFF: only armed.
    fn takeoff(&mut self) -> MavResult {
        if !self.armed || self.finished {
            return self.refused("Takeoff refused: not armed");
        }
        // From the ground (or part of the way up) PX4's AUTO.TAKEOFF
        // climbs to the world's start level (`ground.rs`), then holds
        // (AUTO.LOITER), flying on to MIS_TAKEOFF_ALT if it names another
        // altitude; in the air it holds and flies there at once. The
        // command's own altitude (param 7) is not read: the firmware sends
        // its local height there, which PX4 would take for AMSL.
        self.lift_off();
        if !self.in_the_world() {
            self.set_mode(Mode::Takeoff);
        } else {
            if self.mode != Mode::Hold {
                self.set_mode(Mode::Hold);
            }
            self.fly_on_to_takeoff_altitude();
        }
        self.state_changed = true;
        MavResult::MAV_RESULT_ACCEPTED
    }

    /// After a takeoff, at the world's start level: MIS_TAKEOFF_ALT, where
    /// it names another altitude, is flown, so an episode begins.
    pub(super) fn fly_on_to_takeoff_altitude(&mut self) {
        let here = self.world.estimate();
        if let Some(alt) = self.cfg.takeoff_alt_m {
            if (f64::from(alt) - here.z).abs() > 0.01 {
                self.hold_at = Some([here.x as f32, here.y as f32, alt]);
                self.start_episode_if_idle();
            }
        }
    }

    /// MAV_CMD_DO_REPOSITION (MAVSDK's `goto_location`): PX4 switches to
    /// Hold and flies there. Only armed and in the air, to a place inside
    /// the fence's arena and the altitude band (a NaN altitude keeps the
    /// one it has); a refusal says why in a STATUSTEXT. With no episode in
    /// flight, one begins: the world steps from here on.
    fn reposition(&mut self, c: &Command) -> MavResult {
        if !self.armed || !self.airborne || self.finished {
            return self.refused("Reposition refused: not flying");
        }
        let in_range = |v: i64| i32::try_from(v).ok();
        let (Some(lat), Some(lon)) = (in_range(c.place_e7[0]), in_range(c.place_e7[1])) else {
            return self.refused("Reposition refused: no such place");
        };
        let [north, east] = self.origin.offset_m(lat, lon);
        let here = self.world.estimate();
        let alt = c.params[6];
        let height = if alt.is_nan() {
            here.z
        } else if c.relative_alt {
            f64::from(alt)
        } else {
            f64::from(alt) - self.cfg.origin.alt_m
        };
        let s = &self.cfg.scenario;
        if !(0.0..=s.side_m).contains(&east) || !(0.0..=s.side_m).contains(&north) {
            return self.refused("Reposition refused: outside the fence");
        }
        if !(s.uav.h_min_m..=s.uav.h_max_m).contains(&height) {
            return self.refused("Reposition refused: outside the altitude band");
        }
        self.set_mode(Mode::Hold);
        self.hold_at = Some([east as f32, north as f32, height as f32]);
        self.state_changed = true;
        self.start_episode_if_idle();
        self.check_answered();
        MavResult::MAV_RESULT_ACCEPTED
    }

    /// MAV_CMD_NAV_LAND, or AUTO.LAND: only armed; on the ground it is
    /// accepted and changes nothing.
    fn land(&mut self) -> MavResult {
        if !self.armed {
            return self.refused("Landing refused: not armed");
        }
        if self.airborne && self.mode != Mode::Land {
            self.set_mode(Mode::Land);
            self.state_changed = true;
            self.check_answered();
        }
        MavResult::MAV_RESULT_ACCEPTED
    }

    /// MAV_CMD_NAV_RETURN_TO_LAUNCH, or AUTO.RTL: only armed and in the air.
    fn return_to_launch(&mut self) -> MavResult {
        if !self.armed || !self.airborne {
            return self.refused("Return refused: not flying");
        }
        if self.mode != Mode::ReturnToLaunch {
            self.set_mode(Mode::ReturnToLaunch);
            self.state_changed = true;
            self.check_answered();
        }
        MavResult::MAV_RESULT_ACCEPTED
    }

    /// PX4's rule: offboard is accepted from a peer whose last setpoint is
    /// at most the offboard-loss timeout old; that peer then flies the
    /// vehicle (the controller) until another one engages offboard.
    fn request_offboard(&mut self, peer: usize) -> MavResult {
        let p = self.peers.get(peer);
        let addr = p.addr;
        let recent = p.setpoint.is_some_and(|sp| {
            self.time_ms.saturating_sub(sp.received_ms) <= self.cfg.offboard_loss_ms
        });
        if !self.armed || self.finished {
            return self.refused_as(
                MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
                "Offboard refused: not armed",
            );
        }
        if !recent {
            let why = "Offboard refused: stream setpoints first";
            return self.refused_as(MavResult::MAV_RESULT_TEMPORARILY_REJECTED, why);
        }
        if self.mode == Mode::Takeoff {
            // The setpoints streamed meanwhile are from part of the way up.
            let why = "Offboard refused: taking off";
            return self.refused_as(MavResult::MAV_RESULT_TEMPORARILY_REJECTED, why);
        }
        if self.mode == Mode::Offboard && self.controller == Some(addr) {
            return MavResult::MAV_RESULT_ACCEPTED;
        }
        self.set_mode(Mode::Offboard);
        self.controller = Some(addr);
        self.lift_off();
        self.state_changed = true;
        self.start_episode_if_idle();
        MavResult::MAV_RESULT_ACCEPTED
    }

    /// An episode begins when the vehicle is first flown somewhere (offboard,
    /// a reposition) in the world: the world steps from the next tick on.
    /// Below the world it begins at the top of the climb (`ground.rs`).
    pub(super) fn start_episode_if_idle(&mut self) {
        if !self.started && self.in_the_world() {
            self.started = true;
            self.skip_step = true;
            self.engaged_mid_tick = !self.answered;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::harness::*;
    use runtime::link::mavlink::dialects::common::{MavMessage, MavType};

    #[test]
    fn offboard_is_accepted_once_a_recent_setpoint_has_arrived() {
        let mut b = Harness::new(false);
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
        assert_eq!(b.v.controller(), Some(addr(FIRMWARE)));
    }

    #[test]
    fn command_int_is_acked_like_command_long() {
        let mut b = Harness::new(false);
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

    /// DO_REPOSITION as MAVSDK's `goto_location` sends it: COMMAND_INT in
    /// the global frame, the place in degrees × 10⁷, the altitude AMSL.
    fn goto(b: &mut Harness, north_m: f64, east_m: f64, height_m: f32) -> MavResult {
        let [x, y] = b.v.origin.place_e7(north_m, east_m);
        let c = COMMAND_INT_DATA {
            param1: -1.0,
            param2: 1.0,
            param3: 0.0,
            param4: f32::NAN,
            x,
            y,
            z: b.v.cfg.origin.alt_m as f32 + height_m,
            command: MavCmd::MAV_CMD_DO_REPOSITION,
            target_system: 1,
            target_component: 1,
            frame: MavFrame::MAV_FRAME_GLOBAL,
            current: 0,
            autocontinue: 0,
        };
        match b.send(GCS, &c).first() {
            Some(MavMessage::COMMAND_ACK(a)) => a.result,
            other => panic!("no ack: {other:?}"),
        }
    }

    #[test]
    fn reposition_flies_to_a_place_in_the_fence_and_refuses_one_outside() {
        let mut b = Harness::new(false);
        b.hello(GCS, MavType::MAV_TYPE_GCS);
        assert_eq!(
            goto(&mut b, 50.0, 50.0, 20.0),
            MavResult::MAV_RESULT_DENIED,
            "not flying"
        );
        b.result(GCS, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM);
        b.take_off(GCS);
        let here = b.here();
        // 10 m south and 6 m west of here, at the height it has.
        let (north, east) = (f64::from(here[0]) - 10.0, f64::from(here[1]) - 6.0);
        assert_eq!(
            goto(&mut b, north, east, -here[2]),
            MavResult::MAV_RESULT_ACCEPTED
        );
        assert_eq!(b.v.mode(), Mode::Hold);
        for _ in 0..12 {
            b.tick();
        }
        let there = b.here();
        assert_eq!([there[0], there[1]], [here[0] - 10.0, here[1] - 6.0]);
        assert_eq!(
            goto(&mut b, -30.0, 20.0, 20.0),
            MavResult::MAV_RESULT_DENIED
        );
        assert_eq!(
            goto(&mut b, 20.0, 20.0, 500.0),
            MavResult::MAV_RESULT_DENIED
        );
        let texts: Vec<String> = b
            .tick()
            .remove(0)
            .1
            .into_iter()
            .filter_map(|m| match m {
                MavMessage::STATUSTEXT(s) => s.text.to_str().ok().map(str::to_owned),
                _ => None,
            })
            .collect();
        assert_eq!(texts, ["Reposition refused: outside the altitude band"]);
    }
}
