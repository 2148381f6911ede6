//! Offboard: the controller's setpoints and its answers to the lockstep ticks.
//!
//! Every peer's SET_POSITION_TARGET_LOCAL_NED is checked (a frame PX4
//! takes: local NED, local offset, body; a position, a velocity, an
//! acceleration, or a position or velocity with the later ones as
//! feed-forward; finite; not older than that sender's last), turned into the local NED
//! frame and kept per peer ([`crate::peers`]); a refused one is counted and
//! said in a STATUSTEXT, once per reason; in offboard only the controller's flies
//! the vehicle, and another peer's is refused and counted. Offboard fails
//! safe to hold when the controller's setpoints stop for longer than
//! COM_OF_LOSS_T.
//!
//! In lockstep a tick is answered by the controller's setpoint stamped with the
//! tick and, once the controller reports its shield counters (DEBUG_FLOAT_ARRAY
//! [`wire::SHIELD_ARRAY_NAME`]), by that tick's report too
//! ([`ShieldReports`]).

use runtime::link::mavlink::dialects::common::{
    MavFrame, MavSeverity, DEBUG_FLOAT_ARRAY_DATA, SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use runtime::link::wire;
use world::policy::ShieldCounters;

use super::{LossAction, Mode, Vehicle};
use crate::peers::ReceivedSetpoint;

/// A setpoint in the local NED frame: its position, velocity and
/// acceleration, each `None` where the type mask ignores it.
type SetpointNed = (Option<[f32; 3]>, Option<[f32; 3]>, Option<[f32; 3]>);

/// Where offboard flies this tick, local NED: a position, with the
/// velocity and acceleration feed-forward the vehicle flies it with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Goal {
    /// Where to be, metres.
    pub(super) ned: [f32; 3],
    /// Velocity feed-forward, m/s.
    pub(super) vel: [f32; 3],
    /// Acceleration feed-forward, m/s².
    pub(super) acc: [f32; 3],
}

/// SET_POSITION_TARGET_LOCAL_NED's FORCE_SET bit: the acceleration is a
/// force, which no PX4 multicopter flies.
const FORCE_SET: u16 = 1 << 9;

/// The vehicle's heading, radians from north: it flies without turning.
pub(super) const HEADING_RAD: f32 = 0.0;

/// `v` (forward, right, down) in the local NED frame of a vehicle heading
/// `yaw` radians from north.
fn rotate_by_heading(v: [f32; 3], yaw: f32) -> [f32; 3] {
    let (s, c) = yaw.sin_cos();
    [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]]
}

/// Answers without a report to the tick that engaged offboard after which a
/// controller that never said it reports is taken for one that sends none,
/// and the answer for a hold. Corruption can take an answer's report and
/// leave its setpoint; the decision is mistaken for a hold only if that
/// happens to every one of these answers, and to the stream's
/// announcements before them (a link cut that swallows the stream). With
/// two answers (the rule before stop 44) the fault proptest still failed so
/// now and then; each answer more makes it rarer by the same factor. A
/// controller that sends no reports pays the retransmissions once a
/// flight.
pub(super) const SILENT_ANSWERS: u32 = 4;

/// The controller's shield reports this episode; a new episode rebuilds them.
#[derive(Debug)]
pub(super) struct ShieldReports {
    /// The firmware's latest shield counters, which go into the episode's
    /// metrics.
    pub(super) reported: ShieldCounters,
    /// The tick stamp of the latest report: an older one is stale.
    stamp: Option<u32>,
    /// Whether the controller reports its shield counts this episode: then a
    /// lockstep tick is answered only with its report too.
    reporting: bool,
}

impl ShieldReports {
    /// No reports yet.
    pub(super) fn new() -> ShieldReports {
        ShieldReports {
            reported: ShieldCounters::default(),
            stamp: None,
            reporting: false,
        }
    }

    /// Whether the latest report is stamped `tick`.
    pub(super) fn stamped(&self, tick: Option<u32>) -> bool {
        self.stamp == tick
    }

    /// Whether a report stamped `time_ms` is older than the latest one (a
    /// late or reordered datagram).
    fn stale(&self, time_ms: u32) -> bool {
        self.stamp.is_some_and(|t| time_ms < t)
    }

    /// Takes a report stamped `time_ms`: from now on (this episode) the
    /// controller's ticks in offboard wait for their reports. A report
    /// before the episode (the firmware's, stamped 0, with its stream) only
    /// says so.
    fn take(&mut self, time_ms: u32, counters: ShieldCounters) {
        self.stamp = Some(time_ms);
        self.reporting = true;
        self.reported = counters;
    }
}

impl Vehicle {
    /// PX4's offboard loss: in offboard, a controller whose last setpoint is
    /// older than COM_OF_LOSS_T (or who has none) loses the vehicle, which
    /// holds.
    pub(super) fn fail_safe_if_setpoints_stopped(&mut self) {
        if self.mode == Mode::Offboard {
            let age = self
                .controller_setpoint()
                .map_or(u32::MAX, |sp| self.time_ms.saturating_sub(sp.received_ms));
            if age > self.cfg.offboard_loss_ms {
                // COM_OBL_RC_ACT's action; a return or a landing needs the
                // vehicle in the air, which in offboard it is.
                let (mode, text) = match self.cfg.offboard_loss_action {
                    LossAction::Hold => (Mode::Hold, "Failsafe: offboard setpoints lost, holding"),
                    LossAction::Land => (Mode::Land, "Failsafe: offboard setpoints lost, landing"),
                    LossAction::ReturnToLaunch => {
                        (Mode::ReturnToLaunch, "Failsafe: offboard lost, returning")
                    }
                };
                self.set_mode(mode);
                self.failsafe = true;
                self.state_changed = true;
                self.counters.failsafe_events += 1;
                self.statustext = Some((MavSeverity::MAV_SEVERITY_WARNING, text.into()));
            }
        }
    }

    /// The controller's newest accepted setpoint.
    pub(super) fn controller_setpoint(&self) -> Option<ReceivedSetpoint> {
        let i = self.peers.find(self.controller?)?;
        self.peers.get(i).setpoint
    }

    /// SET_POSITION_TARGET_LOCAL_NED from `peer`: kept as its newest
    /// setpoint when it is valid and in order, and, from the controller, the
    /// answer to the lockstep tick it is stamped with.
    pub(super) fn on_setpoint(
        &mut self,
        peer: usize,
        sp: &SET_POSITION_TARGET_LOCAL_NED_DATA,
        sequence: u8,
    ) {
        let (ned, vel_ned, acc_ned) = match self.setpoint_in_ned(sp) {
            Ok(target) => target,
            Err(why) => {
                self.counters.setpoints_rejected += 1;
                self.refuse_setpoint(why);
                return;
            }
        };
        let p = self.peers.get(peer);
        let addr = p.addr;
        if p.setpoint
            .is_some_and(|last| sp.time_boot_ms < last.time_ms)
        {
            // Older than this sender's last: a late or reordered frame.
            self.counters.setpoints_rejected += 1;
            return;
        }
        let controller = self.controller.is_none_or(|a| a == addr);
        if self.mode == Mode::Offboard && !controller {
            // Another peer flies the vehicle.
            self.counters.setpoints_foreign += 1;
            return;
        }
        self.counters.setpoints += 1;
        self.peers.get_mut(peer).setpoint = Some(ReceivedSetpoint {
            time_ms: sp.time_boot_ms,
            ned,
            vel_ned,
            acc_ned,
            received_ms: self.time_ms,
        });
        if controller {
            self.answer_ms = Some(sp.time_boot_ms);
            if sp.time_boot_ms == self.time_ms && self.last_answer_seq != Some(sequence) {
                self.tick_answers = self.tick_answers.saturating_add(1);
                self.last_answer_seq = Some(sequence);
            }
            self.check_answered();
        }
    }

    /// `sp` in the local NED frame, as PX4 reads SET_POSITION_TARGET_LOCAL_NED:
    /// the position (absolute in MAV_FRAME_LOCAL_NED, an offset from where
    /// the vehicle is in LOCAL_OFFSET_NED, BODY_NED and BODY_OFFSET_NED,
    /// the body frames turned by the heading), the velocity and the
    /// acceleration, each given by clearing its three bits of the type mask
    /// (`None` with all three set), in the body frames turned too. At least
    /// one of them, as PX4 asks; an acceleration as a force (FORCE_SET) is
    /// refused, as PX4's multicopter refuses it.
    #[allow(
        deprecated,
        reason = "MAV_FRAME_BODY_NED and BODY_OFFSET_NED: superseded by BODY_FRD, still what PX4 takes and MAVProxy sends"
    )]
    fn setpoint_in_ned(
        &self,
        sp: &SET_POSITION_TARGET_LOCAL_NED_DATA,
    ) -> Result<SetpointNed, &'static str> {
        let mask = sp.type_mask.bits();
        let (position, velocity, acceleration) =
            (mask & 0b111, (mask >> 3) & 0b111, (mask >> 6) & 0b111);
        if position != 0 && position != 0b111 {
            return Err("Setpoint refused: x, y and z together, or none");
        }
        if velocity != 0 && velocity != 0b111 {
            return Err("Setpoint refused: vx, vy, vz together, or none");
        }
        if acceleration != 0 && acceleration != 0b111 {
            return Err("Setpoint refused: afx, afy, afz together, or none");
        }
        if position != 0 && velocity != 0 && acceleration != 0 {
            return Err("Setpoint refused: nothing to fly");
        }
        if acceleration == 0 && mask & FORCE_SET != 0 {
            return Err("Setpoint refused: a force, not an acceleration");
        }
        let finite = |v: [f32; 3]| v.iter().all(|c| c.is_finite());
        let (p, v, a) = (
            [sp.x, sp.y, sp.z],
            [sp.vx, sp.vy, sp.vz],
            [sp.afx, sp.afy, sp.afz],
        );
        if (position == 0 && !finite(p))
            || (velocity == 0 && !finite(v))
            || (acceleration == 0 && !finite(a))
        {
            return Err("Setpoint refused: a value is not finite");
        }
        // The vehicle flies without turning: its heading is north (yaw 0,
        // as ATTITUDE says), so the body frames' axes are the local ones.
        let (offset, body) = match sp.coordinate_frame {
            MavFrame::MAV_FRAME_LOCAL_NED => (false, false),
            MavFrame::MAV_FRAME_LOCAL_OFFSET_NED => (true, false),
            MavFrame::MAV_FRAME_BODY_NED
            | MavFrame::MAV_FRAME_BODY_OFFSET_NED
            | MavFrame::MAV_FRAME_BODY_FRD => (true, true),
            _ => return Err("Setpoint refused: frame not supported"),
        };
        let turn = |v: [f32; 3]| {
            if body {
                rotate_by_heading(v, HEADING_RAD)
            } else {
                v
            }
        };
        let here = self.position_ned();
        let ned = (position == 0).then(|| {
            let p = turn(p);
            match offset {
                true => [here[0] + p[0], here[1] + p[1], here[2] + p[2]],
                false => p,
            }
        });
        let vel = (velocity == 0).then(|| turn(v));
        let acc = (acceleration == 0).then(|| turn(a));
        Ok((ned, vel, acc))
    }

    /// A refused setpoint: STATUSTEXT says why to every peer (each reason
    /// within STATUSTEXT's 50 characters), once for each new reason (a client streaming refused setpoints at 50 Hz is told
    /// once, not 50 times a second).
    fn refuse_setpoint(&mut self, why: &'static str) {
        if self.setpoint_refusal != Some(why) {
            self.setpoint_refusal = Some(why);
            self.statustext = Some((MavSeverity::MAV_SEVERITY_WARNING, why.into()));
        }
    }

    /// Where offboard flies this tick, local NED ([`Goal`]): the
    /// controller's position with its feed-forward; for a velocity setpoint
    /// a goal that moves at that velocity from where the vehicle was when it
    /// began (what PX4's velocity control amounts to: the vehicle follows
    /// the integrated velocity); for an acceleration setpoint a velocity
    /// that grows by it each tick from the vehicle's own when it began,
    /// held within the multicopter's speed limits, and a goal that moves at
    /// that velocity, with the acceleration as feed-forward (what PX4's
    /// acceleration control amounts to: the vehicle's acceleration follows
    /// the setpoint until a speed limit). `None` without a setpoint.
    pub(super) fn offboard_goal(&mut self) -> Option<Goal> {
        let sp = self.controller_setpoint()?;
        let zero = [0.0; 3];
        if let Some(ned) = sp.ned {
            self.velocity_goal = None;
            self.accel_velocity = None;
            return Some(Goal {
                ned,
                vel: sp.vel_ned.unwrap_or(zero),
                acc: sp.acc_ned.unwrap_or(zero),
            });
        }
        let dt = self.cfg.tick_ms as f32 / 1000.0;
        let (vel, acc) = match (sp.vel_ned, sp.acc_ned) {
            (Some(vel), acc) => {
                self.accel_velocity = None;
                (vel, acc.unwrap_or(zero))
            }
            (None, acc) => {
                let acc = acc.unwrap_or(zero);
                let was = self.accel_velocity.unwrap_or(self.velocity_ned);
                let vel = self.within_speed_limits([0, 1, 2].map(|i| was[i] + acc[i] * dt));
                self.accel_velocity = Some(vel);
                // What the limits leave of the acceleration.
                (vel, [0, 1, 2].map(|i| (vel[i] - was[i]) / dt.max(1e-3)))
            }
        };
        let from = self.velocity_goal.unwrap_or_else(|| self.position_ned());
        let ned = [0, 1, 2].map(|i| from[i] + vel[i] * dt);
        self.velocity_goal = Some(ned);
        Some(Goal { ned, vel, acc })
    }

    /// `vel` (NED, m/s) within the multicopter's speed limits (the
    /// scenario's, else the default multicopter's): horizontal, climb and
    /// descent.
    fn within_speed_limits(&self, vel: [f32; 3]) -> [f32; 3] {
        let spec = self.multicopter_spec();
        let xy = vel[0].hypot(vel[1]);
        let most = spec.xy_vel_max_m_s as f32;
        let scale = if xy > most { most / xy } else { 1.0 };
        let z = vel[2].clamp(
            -(spec.z_vel_max_up_m_s as f32),
            spec.z_vel_max_dn_m_s as f32,
        );
        [vel[0] * scale, vel[1] * scale, z]
    }

    /// A lockstep tick is answered by the controller's setpoint stamped with it
    /// and, when the controller reports its shield counts, by that tick's
    /// reports: a report lost to corruption is sent again with the
    /// answer, so the episode's counts are the tick's, never a tick late.
    /// Out of offboard (a ground station's land, return or hold) the tick
    /// is the vehicle's own, and the controller's answer, a hold with no
    /// report, is enough: waiting for a report there deadlocked lockstep.
    ///
    /// The tick that engaged offboard while it waited cannot tell a
    /// decision whose report was lost from a hold (corruption takes one
    /// frame of a datagram, not always both), and a first decision taken
    /// for a hold would leave the firmware one decision ahead of the world.
    /// So it waits for the report: always from a controller that has said it
    /// reports (the firmware sends a report stamped 0 with each setpoint of
    /// its stream before offboard), else until the [`SILENT_ANSWERS`]-th
    /// answer without one (each a new frame, not a duplicated datagram),
    /// which is a controller
    /// that sends none, flown as a hold. The firmware sends a decided tick's
    /// report again with each answer, and decides a tick it answered with a
    /// hold once it tracks, so the wait ends.
    pub(super) fn check_answered(&mut self) {
        let now = Some(self.time_ms);
        let flown_by_controller = self.mode == Mode::Offboard;
        let report_due =
            self.shield.reporting || (self.engaged_mid_tick && self.tick_answers < SILENT_ANSWERS);
        self.answered = self.answer_ms == now
            && (!flown_by_controller || !report_due || self.shield.stamped(now));
    }

    /// The firmware's shield report (DEBUG_FLOAT_ARRAY
    /// [`wire::SHIELD_ARRAY_NAME`], stamped with the tick it was decided
    /// on): taken from the controller only, never from a report older than the
    /// last (a late or reordered datagram), and refused if a count is not
    /// one (negative, fractional, non-finite).
    pub(super) fn on_shield_report(&mut self, peer: usize, a: &DEBUG_FLOAT_ARRAY_DATA) {
        let time_ms = (a.time_usec / 1000).min(u64::from(u32::MAX)) as u32;
        let addr = self.peers.get(peer).addr;
        if a.array_id != 0
            || self.controller.is_some_and(|p| p != addr)
            || self.shield.stale(time_ms)
        {
            self.counters.rx.ignored += 1;
            return;
        }
        let mut counts = [0u32; ShieldCounters::LEN];
        for (c, &v) in counts.iter_mut().zip(&a.data) {
            if !(v >= 0.0 && v <= wire::SHIELD_COUNT_MAX as f32 && v.fract() == 0.0) {
                self.counters.rx.ignored += 1;
                return;
            }
            *c = v as u32;
        }
        let counters = ShieldCounters::from_array(counts);
        self.shield.take(time_ms, counters);
        self.check_answered();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::harness::*;
    use runtime::link::mavlink::dialects::common::{MavCmd, MavResult, MavState, MavType};

    /// The firmware's report for tick `t`: every counter `value`.
    fn shield_report(t: u32, value: u32) -> DEBUG_FLOAT_ARRAY_DATA {
        let mut data = [0.0; 58];
        data[..ShieldCounters::LEN].fill(value as f32);
        DEBUG_FLOAT_ARRAY_DATA {
            time_usec: u64::from(t) * 1000,
            name: wire::SHIELD_ARRAY_NAME.into(),
            array_id: 0,
            data,
        }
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
        // The controller's stamps are its own: the far-future one did not block them.
        let here = b.here();
        b.setpoint(FIRMWARE, t, [here[0] + 10.0, here[1], here[2]]);
        assert!(b.v.answered());
        b.tick();
        assert_eq!(
            b.here()[0],
            here[0] + 2.0,
            "one 2 m move north, toward the controller's setpoint"
        );
    }

    #[test]
    fn a_lockstep_tick_waits_for_its_shield_report_and_stale_reports_are_ignored() {
        let mut b = flying(true);
        b.tick();
        let (t, here) = (b.v.time_ms(), b.here());
        b.send(FIRMWARE, &shield_report(t, 3));
        b.setpoint(FIRMWARE, t, here);
        assert!(b.v.answered());
        b.tick();
        let t = b.v.time_ms();
        // The answer arrives, its report does not (corrupted).
        b.setpoint(FIRMWARE, t, here);
        assert!(!b.v.answered(), "the tick waits for its TRK_SHIELD");
        b.send(FIRMWARE, &shield_report(t, 4));
        assert!(b.v.answered());
        // A late copy of the previous tick's, another peer's, and one whose
        // count is not a count change nothing.
        b.send(FIRMWARE, &shield_report(t - 100, 3));
        b.send(GCS, &shield_report(t, 99));
        let mut broken = shield_report(t, 5);
        broken.data[2] = 0.5;
        b.send(FIRMWARE, &broken);
        assert_eq!(b.v.shield.reported.interventions, 4);
        assert_eq!(b.v.shield.reported.forced, 4);
    }

    /// The offboard-loss failsafe says so in HEARTBEAT (MAV_STATE_CRITICAL),
    /// so the firmware can tell it from a pilot's choice, until somebody
    /// changes the mode: a ground station's LAND is nobody's failsafe.
    #[test]
    fn the_failsafe_is_critical_until_somebody_changes_the_mode() {
        let mut b = flying(false);
        b.hello(GCS, MavType::MAV_TYPE_GCS);
        assert_eq!(b.v.heartbeat().system_status, MavState::MAV_STATE_ACTIVE);
        while b.v.counters().failsafe_events == 0 {
            b.tick();
        }
        assert_eq!(b.v.mode(), Mode::Hold);
        assert_eq!(b.v.heartbeat().system_status, MavState::MAV_STATE_CRITICAL);
        // The pilot's own Hold over the failsafe's is the pilot's.
        let hold = [1.0, 4.0, 3.0, 0.0, 0.0, 0.0, 0.0];
        b.result(GCS, MavCmd::MAV_CMD_DO_SET_MODE, hold);
        assert_eq!(b.v.heartbeat().system_status, MavState::MAV_STATE_ACTIVE);
        let mut b = flying(false);
        while b.v.counters().failsafe_events == 0 {
            b.tick();
        }
        b.result(GCS, MavCmd::MAV_CMD_NAV_LAND, [0.0; 7]);
        assert_eq!(b.v.mode(), Mode::Land);
        assert_eq!(b.v.heartbeat().system_status, MavState::MAV_STATE_ACTIVE);
    }

    /// A ground station's land in lockstep: the firmware, out of offboard,
    /// answers the tick with a hold and no shield report, and that is the
    /// tick's answer (a NAV_LAND deadlocked the session before).
    #[test]
    fn out_of_offboard_a_lockstep_tick_needs_no_shield_report() {
        let mut b = flying(true);
        b.hello(GCS, MavType::MAV_TYPE_GCS);
        b.tick();
        let (t, here) = (b.v.time_ms(), b.here());
        b.send(FIRMWARE, &shield_report(t, 1));
        b.setpoint(FIRMWARE, t, here);
        assert!(b.v.answered());
        b.tick();
        let t = b.v.time_ms();
        assert_eq!(
            b.result(GCS, MavCmd::MAV_CMD_NAV_LAND, [0.0; 7]),
            MavResult::MAV_RESULT_ACCEPTED
        );
        b.setpoint(FIRMWARE, t, here);
        assert!(
            b.v.answered(),
            "a hold answers a tick the vehicle flies itself"
        );
    }

    /// Offboard engaged while a tick waits for its answer (a retried
    /// request): an answer with the controller's shield reports is the controller's
    /// first decision, and the world flies it, even when the report comes
    /// only with a later answer; a hold (no reports, [`SILENT_ANSWERS`]
    /// times) is not flown,
    /// and the first decision is the next tick's, as when offboard comes
    /// with the tick's answer.
    #[test]
    fn offboard_engaged_mid_tick_flies_a_decision_and_skips_a_hold() {
        for decided in [true, false] {
            let mut b = Harness::new(true);
            b.hello(FIRMWARE, MavType::MAV_TYPE_ONBOARD_CONTROLLER);
            b.result(FIRMWARE, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM);
            b.take_off(FIRMWARE);
            let here = b.here();
            b.setpoint(FIRMWARE, b.v.time_ms(), here);
            b.tick();
            let t = b.v.time_ms();
            assert!(!b.v.answered());
            assert_eq!(
                b.result(FIRMWARE, MavCmd::MAV_CMD_DO_SET_MODE, OFFBOARD),
                MavResult::MAV_RESULT_ACCEPTED
            );
            // The first answer alone, its report (if any) not yet come:
            // a decision whose report was lost, or a hold; it waits.
            b.setpoint(FIRMWARE, t, here);
            assert!(!b.v.answered(), "decided: {decided}");
            // The answer again (lockstep asked again): a decision's with
            // the report it always carries, a hold's without, until the
            // vehicle takes the controller for one that sends none.
            if decided {
                b.send(FIRMWARE, &shield_report(t, 1));
            } else {
                for _ in 2..SILENT_ANSWERS {
                    b.setpoint(FIRMWARE, t, here);
                    assert!(!b.v.answered(), "still waiting for a report");
                }
            }
            b.setpoint(FIRMWARE, t, here);
            assert!(b.v.answered());
            b.tick();
            assert_eq!(b.v.world().tick(), u32::from(decided), "decided: {decided}");
        }
    }

    /// A controller that said it reports (a report stamped 0 with its
    /// stream, as the firmware sends): when offboard engages while a tick
    /// waits, answers without the tick's report leave it waiting however
    /// many; the answer with the report is the first decision, flown.
    #[test]
    fn an_announced_reporters_first_decision_waits_for_its_report() {
        let mut b = Harness::new(true);
        b.hello(FIRMWARE, MavType::MAV_TYPE_ONBOARD_CONTROLLER);
        b.result(FIRMWARE, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM);
        b.take_off(FIRMWARE);
        let (here, t0) = (b.here(), b.v.time_ms());
        b.send(FIRMWARE, &shield_report(t0, 0));
        b.setpoint(FIRMWARE, t0, here);
        b.tick();
        let t = b.v.time_ms();
        assert_eq!(
            b.result(FIRMWARE, MavCmd::MAV_CMD_DO_SET_MODE, OFFBOARD),
            MavResult::MAV_RESULT_ACCEPTED
        );
        for _ in 0..3 {
            b.setpoint(FIRMWARE, t, here);
            assert!(!b.v.answered(), "no report for the tick yet");
        }
        b.send(FIRMWARE, &shield_report(t, 1));
        b.setpoint(FIRMWARE, t, here);
        assert!(b.v.answered());
        b.tick();
        assert_eq!(b.v.world().tick(), 1, "the first decision is flown");
    }

    /// A setpoint in `frame` with `mask`, position `p` and velocity `v`.
    #[allow(
        deprecated,
        reason = "MAV_FRAME_BODY_NED: what PX4 takes and MAVProxy sends"
    )]
    fn sent(
        t: u32,
        frame: MavFrame,
        mask: u16,
        p: [f32; 3],
        v: [f32; 3],
    ) -> SET_POSITION_TARGET_LOCAL_NED_DATA {
        use runtime::link::mavlink::dialects::common::PositionTargetTypemask;
        SET_POSITION_TARGET_LOCAL_NED_DATA {
            time_boot_ms: t,
            x: p[0],
            y: p[1],
            z: p[2],
            vx: v[0],
            vy: v[1],
            vz: v[2],
            coordinate_frame: frame,
            type_mask: PositionTargetTypemask::from_bits_truncate(mask),
            target_system: 1,
            target_component: 1,
            ..SET_POSITION_TARGET_LOCAL_NED_DATA::default()
        }
    }

    /// Velocity only: x, y, z, accelerations and yaw ignored (MAVSDK's
    /// `set_velocity_ned`).
    const VELOCITY_ONLY: u16 = 0b0000_1101_1100_0111;

    /// The STATUSTEXTs of a tick's telemetry to the first peer.
    fn texts(out: &[(std::net::SocketAddr, Vec<MavMessage>)]) -> Vec<String> {
        out[0]
            .1
            .iter()
            .filter_map(|m| match m {
                MavMessage::STATUSTEXT(s) => s.text.to_str().ok().map(str::to_owned),
                _ => None,
            })
            .collect()
    }

    use runtime::link::mavlink::dialects::common::MavMessage;

    #[test]
    #[allow(
        deprecated,
        reason = "MAV_FRAME_BODY_NED: what PX4 takes and MAVProxy sends"
    )]
    fn a_velocity_setpoint_flies_the_velocity_and_a_body_offset_is_from_here() {
        let mut b = flying(false);
        let start = b.here();
        // 10 m/s south for a second (10 ticks of 100 ms): the vehicle
        // follows a goal moving at that speed, in 2 m hops.
        for _ in 0..10 {
            let t = b.v.time_ms();
            b.send(
                FIRMWARE,
                &sent(
                    t,
                    MavFrame::MAV_FRAME_LOCAL_NED,
                    VELOCITY_ONLY,
                    [0.0; 3],
                    [-10.0, 0.0, 0.0],
                ),
            );
            b.tick();
        }
        let moved = start[0] - b.here()[0];
        assert!((8.0..=10.0).contains(&moved), "moved {moved} m south");
        assert_eq!(b.here()[1], start[1]);
        assert_eq!(b.v.counters().failsafe_events, 0);
        // 4 m forward in the body frame: heading north, 4 m north of here.
        let here = b.here();
        let t = b.v.time_ms();
        let position_only = wire::POSITION_ONLY_TYPE_MASK;
        b.send(
            FIRMWARE,
            &sent(
                t,
                MavFrame::MAV_FRAME_BODY_NED,
                position_only,
                [4.0, 0.0, 0.0],
                [0.0; 3],
            ),
        );
        for _ in 0..4 {
            b.tick();
        }
        assert_eq!(b.here()[0], here[0] + 4.0);
    }

    /// Acceleration only: position, velocity and yaw ignored (MAVSDK's
    /// `set_acceleration_ned`).
    const ACCELERATION_ONLY: u16 = 0b0000_1100_0011_1111;

    /// An acceleration setpoint under the multicopter: the vehicle's speed
    /// grows at the asked rate (within the jerk limit's lag) until the
    /// speed limit, and holds there; a position with velocity and
    /// acceleration feed-forward (MAVSDK's
    /// `set_position_velocity_acceleration_ned`) is flown to its place.
    #[test]
    fn an_acceleration_setpoint_is_flown_to_the_speed_limit() {
        let mut scenario = world::Scenario::load("paper-n3").unwrap();
        scenario.dynamics = world::dynamics::Dynamics::preset("multicopter", 100).unwrap();
        let limit = scenario.dynamics.multicopter().unwrap().xy_vel_max_m_s as f32;
        let mut b = Harness::flying_as(scenario, false);
        b.hello(FIRMWARE, MavType::MAV_TYPE_ONBOARD_CONTROLLER);
        b.result(FIRMWARE, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM);
        b.take_off(FIRMWARE);
        let home = b.here();
        b.setpoint(FIRMWARE, b.v.time_ms(), home);
        b.result(FIRMWARE, MavCmd::MAV_CMD_DO_SET_MODE, OFFBOARD);
        b.tick();
        let accelerate = |b: &mut Harness, a: [f32; 3]| {
            let mut sp = sent(
                b.v.time_ms(),
                MavFrame::MAV_FRAME_LOCAL_NED,
                ACCELERATION_ONLY,
                [0.0; 3],
                [0.0; 3],
            );
            (sp.afx, sp.afy, sp.afz) = (a[0], a[1], a[2]);
            b.send(FIRMWARE, &sp);
            b.tick();
        };
        // 1 m/s² north for 3 s (30 ticks of 100 ms).
        for _ in 0..30 {
            accelerate(&mut b, [1.0, 0.0, 0.0]);
        }
        let v = b.v.local_position();
        assert!((2.4..=3.1).contains(&v.vx), "{v:?} after 3 s at 1 m/s²");
        assert!(v.vy.abs() < 0.05 && v.vz.abs() < 0.05, "{v:?}");
        // On, to the limit and no faster.
        let mut fastest = 0.0f32;
        for _ in 0..200 {
            accelerate(&mut b, [3.0, 0.0, 0.0]);
            let v = b.v.local_position();
            fastest = fastest.max(v.vx.hypot(v.vy));
            assert!(v.vx.hypot(v.vy) <= limit * (1.0 + 1e-6), "{v:?}");
            if b.v.world().done() {
                break;
            }
        }
        assert!(fastest > 0.9 * limit, "{fastest} m/s, the limit {limit}");
        assert_eq!(b.v.counters().setpoints_rejected, 0);
    }

    /// A position with velocity and acceleration feed-forward is kept with
    /// both, and flown to its place.
    #[test]
    fn a_position_with_acceleration_feed_forward_is_flown_there() {
        let mut b = flying(false);
        let here = b.here();
        let mut sp = sent(
            b.v.time_ms(),
            MavFrame::MAV_FRAME_LOCAL_NED,
            0b0000_1100_0000_0000,
            [here[0] + 6.0, here[1], here[2]],
            [1.0, 0.0, 0.0],
        );
        sp.afx = 0.5;
        b.send(FIRMWARE, &sp);
        let kept = b.v.controller_setpoint().expect("kept");
        assert_eq!(
            (kept.vel_ned, kept.acc_ned),
            (Some([1.0, 0.0, 0.0]), Some([0.5, 0.0, 0.0]))
        );
        for _ in 0..6 {
            b.tick();
        }
        assert_eq!(b.here()[0], here[0] + 6.0);
    }

    #[test]
    fn a_refused_setpoint_is_said_once_per_reason() {
        let mut b = flying(false);
        b.hello(GCS, MavType::MAV_TYPE_GCS);
        let t = b.v.time_ms();
        let rejected = b.v.counters().setpoints_rejected;
        // x and z without y; then the same again; then an unknown frame.
        b.send(
            GCS,
            &sent(
                t,
                MavFrame::MAV_FRAME_LOCAL_NED,
                0b0000_1111_1111_1010,
                [1.0; 3],
                [0.0; 3],
            ),
        );
        assert_eq!(
            texts(&b.tick()),
            ["Setpoint refused: x, y and z together, or none"]
        );
        b.send(
            GCS,
            &sent(
                t + 1,
                MavFrame::MAV_FRAME_LOCAL_NED,
                0b0000_1111_1111_1010,
                [1.0; 3],
                [0.0; 3],
            ),
        );
        assert!(texts(&b.tick()).is_empty(), "said once");
        b.send(
            GCS,
            &sent(
                t + 2,
                MavFrame::MAV_FRAME_GLOBAL,
                wire::POSITION_ONLY_TYPE_MASK,
                [1.0; 3],
                [0.0; 3],
            ),
        );
        assert_eq!(texts(&b.tick()), ["Setpoint refused: frame not supported"]);
        // Everything ignored: nothing to fly.
        b.send(
            GCS,
            &sent(
                t + 3,
                MavFrame::MAV_FRAME_LOCAL_NED,
                0b0000_1101_1111_1111,
                [0.0; 3],
                [0.0; 3],
            ),
        );
        assert_eq!(texts(&b.tick()), ["Setpoint refused: nothing to fly"]);
        // An acceleration that is a force (FORCE_SET).
        b.send(
            GCS,
            &sent(
                t + 4,
                MavFrame::MAV_FRAME_LOCAL_NED,
                0b0000_1110_0011_1111,
                [0.0; 3],
                [0.0; 3],
            ),
        );
        assert_eq!(
            texts(&b.tick()),
            ["Setpoint refused: a force, not an acceleration"]
        );
        assert_eq!(b.v.counters().setpoints_rejected, rejected + 5);
    }

    #[test]
    fn com_obl_rc_act_chooses_the_failsafe() {
        let mut b = flying(false);
        b.v.cfg.offboard_loss_action = LossAction::Land;
        while b.v.counters().failsafe_events == 0 {
            b.tick();
        }
        assert_eq!(b.v.mode(), Mode::Land);
    }
}
