//! Tick answering: telemetry in, one decision per tick period, the
//! setpoint (and the shield's report) out.
//!
//! Every LOCAL_POSITION_NED (#32) is checked and ordered by its
//! `time_boot_ms`; in set-up phases it is answered with a hold, while
//! streaming it also feeds the offboard request, and while tracking one
//! sample per tick period becomes the pending decision. That one is
//! decided ([`Perception`], agent, one move clamped to the envelope) once
//! everything it needs has arrived: the map for the fence id in force, and
//! with tick reports, its LANDING_TARGET and fence stamp. A tick is
//! answered once; asked again, it gets the same answer, and with telemetry
//! stale, the last answer is repeated (a hold), never replaced. Time going
//! back by more than `reboot_backstep_ms` for [`REBOOT_SAMPLES`] samples in
//! a row is an autopilot reboot, which [`super`] turns into a new set-up.

use mavlink::dialects::common::{
    MavFrame, PositionTargetTypemask, DEBUG_FLOAT_ARRAY_DATA, LANDING_TARGET_DATA,
    LOCAL_POSITION_NED_DATA, NAMED_VALUE_INT_DATA, SET_POSITION_TARGET_LOCAL_NED_DATA,
};

use super::{Firmware, Outbox, Phase};
use crate::action::{Action, Setpoint};
use crate::link::fence::Moves;
use crate::link::wire;
use crate::observation::Contract;
use crate::perception::{Arena, Perception, VehicleSpec};

/// Largest position coordinate accepted from the autopilot, metres: beyond
/// it a LOCAL_POSITION_NED is a broken estimate, not a place.
const MAX_POSITION_M: f32 = 1.0e6;

/// Telemetry samples in a row whose time goes back by more than
/// `reboot_backstep_ms` before the firmware takes it for an autopilot
/// reboot: a rebooted vehicle streams on at its new clock (10 to 30 a
/// second), a single forged or stray old timestamp is not a reboot.
pub(super) const REBOOT_SAMPLES: u32 = 3;

/// One position sample.
#[derive(Clone, Copy, Debug)]
pub(super) struct Telemetry {
    /// LOCAL_POSITION_NED.time_boot_ms: the tick it belongs to.
    pub(super) time_ms: u32,
    /// Where the vehicle is, world frame.
    pub(super) uav_m: [f32; 3],
    /// When it arrived, caller's clock.
    pub(super) rx_ms: u64,
}

/// The camera's report for one instant.
#[derive(Clone, Copy, Debug)]
struct CameraReport {
    time_ms: u32,
    seen: Seen,
}

/// What a camera report says.
#[derive(Clone, Copy, Debug)]
enum Seen {
    /// The target's offset from the vehicle (world frame), or `None` when
    /// the camera says it is not seen.
    Offset(Option<[f32; 3]>),
    /// The frame the camera sent (the image receiver's frame id), whole,
    /// to be looked at on board (`camera.rs`).
    Frame(u32),
}

/// Tick answering's state for one autopilot session, rebuilt whole when
/// the autopilot reboots.
#[derive(Clone, Debug)]
pub(super) struct Ticks {
    /// The newest position sample.
    pub(super) telemetry: Option<Telemetry>,
    camera: Option<CameraReport>,
    /// The fence id the vehicle stamped the newest tick with
    /// ([`Param::TickReports`](crate::link::wire::Param::TickReports)).
    tick_fence: Option<(u32, u32)>,
    /// The fence id in force (MISSION_CURRENT.fence_id).
    pub(super) vehicle_fence_id: u32,
    /// Samples in a row whose time went back by more than
    /// `reboot_backstep_ms` (see [`REBOOT_SAMPLES`]).
    backsteps: u32,
    /// The newest tick's moving-building positions (`TRK_MOVES`).
    moves: Option<Moves>,
    /// The tick waiting to be decided.
    pub(super) pending_decision: Option<Telemetry>,
    next_decision_ms: Option<u32>,
    last_answer: Option<(u32, Setpoint)>,
    /// Whether `last_answer` is a decision (else a hold).
    last_answer_decided: bool,
    tick_origin_ms: Option<u32>,
    /// Telemetry went stale: the last answer is being repeated.
    pub(super) holding: bool,
    /// While holding: the older telemetry time the vehicle keeps sending,
    /// when it first came, and how often (see `on_telemetry`).
    older_streak: Option<(u32, u64, u32)>,
    last_hold_ms: u64,
}

impl Ticks {
    /// Nothing heard, nothing answered.
    pub(super) fn new() -> Ticks {
        Ticks {
            telemetry: None,
            camera: None,
            tick_fence: None,
            vehicle_fence_id: 0,
            backsteps: 0,
            moves: None,
            pending_decision: None,
            next_decision_ms: None,
            last_answer: None,
            last_answer_decided: false,
            tick_origin_ms: None,
            holding: false,
            older_streak: None,
            last_hold_ms: 0,
        }
    }

    /// The camera's frame `frame_id`, whole, is the report of the tick at
    /// `time_ms`.
    pub(super) fn camera_frame(&mut self, time_ms: u32, frame_id: u32) {
        self.camera = Some(CameraReport {
            time_ms,
            seen: Seen::Frame(frame_id),
        });
    }

    /// A new flight counts its ticks from its own first one; the answer to
    /// the newest tick stays, since the vehicle may still ask for it.
    pub(super) fn new_flight(&mut self) {
        self.tick_origin_ms = None;
        self.next_decision_ms = None;
        self.pending_decision = None;
    }
}

impl Firmware<'_> {
    /// The decision period, ms of vehicle time.
    pub(super) fn tick_ms(&self) -> u32 {
        self.params.tick_ms(self.cfg.default_tick_ms)
    }

    /// While flying, with telemetry stale for `stale_ms`: holds, repeating
    /// the answer already given every `hold_resend_ms`.
    pub(super) fn hold_if_stale(&mut self, now_ms: u64, out: &mut Outbox) {
        let flying = matches!(self.phase, Phase::Stream | Phase::Tracking | Phase::Yielded);
        let Some(t) = self.ticks.telemetry.filter(|_| flying) else {
            return;
        };
        if now_ms.saturating_sub(t.rx_ms) <= self.cfg.stale_ms {
            return;
        }
        let ticks = &mut self.ticks;
        if !ticks.holding {
            ticks.holding = true;
            self.port.counters.stale_events += 1;
            ticks.last_hold_ms = 0;
        }
        if now_ms.saturating_sub(ticks.last_hold_ms) >= self.cfg.hold_resend_ms {
            ticks.last_hold_ms = now_ms;
            // The answer already given, again: never a new answer for a
            // tick (lockstep would take it as the tick's).
            if let Some((time_ms, sp)) = ticks.last_answer {
                self.port.counters.hold_setpoints += 1;
                self.push_setpoint(time_ms, sp, out);
            }
        }
    }

    /// A fence stamp (NAMED_VALUE_INT [`wire::FENCE_VALUE_NAME`]): the
    /// fence id the vehicle flew a tick with.
    pub(super) fn on_fence_stamp(
        &mut self,
        now_ms: u64,
        v: &NAMED_VALUE_INT_DATA,
        out: &mut Outbox,
    ) {
        // The fence id is a counter; NAMED_VALUE_INT carries it as i32 bits.
        let stamp = (v.time_boot_ms, u32::from_ne_bytes(v.value.to_ne_bytes()));
        if self.ticks.tick_fence.is_none_or(|(t, _)| stamp.0 >= t) {
            self.ticks.tick_fence = Some(stamp);
            self.try_decide(now_ms, out);
        }
    }

    /// The tick's moving-building positions (DEBUG_FLOAT_ARRAY
    /// [`wire::MOVES_ARRAY_NAME`]): kept unless older than those held, and
    /// refused and counted if a centre cannot be a place.
    pub(super) fn on_moves(&mut self, now_ms: u64, a: &DEBUG_FLOAT_ARRAY_DATA, out: &mut Outbox) {
        match Moves::parse(a, MAX_POSITION_M) {
            Err(()) => self.port.counters.rejected_moves += 1,
            Ok(None) => self.port.counters.rx.ignored += 1,
            Ok(Some(m)) => {
                if self
                    .ticks
                    .moves
                    .as_ref()
                    .is_none_or(|held| m.time_ms >= held.time_ms)
                {
                    self.ticks.moves = Some(m);
                    self.try_decide(now_ms, out);
                }
            }
        }
    }

    pub(super) fn on_landing_target(
        &mut self,
        now_ms: u64,
        lt: &LANDING_TARGET_DATA,
        out: &mut Outbox,
    ) {
        if lt.frame != MavFrame::MAV_FRAME_LOCAL_OFFSET_NED {
            self.port.counters.rx.ignored += 1;
            return;
        }
        let time_ms = (lt.time_usec / 1000).min(u64::from(u32::MAX)) as u32;
        let newest = self.ticks.camera.is_none_or(|c| time_ms >= c.time_ms);
        if self.eyes.is_some() {
            // With a camera on board the report is the stamp of a frame.
            if !newest {
                self.port.counters.rejected_camera += 1;
            } else if let Some(frame_id) = self.on_frame_stamp(time_ms) {
                self.ticks.camera_frame(time_ms, frame_id);
                self.try_decide(now_ms, out);
            }
            return;
        }
        let seen = lt.position_valid.bits() != 0;
        let rel = [lt.x, lt.y, lt.z];
        if (seen
            && !rel
                .iter()
                .all(|v| v.is_finite() && v.abs() <= MAX_POSITION_M))
            || !newest
        {
            self.port.counters.rejected_camera += 1;
            return;
        }
        self.ticks.camera = Some(CameraReport {
            time_ms,
            seen: Seen::Offset(seen.then(|| wire::world_from_ned(rel))),
        });
        self.try_decide(now_ms, out);
    }

    pub(super) fn on_telemetry(
        &mut self,
        now_ms: u64,
        lp: &LOCAL_POSITION_NED_DATA,
        out: &mut Outbox,
    ) {
        let ned = [lp.x, lp.y, lp.z];
        if !ned
            .iter()
            .all(|v| v.is_finite() && v.abs() <= MAX_POSITION_M)
        {
            self.port.counters.rejected_telemetry += 1;
            return;
        }
        if self.phase.is_final() || self.phase == Phase::WaitVehicle {
            return;
        }
        let backstep = self.ticks.telemetry.is_some_and(|last| {
            lp.time_boot_ms.saturating_add(self.cfg.reboot_backstep_ms) < last.time_ms
        });
        if backstep {
            // The clock went back: a reboot once REBOOT_SAMPLES samples in a
            // row say so (a rebooted autopilot streams on its new clock),
            // a counted anomaly until then. One forged or stray old
            // timestamp no longer sends the firmware back to set-up.
            self.port.counters.clock_backsteps += 1;
            let n = self.ticks.backsteps + 1;
            self.ticks.backsteps = n;
            if n >= REBOOT_SAMPLES {
                self.rebooted(now_ms, out);
            }
            return;
        }
        self.ticks.backsteps = 0;
        if let Some(last) = self.ticks.telemetry.as_mut() {
            if lp.time_boot_ms < last.time_ms {
                // Older than the newest: reordered or duplicated, unless the
                // newest was a jump forward the vehicle's clock never made
                // (a bogus timestamp). Then, holding for want of anything
                // newer, the firmware sees the vehicle ask for one older
                // tick again and again (lockstep retransmits it until it is
                // answered, which it would never be): after `stale_ms` more
                // and three sightings, which no reordering or duplication
                // of one datagram gives, it forgets the newest and takes it.
                self.port.counters.stale_telemetry += 1;
                let ticks = &mut self.ticks;
                if !ticks.holding {
                    ticks.older_streak = None;
                    return;
                }
                let streak = match ticks.older_streak {
                    Some((t, since, n)) if t == lp.time_boot_ms => (t, since, n + 1),
                    _ => (lp.time_boot_ms, now_ms, 1),
                };
                ticks.older_streak = Some(streak);
                if streak.2 < 3 || now_ms.saturating_sub(streak.1) < self.cfg.stale_ms {
                    return;
                }
                self.port.counters.forward_jumps += 1;
                ticks.older_streak = None;
                ticks.pending_decision = None;
                ticks.next_decision_ms = None;
            } else if lp.time_boot_ms == last.time_ms {
                // The vehicle asks again (its answer was lost, or it is
                // waiting for it): the link is alive. Answer the same, or
                // see whether the tick can be decided now.
                self.port.counters.stale_telemetry += 1;
                last.rx_ms = now_ms;
                let this_tick = *last;
                self.ticks.holding = false;
                let tracking = self.phase == Phase::Tracking;
                match self.ticks.last_answer {
                    // A hold given before the firmware tracked (streaming,
                    // or yielded on a heartbeat that turned out stale) does
                    // not answer a tick it now tracks: a lockstep vehicle
                    // in an episode waits for a decision, so decide it.
                    Some((t, _))
                        if t == lp.time_boot_ms && tracking && !self.ticks.last_answer_decided =>
                    {
                        self.ticks.pending_decision = Some(this_tick);
                        self.try_decide(now_ms, out);
                    }
                    Some((t, sp)) if t == lp.time_boot_ms => {
                        // Shield reports go with decisions only: a vehicle
                        // in lockstep tells a decision from a hold by them.
                        if self.ticks.last_answer_decided {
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
            self.port.counters.ticks_awaiting_mode += 1;
            return;
        }
        let t = Telemetry {
            time_ms: lp.time_boot_ms,
            uav_m: wire::world_from_ned(ned),
            rx_ms: now_ms,
        };
        self.ticks.telemetry = Some(t);
        self.ticks.holding = false;
        let hold = self.hold_at(t.uav_m);
        match self.phase {
            Phase::WaitVehicle | Phase::Finished | Phase::WrongVehicle | Phase::Failed(_) => {}
            Phase::Params
            | Phase::Fence
            | Phase::Mode
            | Phase::Arm
            | Phase::Takeoff
            | Phase::Yielded => {
                self.send_setpoint(t.time_ms, hold, true, out);
            }
            Phase::Stream => {
                // The vehicle learns that this controller reports its
                // shield counts before offboard engages: a report stamped
                // 0 (no tick) with each setpoint of the stream. The tick
                // that engages it may then be answered by a decision whose
                // report was lost, and the vehicle waits for the report
                // rather than take the decision for a hold.
                self.send_shield_report(0, out);
                self.send_setpoint(t.time_ms, hold, true, out);
                self.stream(now_ms, t.time_ms, out);
            }
            Phase::Tracking => {
                // One decision per tick period, however fast telemetry comes.
                let tol = self.cfg.camera_tolerance_ms;
                if let Some(due) = self.ticks.next_decision_ms {
                    if t.time_ms.saturating_add(tol) < due {
                        self.port.counters.telemetry_between_decisions += 1;
                        return;
                    }
                }
                if self.ticks.pending_decision.replace(t).is_some() {
                    self.port.counters.ticks_unanswered += 1;
                }
                self.try_decide(now_ms, out);
            }
        }
    }

    /// Decides the pending tick if everything it needs has arrived: the map
    /// for the fence id in force, and with tick reports, the tick's camera
    /// report and fence stamp. Otherwise starts what is missing (a fence
    /// download) or waits for it (lockstep sends the tick again).
    pub(super) fn try_decide(&mut self, now_ms: u64, out: &mut Outbox) {
        if self.phase != Phase::Tracking {
            return;
        }
        let Some(t) = self.ticks.pending_decision else {
            return;
        };
        let fence_id = if self.params.tick_reports() {
            let camera_ready = self.ticks.camera.is_some_and(|c| c.time_ms == t.time_ms);
            match self.ticks.tick_fence {
                Some((time_ms, id)) if time_ms == t.time_ms && camera_ready => id,
                _ => return,
            }
        } else {
            self.ticks.vehicle_fence_id
        };
        let map_current = self.fence.map().is_some_and(|m| m.fence_id == fence_id);
        if !map_current && fence_id != 0 {
            // Answer once the map is current, so the decision sees it.
            if !self.fence.downloading() {
                self.fence.start(now_ms, &mut self.port, out);
            }
            return;
        }
        // With tick reports, a map whose buildings move waits for the
        // tick's own positions, as for its camera report.
        let moves = self.ticks.moves.as_ref();
        let moved = self
            .fence
            .map()
            .is_none_or(|m| m.moves_ready(moves, t.time_ms));
        if self.params.tick_reports() && !moved {
            return;
        }
        self.ticks.pending_decision = None;
        self.decide(t, out);
    }

    fn decide(&mut self, t: Telemetry, out: &mut Outbox) {
        let origin = *self.ticks.tick_origin_ms.get_or_insert(t.time_ms);
        let tick_ms = self.tick_ms();
        let tick = t.time_ms.saturating_sub(origin) / tick_ms;
        // The next tick is due one period after this one's due time, or
        // after this sample if telemetry paused longer than a period.
        let due = self.ticks.next_decision_ms.unwrap_or(t.time_ms);
        let next = due.saturating_add(tick_ms);
        self.ticks.next_decision_ms = Some(if next <= t.time_ms {
            t.time_ms.saturating_add(tick_ms)
        } else {
            next
        });
        let spec = self.vehicle_spec();
        let (arena, bounded, obstacles) = match self.fence.map() {
            Some(m) => (
                m.arena,
                m.bounded,
                m.perceived(self.ticks.moves.as_ref(), [t.uav_m[0], t.uav_m[1]]),
            ),
            None => (Arena::square(0.0), false, heapless::Vec::new()),
        };
        let mut p = Perception::new(tick, t.uav_m, arena, spec);
        p.obstacles = obstacles;
        let tol = self.cfg.camera_tolerance_ms;
        p.target_from_uav_m = match self.ticks.camera {
            Some(c) if c.time_ms.abs_diff(t.time_ms) <= tol => match c.seen {
                Seen::Offset(offset) => offset,
                Seen::Frame(frame_id) => {
                    self.look(&mut p, frame_id);
                    p.target_from_uav_m
                }
            },
            Some(_) => {
                self.port.counters.camera_unmatched += 1;
                None
            }
            None => None,
        };
        let v2 = self.agent.blob().contract() == Contract::V2;
        let belief = self.roads.update(&p, v2);
        self.agent.set_search_goal(belief.and_then(|b| b.goal_m));
        // A v1 blob reads no belief feature; v2 reads them all.
        self.agent.set_belief(belief.filter(|_| v2));
        let decision = self.agent.step(&p);
        let target = move_target(t.uav_m, decision.action, &spec);
        let clamped = clamp_to_envelope(target, bounded.then_some(&arena), &spec);
        if clamped != target {
            self.port.counters.setpoints_clamped += 1;
        }
        self.last_decision = Some(decision);
        self.port.counters.decisions += 1;
        self.send_shield_report(t.time_ms, out);
        let sp = Setpoint::toward(t.uav_m, clamped, tick_ms);
        self.send_setpoint(t.time_ms, sp, false, out);
    }

    /// This flight's shield counters, one DEBUG_FLOAT_ARRAY
    /// ([`wire::SHIELD_ARRAY_NAME`]) stamped with the tick it answers.
    fn send_shield_report(&mut self, time_ms: u32, out: &mut Outbox) {
        let mut data = [0.0f32; 58];
        let counts = self.agent.shield_counters().to_array();
        for (d, c) in data.iter_mut().zip(counts) {
            *d = c.min(wire::SHIELD_COUNT_MAX) as f32;
        }
        let report = DEBUG_FLOAT_ARRAY_DATA {
            time_usec: u64::from(time_ms) * 1000,
            name: wire::SHIELD_ARRAY_NAME.into(),
            array_id: 0,
            data,
        };
        self.port.send(&report, out);
    }

    /// The answer to the tick stamped `time_ms`, remembered as that tick's.
    fn send_setpoint(&mut self, time_ms: u32, sp: Setpoint, hold: bool, out: &mut Outbox) {
        if hold {
            self.port.counters.hold_setpoints += 1;
        }
        self.ticks.last_answer = Some((time_ms, sp));
        self.ticks.last_answer_decided = !hold;
        self.push_setpoint(time_ms, sp, out);
    }

    /// A hold at `uav_m`, pulled inside what the firmware knows of where the
    /// vehicle may be: the fence's arena plus margin once it bounds one
    /// (before that, or for a fence without one, within the largest arena
    /// of the blob's envelope plus margin of the local origin), from the
    /// ground to the top level. Telemetry that puts the vehicle elsewhere
    /// (broken or forged) is never echoed as a setpoint; the clamp is
    /// counted.
    fn hold_at(&mut self, uav_m: [f32; 3]) -> Setpoint {
        let spec = self.vehicle_spec();
        let arena = match self.fence.map() {
            Some(m) if m.bounded => m.arena,
            _ => {
                let side = self.agent.blob().metadata().envelope.side_m[1];
                Arena {
                    min_m: [-side, -side],
                    max_m: [side, side],
                }
            }
        };
        let from_the_ground = VehicleSpec {
            h_min_m: 0.0,
            ..spec
        };
        let held = clamp_to_envelope(uav_m, Some(&arena), &from_the_ground);
        if held != uav_m {
            self.port.counters.setpoints_clamped += 1;
        }
        Setpoint::hold(held)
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
        self.port.send(&sp, out);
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
    use mavlink::dialects::common::{MavAutopilot, MavCmd, MavMessage, NAMED_VALUE_INT_DATA};

    use super::move_target;
    use crate::action::Action;
    use crate::format::Envelope;
    use crate::link::firmware::harness::{setpoints, Harness};
    use crate::link::firmware::{FirmwareConfig, Phase};
    use crate::link::wire::{self, px4, Param};
    use crate::perception::VehicleSpec;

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

    #[test]
    fn telemetry_that_cannot_be_a_place_is_never_flown() {
        let mut b = Harness::px4_tracking(FirmwareConfig::default());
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

    /// Telemetry that is a place but not this vehicle's (forged, or a
    /// broken estimate) is held inside the envelope, never echoed.
    #[test]
    fn a_forged_position_is_never_echoed_as_a_hold() {
        let mut b = Harness::px4_streaming(FirmwareConfig::default());
        let sent = b.position(1000, [-775_782.0, 3.0, -828_318.0]);
        let [sp] = &setpoints(&sent)[..] else {
            panic!("{sent:?}")
        };
        let side = Envelope::PAPER.side_m[1];
        let held = wire::world_from_ned([sp.x, sp.y, sp.z]);
        let margin = b.fw.vehicle_spec().margin_m;
        assert_eq!(held, [-side - margin, 3.0, 0.0]);
        assert_eq!(b.fw.counters().setpoints_clamped, 1);
        // A position inside the envelope is held where it is.
        let sent = b.position(1100, [20.0, 30.0, 15.0]);
        let sp = &setpoints(&sent)[0];
        assert_eq!(wire::world_from_ned([sp.x, sp.y, sp.z]), [20.0, 30.0, 15.0]);
        assert_eq!(b.fw.counters().setpoints_clamped, 1);
    }

    /// A camera stamping 3 ms before the position is matched to it; one
    /// 30 ms older is not; the decisions follow the tick (100 ms), not the
    /// 30 Hz telemetry.
    #[test]
    fn a_skewed_camera_is_matched_and_fast_telemetry_decides_once_a_tick() {
        let mut b = Harness::px4_tracking(FirmwareConfig::default());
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
        let mut b = Harness::px4_tracking(cfg);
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
        let mut b = Harness::px4_tracking(cfg);
        b.position(6000, [50.0, 50.0, 20.0]);
        assert_eq!(b.fw.counters().decisions, 1);
        // A reordered sample is only stale...
        b.position(5950, [50.0, 50.0, 20.0]);
        assert_eq!(b.fw.phase(), Phase::Tracking);
        // ...one sample from far back (forged, or a stray) is counted and
        // changes nothing; the flight decides on...
        b.position(100, [0.0, 0.0, 0.0]);
        assert_eq!(
            (b.fw.counters().reboots, b.fw.counters().clock_backsteps),
            (0, 1)
        );
        assert_eq!(b.fw.phase(), Phase::Tracking);
        b.position(6100, [50.0, 50.0, 20.0]);
        assert_eq!(b.fw.counters().decisions, 2);
        // ...but the clock starting over, sample after sample, is a reboot.
        for (k, t) in [100, 133, 166].into_iter().enumerate() {
            assert_eq!(b.fw.counters().reboots, 0, "sample {k}");
            b.position(t, [0.0, 0.0, 0.0]);
        }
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
        assert_eq!(b.fw.counters().decisions, 3);
    }

    /// A single sample from the near future (within `reboot_backstep_ms`,
    /// so not a reboot) must not freeze the flight: in lockstep the vehicle
    /// asks for its real tick until answered, and the firmware, holding
    /// since, takes that tick instead of the one that never comes.
    #[test]
    fn a_timestamp_from_the_future_does_not_freeze_decisions() {
        let cfg = FirmwareConfig::default();
        let mut b = Harness::px4_tracking(cfg);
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
        let mut b = Harness::px4_streaming(FirmwareConfig::default());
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

    /// What a lossy link does (an old datagram delivered late, twice, after
    /// a cut) is not a jump: the newest tick stands and is not decided again.
    #[test]
    fn a_late_duplicated_datagram_after_a_cut_is_only_stale() {
        let cfg = FirmwareConfig::default();
        let mut b = Harness::px4_tracking(cfg);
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
        let mut b = Harness::new(cfg);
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
}
