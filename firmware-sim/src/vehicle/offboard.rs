//! Offboard: the controller's setpoints and its answers to the lockstep ticks.
//!
//! Every peer's SET_POSITION_TARGET_LOCAL_NED is checked (local NED,
//! position not masked, finite, not older than that sender's last) and
//! kept per peer ([`crate::peers`]); in offboard only the controller's flies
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

use super::{Mode, Vehicle};
use crate::peers::ReceivedSetpoint;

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
                self.set_mode(Mode::Hold);
                self.failsafe = true;
                self.state_changed = true;
                self.counters.failsafe_events += 1;
                self.statustext = Some((
                    MavSeverity::MAV_SEVERITY_WARNING,
                    "Failsafe: offboard setpoints lost, holding".into(),
                ));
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
        let position_bits = sp.type_mask.bits() & 0b111;
        let finite = sp.x.is_finite() && sp.y.is_finite() && sp.z.is_finite();
        if sp.coordinate_frame != MavFrame::MAV_FRAME_LOCAL_NED || position_bits != 0 || !finite {
            self.counters.setpoints_rejected += 1;
            return;
        }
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
        // The velocity feed-forward where the type mask uses it (bits 3-5
        // clear) and it is finite; else none.
        let velocity_bits = (sp.type_mask.bits() >> 3) & 0b111;
        let v_finite = sp.vx.is_finite() && sp.vy.is_finite() && sp.vz.is_finite();
        let vel_ned = if velocity_bits == 0 && v_finite {
            [sp.vx, sp.vy, sp.vz]
        } else {
            [0.0; 3]
        };
        self.peers.get_mut(peer).setpoint = Some(ReceivedSetpoint {
            time_ms: sp.time_boot_ms,
            ned: [sp.x, sp.y, sp.z],
            vel_ned,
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
            let here = b.here();
            b.setpoint(FIRMWARE, 0, here);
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
        let here = b.here();
        b.send(FIRMWARE, &shield_report(0, 0));
        b.setpoint(FIRMWARE, 0, here);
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
}
