//! The per-tick telemetry scheduler: which stream goes to which peer this
//! tick (each peer's own intervals, [`crate::peers`]), in what order, and
//! what SET_MESSAGE_INTERVAL changes. The messages themselves are
//! [`super::telemetry`]'s.

use runtime::link::mavlink::dialects::common::{
    MavFrame, MavResult, PositionTargetTypemask, DEBUG_FLOAT_ARRAY_DATA, LANDING_TARGET_DATA,
    NAMED_VALUE_INT_DATA, POSITION_TARGET_LOCAL_NED_DATA, STATUSTEXT_DATA,
};
use runtime::link::wire;

use super::output::Sender;
use super::{Datagram, Mode, Outgoing, Vehicle};
use crate::peers::{PeerKind, TelemetryStream};

impl Vehicle {
    /// Pushes stream `s`'s message to `peer` (a reply when `reply`).
    pub(super) fn push_stream(
        &mut self,
        peer: usize,
        s: TelemetryStream,
        out: &mut Datagram,
        reply: bool,
    ) {
        let before = out.len();
        match s {
            TelemetryStream::Heartbeat => self.push_to(peer, &self.heartbeat(), out),
            TelemetryStream::SysStatus => self.push_to(peer, &self.sys_status(), out),
            TelemetryStream::MissionCurrent => self.push_to(peer, &self.mission_current(), out),
            TelemetryStream::LocalPosition => self.push_to(peer, &self.local_position(), out),
            TelemetryStream::GlobalPosition => self.push_to(peer, &self.global_position(), out),
            TelemetryStream::GpsRaw => self.push_to(peer, &self.gps_raw(), out),
            TelemetryStream::Attitude => self.push_to(peer, &self.attitude(), out),
            TelemetryStream::ExtendedSysState => {
                self.push_to(peer, &self.extended_sys_state(), out)
            }
            TelemetryStream::HomePosition => self.push_to(peer, &self.home_position(), out),
            TelemetryStream::SystemTime => self.push_to(peer, &self.system_time(), out),
        }
        if reply {
            self.charge(peer, before, out);
        }
    }

    /// The tick's telemetry: one datagram per peer, with the announcements
    /// of the tick (a state or fence change, a STATUSTEXT) sent once to all.
    pub(super) fn emit_all(&mut self, out: &mut Outgoing) {
        // Every tick: the camera's report (invalid when the target is not
        // seen) and the fence id in force, stamped with the tick, so the
        // firmware can tell a lost report from "not seen" (TRK_TICK_RPT).
        let lt = self.landing_target();
        let stamp = NAMED_VALUE_INT_DATA {
            time_boot_ms: self.time_ms,
            value: i32::from_ne_bytes(self.fence.id.to_ne_bytes()),
            name: wire::FENCE_VALUE_NAME.into(),
        };
        let moves = self.moving_positions();
        let statustext = self
            .statustext
            .take()
            .map(|(severity, text)| STATUSTEXT_DATA {
                severity,
                text: text.as_str().into(),
                id: 0,
                chunk_seq: 0,
            });
        let target = self.position_target();
        // The camera's frame before the telemetry that stamps it.
        self.push_frames(out);
        for i in 0..self.peers.len() {
            out.push((self.peers.get(i).addr, Datagram::new()));
            if let Some((_, d)) = out.last_mut() {
                self.emit(i, &lt, &stamp, &moves, statustext.as_ref(), d);
                self.upload_retry(i, d);
                if let (Some(t), PeerKind::GroundStation) = (&target, self.peers.get(i).kind) {
                    self.push_to(i, t, d);
                }
            }
            // The tracker's own broadcasts, as they came, in a datagram of
            // their own (they are not the autopilot's telemetry).
            if self.peers.get(i).kind == PeerKind::GroundStation && !self.forward.is_empty() {
                out.push((self.peers.get(i).addr, self.forward.clone()));
            }
        }
        self.forward.clear();
        self.state_changed = false;
        self.fence.changed = false;
    }

    /// Peer `i`'s telemetry this tick: each stream when due by the peer's
    /// own intervals, the camera's report and the fence stamp every tick,
    /// to an onboard peer the moving buildings' positions (`moves`), and
    /// LOCAL_POSITION_NED last.
    pub(super) fn emit(
        &mut self,
        i: usize,
        lt: &LANDING_TARGET_DATA,
        stamp: &NAMED_VALUE_INT_DATA,
        moves: &[DEBUG_FLOAT_ARRAY_DATA],
        statustext: Option<&STATUSTEXT_DATA>,
        out: &mut Datagram,
    ) {
        let now = self.time_ms;
        if self.peers.get_mut(i).due(TelemetryStream::Heartbeat, now) || self.state_changed {
            self.push_stream(i, TelemetryStream::Heartbeat, out, false);
        }
        if let Some(st) = statustext {
            self.push_to(i, st, out);
        }
        if self.peers.get_mut(i).due(TelemetryStream::SysStatus, now) {
            self.push_stream(i, TelemetryStream::SysStatus, out, false);
        }
        if self
            .peers
            .get_mut(i)
            .due(TelemetryStream::MissionCurrent, now)
            || self.fence.changed
        {
            self.push_stream(i, TelemetryStream::MissionCurrent, out, false);
        }
        // The landed state also at once when it may have changed, as the
        // heartbeat: a landing from the lowest level lasts under a second.
        let landed_changed = self.state_changed
            && self.peers.get(i).intervals[TelemetryStream::ExtendedSysState as usize].is_some();
        for s in [
            TelemetryStream::ExtendedSysState,
            TelemetryStream::HomePosition,
            TelemetryStream::SystemTime,
            TelemetryStream::GpsRaw,
            TelemetryStream::Attitude,
            TelemetryStream::GlobalPosition,
        ] {
            let forced = s == TelemetryStream::ExtendedSysState && landed_changed;
            if self.peers.get_mut(i).due(s, now) || forced {
                self.push_stream(i, s, out, false);
            }
        }
        self.send_frame(i, Sender::Camera, out, |enc, out| enc.push(lt, out));
        self.push_to(i, stamp, out);
        if self.peers.get(i).kind == PeerKind::Onboard {
            for m in moves {
                self.push_to(i, m, out);
            }
        }
        // LOCAL_POSITION_NED last: in lockstep it is the tick, for everyone.
        if self
            .peers
            .get_mut(i)
            .due(TelemetryStream::LocalPosition, now)
            || self.lockstep
        {
            self.push_stream(i, TelemetryStream::LocalPosition, out, false);
        }
    }

    /// POSITION_TARGET_LOCAL_NED (#85), for ground stations in offboard:
    /// what the controller asked for, as the vehicle flies it (a velocity
    /// or acceleration setpoint's moving goal and velocity; the position
    /// and velocity bits cleared), as PX4 reports its setpoint.
    fn position_target(&self) -> Option<POSITION_TARGET_LOCAL_NED_DATA> {
        if self.mode != Mode::Offboard {
            return None;
        }
        let sp = self.controller_setpoint()?;
        let ned = sp.ned.or(self.velocity_goal)?;
        let vel = sp.vel_ned.or(self.accel_velocity).unwrap_or([0.0; 3]);
        Some(POSITION_TARGET_LOCAL_NED_DATA {
            time_boot_ms: self.time_ms,
            x: ned[0],
            y: ned[1],
            z: ned[2],
            vx: vel[0],
            vy: vel[1],
            vz: vel[2],
            coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
            type_mask: PositionTargetTypemask::from_bits_truncate(
                wire::POSITION_VELOCITY_TYPE_MASK,
            ),
            ..POSITION_TARGET_LOCAL_NED_DATA::default()
        })
    }

    /// MAV_CMD_SET_MESSAGE_INTERVAL: `message`'s interval for `peer` alone
    /// (microseconds; 0 its default, negative off).
    pub(super) fn set_interval(
        &mut self,
        peer: usize,
        message: f32,
        interval_us: f32,
    ) -> MavResult {
        let Some(stream) = TelemetryStream::of_message(message as u32) else {
            return MavResult::MAV_RESULT_DENIED;
        };
        if stream == TelemetryStream::LocalPosition && self.lockstep {
            // LOCAL_POSITION_NED is the lockstep clock: one per tick, always.
            return MavResult::MAV_RESULT_DENIED;
        }
        if !interval_us.is_finite() {
            return MavResult::MAV_RESULT_DENIED;
        }
        let tick = self.cfg.tick_ms.max(1);
        let p = self.peers.get_mut(peer);
        p.intervals[stream as usize] = if interval_us < 0.0 {
            None
        } else if interval_us == 0.0 {
            stream.default_interval(p.kind, tick)
        } else {
            Some((interval_us / 1000.0).clamp(1.0, 3.6e6) as u32)
        };
        p.chosen[stream as usize] = interval_us != 0.0;
        MavResult::MAV_RESULT_ACCEPTED
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::harness::*;
    use runtime::link::mavlink::dialects::common::{
        MavCmd, MavMessage, MavType, GLOBAL_POSITION_INT_DATA, LOCAL_POSITION_NED_DATA,
    };
    use runtime::link::mavlink::{Message as _, MessageData};

    #[test]
    fn message_intervals_are_per_peer() {
        let mut b = flying(false);
        b.hello(GCS, MavType::MAV_TYPE_GCS);
        let off = [
            LOCAL_POSITION_NED_DATA::ID as f32,
            -1.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ];
        assert_eq!(
            b.result(GCS, MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, off),
            MavResult::MAV_RESULT_ACCEPTED
        );
        let has = |msgs: &[MavMessage], id: u32| msgs.iter().any(|m| m.message_id() == id);
        // The telemetry datagram of each peer (a ground station's second
        // one holds the tracker's forwarded broadcasts).
        let mut seen = Vec::new();
        for (to, msgs) in b.tick() {
            if seen.contains(&to) {
                continue;
            }
            seen.push(to);
            let lp = has(&msgs, LOCAL_POSITION_NED_DATA::ID);
            let gp = has(&msgs, GLOBAL_POSITION_INT_DATA::ID);
            if to == addr(GCS) {
                assert!(
                    !lp && gp,
                    "the ground station turned its own LOCAL_POSITION_NED off"
                );
            } else {
                assert!(
                    lp && !gp,
                    "the firmware keeps its streams, and gets no GCS streams"
                );
            }
        }
    }

    /// The tracker's broadcasts reach the ground stations as it sent them
    /// (its component id kept), its requests do not, and the setpoint the
    /// vehicle flies goes to them as POSITION_TARGET_LOCAL_NED.
    #[test]
    fn the_trackers_broadcasts_and_setpoint_reach_the_ground_stations() {
        use runtime::link::mavlink::dialects::common::{
            NAMED_VALUE_INT_DATA, PARAM_REQUEST_LIST_DATA,
        };
        use runtime::link::Frames;
        let mut b = flying(false);
        b.hello(GCS, MavType::MAV_TYPE_GCS);
        b.tick();
        let counter = NAMED_VALUE_INT_DATA {
            time_boot_ms: 1,
            name: "TRK_LOST".into(),
            value: 7,
        };
        b.send(FIRMWARE, &counter);
        let list = PARAM_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
        };
        b.send(FIRMWARE, &list);
        let here = b.here();
        b.setpoint(FIRMWARE, b.v.time_ms(), [here[0] - 4.0, here[1], here[2]]);
        let out = b.tick_bytes();
        let to_gcs: Vec<_> = out.iter().filter(|(a, _)| *a == addr(GCS)).collect();
        assert_eq!(to_gcs.len(), 2, "telemetry, then the tracker's own frames");
        let forwarded: Vec<_> = Frames::new(&to_gcs[1].1).flatten().collect();
        assert_eq!(forwarded.len(), 1, "the counter, not the request");
        assert_eq!(
            (forwarded[0].system_id, forwarded[0].component_id),
            (255, 191)
        );
        assert!(
            matches!(forwarded[0].decode(), Ok(MavMessage::NAMED_VALUE_INT(v)) if v.value == 7)
        );
        let target = decode(&to_gcs[0].1).into_iter().find_map(|m| match m {
            MavMessage::POSITION_TARGET_LOCAL_NED(t) => Some(t),
            _ => None,
        });
        assert_eq!(target.map(|t| t.x), Some(here[0] - 4.0));
        assert_eq!(out.iter().filter(|(a, _)| *a == addr(FIRMWARE)).count(), 1);
        // The counter, and the firmware's first HEARTBEAT (its kind known
        // by then), which went with the tick before.
        assert_eq!(b.v.counters().frames_forwarded, 2);
    }
}
