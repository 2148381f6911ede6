//! The mission protocol, both ways.
//!
//! Download (MISSION_REQUEST_LIST, then MISSION_REQUEST_INT per item): for
//! MAV_MISSION_TYPE_FENCE, the world's fence, the arena's four corners as
//! an inclusion polygon, then one circular exclusion per cylinder and one
//! exclusion polygon per building over a polygon (a vertex an item,
//! `param1` the vertex count, the roof's height in `z` as for a circle), in the
//! local frame to the firmware and in latitude and longitude to ground
//! stations ([`FenceFrames`]); for a mission, the one uploaded last.
//!
//! Upload (MISSION_COUNT, then the vehicle asks for each item with
//! MISSION_REQUEST_INT, asking again after [`UPLOAD_RETRY_MS`] without an
//! answer, and MISSION_ACK at the end; [`Upload`]): a mission is stored as
//! it came, for download and for MISSION_CURRENT (the vehicle does not fly
//! AUTO.MISSION: the world's UAV flies offboard, hold, land and return). A
//! fence is the world's and cannot be another: an uploaded fence that
//! agrees with it item for item (a downloaded one sent back) is accepted,
//! anything else is refused with MAV_MISSION_DENIED and a STATUSTEXT that
//! names the first item that differs. Rally points are not kept: an upload
//! of any is MAV_MISSION_UNSUPPORTED.
//!
//! The fence's own state is its id ([`Fence`]): it changes with each new
//! layout (a new episode), and every peer sees it in MISSION_CURRENT, in
//! MISSION_COUNT's `opaque_id` and in the tick's `TRK_FENCE` stamp, so that
//! it knows when to download again. Buildings that move keep their items
//! and the id: to an onboard peer their items are marked
//! ([`wire::MOVING_ITEM_PARAM2`]) and each tick carries where they are now
//! ([`Vehicle::moving_positions`], sent by the streams as `TRK_MOVES`), so a
//! moving building costs a few bytes a tick instead of a whole download.
//!
//! [`FenceFrames`]: super::FenceFrames

use std::net::SocketAddr;

#[allow(
    deprecated,
    reason = "MISSION_ITEM: superseded by MISSION_ITEM_INT, still sent by older clients"
)]
use runtime::link::mavlink::dialects::common::MISSION_ITEM_DATA;
use runtime::link::mavlink::dialects::common::{
    MavCmd, MavFrame, MavMissionResult, MavMissionType, MavSeverity, DEBUG_FLOAT_ARRAY_DATA,
    MISSION_ACK_DATA, MISSION_CLEAR_ALL_DATA, MISSION_COUNT_DATA, MISSION_ITEM_INT_DATA,
    MISSION_REQUEST_INT_DATA, MISSION_REQUEST_LIST_DATA,
};
use runtime::link::wire;
use runtime::link::RawFrame;

use super::{Datagram, FenceFrames, Vehicle};
use crate::peers::PeerKind;

/// The fence in force, as the peers know it.
#[derive(Debug)]
pub(super) struct Fence {
    /// Its id: never 0 (after `u32::MAX` it wraps to 1).
    pub(super) id: u32,
    /// Whether it changed since the last tick's telemetry, which then
    /// carries MISSION_CURRENT to every peer at once.
    pub(super) changed: bool,
}

impl Fence {
    /// The first episode's fence, id 1, to be announced.
    pub(super) fn new() -> Fence {
        Fence {
            id: 1,
            changed: true,
        }
    }

    /// The map changed: a new id, announced with the next telemetry. The
    /// id counts on across episodes instead of starting again, so that a
    /// peer holding the last episode's fence sees that it is stale.
    pub(super) fn replaced(&mut self) {
        self.id = self.id.wrapping_add(1).max(1);
        self.changed = true;
    }
}

/// Most mission items an upload may hold (PX4 SITL's dataman holds 500).
pub(super) const MAX_MISSION_ITEMS: u16 = 500;

/// Vehicle time after which an upload's unanswered item request is sent
/// again, milliseconds (PX4's mission protocol retries after 250 ms, its
/// clients after 1.5 s).
pub(super) const UPLOAD_RETRY_MS: u32 = 500;

/// How far an uploaded fence item may lie from the world's and agree,
/// metres: above a ground station's rounding to 10⁻⁶ degrees (0.11 m),
/// well below any building's size.
pub(super) const FENCE_AGREEMENT_M: f64 = 0.25;

/// Requests sent again before an upload is given up (its client is gone).
pub(super) const UPLOAD_RETRIES: u32 = 10;

/// An upload in progress: from MISSION_COUNT until its MISSION_ACK.
#[derive(Debug)]
pub(super) struct Upload {
    /// Who uploads.
    addr: SocketAddr,
    /// Its system and component, the ack's and the requests' target.
    target: (u8, u8),
    mission_type: MavMissionType,
    count: u16,
    items: Vec<MISSION_ITEM_INT_DATA>,
    /// When the last request went out, vehicle milliseconds.
    asked_ms: u32,
    retries: u32,
}

/// The missions uploaded: the one in force (none yet), and the upload in
/// progress. Like PX4's dataman they outlive episodes.
#[derive(Debug, Default)]
pub(super) struct Missions {
    /// The mission uploaded last, its items as they came.
    pub(super) mission: Vec<MISSION_ITEM_INT_DATA>,
    /// Its id: counts the uploads (0: none yet).
    pub(super) mission_id: u32,
    upload: Option<Upload>,
}

impl Missions {
    /// `items` become the mission in force, under a new id (never 0, which
    /// says none was uploaded).
    fn replace(&mut self, items: Vec<MISSION_ITEM_INT_DATA>) {
        self.mission = items;
        self.mission_id = self.mission_id.wrapping_add(1).max(1);
    }
}

impl Vehicle {
    /// MISSION_COUNT: an upload begins (the vehicle asks for item 0), or,
    /// for zero items, clears a mission at once; refused with a MISSION_ACK
    /// (and a STATUSTEXT saying why) for rally points, a fence of another
    /// length than the world's, too many items, or while another peer
    /// uploads.
    pub(super) fn on_mission_count(
        &mut self,
        peer: usize,
        c: &MISSION_COUNT_DATA,
        frame: &RawFrame<'_>,
        reply: &mut Datagram,
    ) {
        let addr = self.peers.get(peer).addr;
        let target = (frame.system_id, frame.component_id);
        // Another peer's upload, unless that peer is gone (forgotten).
        let busy = self
            .missions
            .upload
            .as_ref()
            .is_some_and(|u| u.addr != addr && self.peers.find(u.addr).is_some());
        let refusal = match c.mission_type {
            _ if busy => Some((
                MavMissionResult::MAV_MISSION_DENIED,
                "Upload refused: another is in progress".to_owned(),
            )),
            MavMissionType::MAV_MISSION_TYPE_RALLY if c.count > 0 => Some((
                MavMissionResult::MAV_MISSION_UNSUPPORTED,
                "Rally points are not supported".to_owned(),
            )),
            MavMissionType::MAV_MISSION_TYPE_FENCE if c.count != self.fence_len() => Some((
                MavMissionResult::MAV_MISSION_DENIED,
                format!(
                    "Fence refused: {} items, the world's has {}",
                    c.count,
                    self.fence_len()
                ),
            )),
            _ if c.count > MAX_MISSION_ITEMS => Some((
                MavMissionResult::MAV_MISSION_NO_SPACE,
                format!("Mission refused: more than {MAX_MISSION_ITEMS} items"),
            )),
            _ => None,
        };
        if let Some((result, why)) = refusal {
            self.statustext = Some((MavSeverity::MAV_SEVERITY_WARNING, why));
            self.mission_ack(peer, target, c.mission_type, result, reply);
            return;
        }
        if c.count == 0 {
            if c.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION {
                self.missions.replace(Vec::new());
            }
            self.mission_ack(
                peer,
                target,
                c.mission_type,
                MavMissionResult::MAV_MISSION_ACCEPTED,
                reply,
            );
            return;
        }
        self.missions.upload = Some(Upload {
            addr,
            target,
            mission_type: c.mission_type,
            count: c.count,
            items: Vec::with_capacity(usize::from(c.count)),
            asked_ms: self.time_ms,
            retries: 0,
        });
        self.ask_next_item(peer, reply);
    }

    /// MISSION_ITEM (legacy, degrees as floats) from an uploader: as
    /// MISSION_ITEM_INT.
    #[allow(
        deprecated,
        reason = "MISSION_ITEM: superseded by MISSION_ITEM_INT, still sent by older clients"
    )]
    pub(super) fn on_mission_item(
        &mut self,
        peer: usize,
        i: &MISSION_ITEM_DATA,
        frame: &RawFrame<'_>,
        reply: &mut Datagram,
    ) {
        let global = !matches!(
            i.frame,
            MavFrame::MAV_FRAME_LOCAL_NED | MavFrame::MAV_FRAME_MISSION
        );
        let int = |v: f32| match global {
            true => (f64::from(v) * 1e7)
                .round()
                .clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32,
            false => wire::fence_from_m(f64::from(v)),
        };
        let item = MISSION_ITEM_INT_DATA {
            param1: i.param1,
            param2: i.param2,
            param3: i.param3,
            param4: i.param4,
            x: int(i.x),
            y: int(i.y),
            z: i.z,
            seq: i.seq,
            command: i.command,
            target_system: i.target_system,
            target_component: i.target_component,
            frame: i.frame,
            current: i.current,
            autocontinue: i.autocontinue,
            mission_type: i.mission_type,
        };
        self.on_mission_item_int(peer, &item, frame, reply);
    }

    /// MISSION_ITEM_INT from an uploader: the item asked for is kept and
    /// the next asked for; after the last, the upload ends (a mission
    /// stored, a fence checked against the world's) with MISSION_ACK. An
    /// item sent again or out of turn is answered with the request for the
    /// one wanted.
    pub(super) fn on_mission_item_int(
        &mut self,
        peer: usize,
        item: &MISSION_ITEM_INT_DATA,
        _frame: &RawFrame<'_>,
        reply: &mut Datagram,
    ) {
        let addr = self.peers.get(peer).addr;
        let Some(up) = self.missions.upload.as_mut() else {
            self.counters.rx.ignored += 1;
            return;
        };
        if up.addr != addr || up.mission_type != item.mission_type {
            self.counters.rx.ignored += 1;
            return;
        }
        if usize::from(item.seq) == up.items.len() {
            up.items.push(item.clone());
            up.retries = 0;
        }
        if up.items.len() < usize::from(up.count) {
            self.ask_next_item(peer, reply);
            return;
        }
        let Some(up) = self.missions.upload.take() else {
            return;
        };
        let result = match up.mission_type {
            MavMissionType::MAV_MISSION_TYPE_FENCE => match self.fence_disagreement(&up.items) {
                None => MavMissionResult::MAV_MISSION_ACCEPTED,
                Some(k) => {
                    self.statustext = Some((
                        MavSeverity::MAV_SEVERITY_WARNING,
                        format!("Fence refused: item {k} is not the world's"),
                    ));
                    MavMissionResult::MAV_MISSION_DENIED
                }
            },
            _ => {
                self.missions.replace(up.items);
                MavMissionResult::MAV_MISSION_ACCEPTED
            }
        };
        self.mission_ack(peer, up.target, up.mission_type, result, reply);
    }

    /// MISSION_CLEAR_ALL: a mission is cleared; the world's fence cannot
    /// be (DENIED, said in a STATUSTEXT); there are no rally points.
    pub(super) fn on_mission_clear_all(
        &mut self,
        peer: usize,
        c: &MISSION_CLEAR_ALL_DATA,
        frame: &RawFrame<'_>,
        reply: &mut Datagram,
    ) {
        let result = match c.mission_type {
            MavMissionType::MAV_MISSION_TYPE_FENCE => {
                self.statustext = Some((
                    MavSeverity::MAV_SEVERITY_WARNING,
                    "Fence refused: the world's fence stays".into(),
                ));
                MavMissionResult::MAV_MISSION_DENIED
            }
            MavMissionType::MAV_MISSION_TYPE_MISSION | MavMissionType::MAV_MISSION_TYPE_ALL => {
                self.missions.replace(Vec::new());
                MavMissionResult::MAV_MISSION_ACCEPTED
            }
            _ => MavMissionResult::MAV_MISSION_ACCEPTED,
        };
        self.mission_ack(
            peer,
            (frame.system_id, frame.component_id),
            c.mission_type,
            result,
            reply,
        );
    }

    /// An upload's request for its next item, to `peer`.
    fn ask_next_item(&mut self, peer: usize, reply: &mut Datagram) {
        let Some(up) = self.missions.upload.as_mut() else {
            return;
        };
        up.asked_ms = self.time_ms;
        let req = MISSION_REQUEST_INT_DATA {
            seq: u16::try_from(up.items.len()).unwrap_or(u16::MAX),
            target_system: up.target.0,
            target_component: up.target.1,
            mission_type: up.mission_type,
        };
        self.reply_to(peer, &req, reply);
    }

    /// Each tick, to peer `peer`: the upload's request again when its
    /// answer is late; an upload whose client stays silent after
    /// [`UPLOAD_RETRIES`] requests is given up (MISSION_ACK OPERATION_CANCELLED).
    pub(super) fn upload_retry(&mut self, peer: usize, out: &mut Datagram) {
        let addr = self.peers.get(peer).addr;
        let Some(up) = self.missions.upload.as_mut() else {
            return;
        };
        if up.addr != addr || self.time_ms.saturating_sub(up.asked_ms) < UPLOAD_RETRY_MS {
            return;
        }
        up.retries += 1;
        if up.retries > UPLOAD_RETRIES {
            let (target, kind) = (up.target, up.mission_type);
            self.missions.upload = None;
            self.mission_ack(
                peer,
                target,
                kind,
                MavMissionResult::MAV_MISSION_OPERATION_CANCELLED,
                out,
            );
            return;
        }
        self.ask_next_item(peer, out);
    }

    /// MISSION_ACK to `peer`.
    fn mission_ack(
        &mut self,
        peer: usize,
        target: (u8, u8),
        mission_type: MavMissionType,
        result: MavMissionResult,
        reply: &mut Datagram,
    ) {
        let ack = MISSION_ACK_DATA {
            target_system: target.0,
            target_component: target.1,
            mavtype: result,
            mission_type,
            opaque_id: match (mission_type, result) {
                (
                    MavMissionType::MAV_MISSION_TYPE_MISSION,
                    MavMissionResult::MAV_MISSION_ACCEPTED,
                ) => self.missions.mission_id,
                (
                    MavMissionType::MAV_MISSION_TYPE_FENCE,
                    MavMissionResult::MAV_MISSION_ACCEPTED,
                ) => self.fence.id,
                _ => 0,
            },
        };
        self.reply_to(peer, &ack, reply);
    }

    /// The first of `items` that is not the world's fence item of its
    /// index, or `None` when the fence agrees: the same command, a place
    /// within [`FENCE_AGREEMENT_M`] in its own frame (a ground station's
    /// file keeps 10⁻⁶ degrees, about 0.1 m), the same height within it,
    /// and the same radius or vertex count within 1 cm.
    fn fence_disagreement(&self, items: &[MISSION_ITEM_INT_DATA]) -> Option<usize> {
        items.iter().enumerate().find_map(|(k, it)| {
            let global = it.frame != MavFrame::MAV_FRAME_LOCAL_NED;
            let Some(ours) = self.fence_item(it.seq, (0, 0), global, false) else {
                return Some(k);
            };
            let metres = |i: &MISSION_ITEM_INT_DATA| match global {
                true => self.origin.offset_m(i.x, i.y),
                false => [f64::from(wire::fence_m(i.x)), f64::from(wire::fence_m(i.y))],
            };
            let ([n0, e0], [n1, e1]) = (metres(it), metres(&ours));
            let same = it.command == ours.command
                && usize::from(it.seq) == k
                && (n0 - n1).hypot(e0 - e1) <= FENCE_AGREEMENT_M
                && f64::from((it.z - ours.z).abs()) <= FENCE_AGREEMENT_M
                && (it.param1 - ours.param1).abs() <= 0.01;
            (!same).then_some(k)
        })
    }

    /// MISSION_REQUEST_LIST: MISSION_COUNT, the fence's items and id for a
    /// fence, the uploaded mission's for a mission, none for rally points.
    pub(super) fn on_mission_request_list(
        &mut self,
        peer: usize,
        r: &MISSION_REQUEST_LIST_DATA,
        frame: &RawFrame<'_>,
        reply: &mut Datagram,
    ) {
        let count = match r.mission_type {
            MavMissionType::MAV_MISSION_TYPE_FENCE => self.fence_len(),
            MavMissionType::MAV_MISSION_TYPE_MISSION => {
                u16::try_from(self.missions.mission.len()).unwrap_or(u16::MAX)
            }
            _ => 0,
        };
        let mc = MISSION_COUNT_DATA {
            count,
            target_system: frame.system_id,
            target_component: frame.component_id,
            mission_type: r.mission_type,
            opaque_id: match r.mission_type {
                MavMissionType::MAV_MISSION_TYPE_FENCE => self.fence.id,
                MavMissionType::MAV_MISSION_TYPE_MISSION => self.missions.mission_id,
                _ => 0,
            },
        };
        self.reply_to(peer, &mc, reply);
    }

    /// MISSION_REQUEST_INT: fence item `seq` in the asker's frame, or
    /// MISSION_ACK with MAV_MISSION_INVALID_SEQUENCE for an item there is
    /// not.
    pub(super) fn on_mission_request_int(
        &mut self,
        peer: usize,
        r: &MISSION_REQUEST_INT_DATA,
        frame: &RawFrame<'_>,
        reply: &mut Datagram,
    ) {
        let kind = self.peers.get(peer).kind;
        // Local only to the firmware: a peer whose heartbeat has not come
        // yet is served as PX4 serves everyone, so that a ground station
        // asking at once never gets a fence of two frames.
        let global = self.cfg.fence_frames == FenceFrames::Global || kind != PeerKind::Onboard;
        let item = match r.mission_type {
            MavMissionType::MAV_MISSION_TYPE_FENCE => {
                let target = (frame.system_id, frame.component_id);
                self.fence_item(r.seq, target, global, kind == PeerKind::Onboard)
            }
            MavMissionType::MAV_MISSION_TYPE_MISSION => self
                .missions
                .mission
                .get(usize::from(r.seq))
                .map(|i| MISSION_ITEM_INT_DATA {
                    target_system: frame.system_id,
                    target_component: frame.component_id,
                    ..i.clone()
                }),
            _ => None,
        };
        match item {
            Some(item) => {
                self.counters.fence_items_served += 1;
                self.reply_to(peer, &item, reply);
            }
            None => {
                let nack = MISSION_ACK_DATA {
                    target_system: frame.system_id,
                    target_component: frame.component_id,
                    mavtype: MavMissionResult::MAV_MISSION_INVALID_SEQUENCE,
                    mission_type: r.mission_type,
                    opaque_id: 0,
                };
                self.reply_to(peer, &nack, reply);
            }
        }
    }

    /// The tick's `TRK_MOVES` arrays (DEBUG_FLOAT_ARRAY, [`wire::MOVES_ARRAY_NAME`]):
    /// the moving buildings' centres now, in fence order, [`wire::MOVES_PER_ARRAY`]
    /// to an array; none when nothing moves.
    pub(super) fn moving_positions(&self) -> Vec<DEBUG_FLOAT_ARRAY_DATA> {
        let moving: Vec<[f32; 2]> = self
            .world
            .layout()
            .iter()
            .zip(self.world.obstacles())
            .filter(|(o, _)| o.is_dynamic())
            .map(|(_, c)| [wire::quantize_m(c.center.y), wire::quantize_m(c.center.x)])
            .collect();
        moving
            .chunks(wire::MOVES_PER_ARRAY)
            .enumerate()
            .map(|(k, chunk)| {
                let mut data = [0.0f32; 2 * wire::MOVES_PER_ARRAY];
                for (pair, ne) in data.chunks_exact_mut(2).zip(chunk) {
                    pair.copy_from_slice(ne);
                }
                DEBUG_FLOAT_ARRAY_DATA {
                    time_usec: u64::from(self.time_ms) * 1000,
                    array_id: u16::try_from(k * wire::MOVES_PER_ARRAY).unwrap_or(u16::MAX),
                    name: wire::MOVES_ARRAY_NAME.into(),
                    data,
                }
            })
            .collect()
    }

    /// Fence items: the arena's four corners as an inclusion polygon, then
    /// one circular exclusion per cylinder, then each building over a
    /// polygon as its exclusion polygon's vertices. SITL refuses a scenario
    /// whose fence would not fit in a `u16` (`tools`' `sitl` checks).
    fn fence_len(&self) -> u16 {
        let prisms = &self.world.scenario().prisms;
        let vertices: usize = prisms.as_slice().iter().map(|p| p.outline().len()).sum();
        u16::try_from(4 + self.world.obstacles().len() + vertices).unwrap_or(u16::MAX)
    }

    /// Fence item `seq`, in the local frame (x, y: metres × 10⁴; z: −height)
    /// or, with `global`, as latitude and longitude (degE7) with the height
    /// above home in z (MAV_FRAME_GLOBAL_RELATIVE_ALT). With `mark_moving`
    /// (an onboard peer, which gets the tick's `TRK_MOVES`), a building that
    /// moves says so in `param2`; ground stations get the command's reserved
    /// zero.
    fn fence_item(
        &self,
        seq: u16,
        target: (u8, u8),
        global: bool,
        mark_moving: bool,
    ) -> Option<MISSION_ITEM_INT_DATA> {
        // This episode's arena: a scenario family draws one per episode.
        let side = self.world.scenario().side_m;
        let corners = [(0.0, 0.0), (side, 0.0), (side, side), (0.0, side)];
        let (command, x_east, y_north, param1, height, moving) = match usize::from(seq) {
            i @ 0..=3 => (
                MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                corners[i].0,
                corners[i].1,
                4.0,
                0.0,
                false,
            ),
            i if i - 4 < self.world.obstacles().len() => {
                let c = self.world.obstacles().get(i - 4)?;
                let moving = self
                    .world
                    .layout()
                    .get(i - 4)
                    .is_some_and(|o| o.is_dynamic());
                (
                    MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
                    c.center.x,
                    c.center.y,
                    c.radius_m as f32,
                    c.height_m as f32,
                    moving,
                )
            }
            i => {
                // The building whose outline holds vertex `j` of them all.
                let mut j = i - 4 - self.world.obstacles().len();
                let prisms = self.world.scenario().prisms.as_slice();
                let prism = prisms.iter().find(|p| {
                    let here = j < p.outline().len();
                    if !here {
                        j -= p.outline().len();
                    }
                    here
                })?;
                let v = prism.outline()[j];
                (
                    MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
                    v.x,
                    v.y,
                    prism.outline().len() as f32,
                    prism.height_m() as f32,
                    false,
                )
            }
        };
        let (x, y, z, item_frame) = if global {
            let [lat, lon] = self.origin.place_e7(y_north, x_east);
            (lat, lon, height, MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT)
        } else {
            // NED z is down: the top of the building is at z = -height.
            (
                wire::fence_from_m(y_north),
                wire::fence_from_m(x_east),
                -height,
                MavFrame::MAV_FRAME_LOCAL_NED,
            )
        };
        Some(MISSION_ITEM_INT_DATA {
            param1,
            param2: if moving && mark_moving {
                wire::MOVING_ITEM_PARAM2
            } else {
                0.0
            },
            param3: 0.0,
            param4: 0.0,
            x,
            y,
            z,
            seq,
            command,
            target_system: target.0,
            target_component: target.1,
            frame: item_frame,
            current: 0,
            autocontinue: 0,
            mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::harness::*;
    use runtime::link::mavlink::dialects::common::{MavMessage, MavType};
    use world::Scenario;

    #[test]
    fn a_ground_station_gets_the_fence_in_latitude_and_longitude() {
        let mut b = Harness::new(false);
        b.hello(GCS, MavType::MAV_TYPE_GCS);
        b.hello(FIRMWARE, MavType::MAV_TYPE_ONBOARD_CONTROLLER);
        let req = runtime::link::mavlink::dialects::common::MISSION_REQUEST_INT_DATA {
            seq: 4,
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
        };
        let local = b.send(FIRMWARE, &req);
        let global = b.send(GCS, &req);
        let (MavMessage::MISSION_ITEM_INT(l), MavMessage::MISSION_ITEM_INT(g)) =
            (&local[0], &global[0])
        else {
            panic!("{local:?} {global:?}")
        };
        assert_eq!(l.frame, MavFrame::MAV_FRAME_LOCAL_NED);
        assert_eq!(g.frame, MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT);
        // paper-n3's first building: 50 m north and east, 45 m high.
        let [north, east] = b.v.origin.offset_m(g.x, g.y);
        assert!(
            (north - 50.0).abs() < 0.006 && (east - 50.0).abs() < 0.006,
            "{north} {east}"
        );
        assert_eq!((l.x, l.y, l.z, g.z), (500_000, 500_000, -45.0, 45.0));
    }

    /// Buildings that move keep the fence: its id holds for the episode,
    /// the firmware's items mark them, and every tick tells it (and only
    /// it) where they are, on the fence's grid.
    #[test]
    fn moving_buildings_keep_the_fence_and_send_their_positions() {
        let mut b = Harness::flying_as(Scenario::load("urban-hard").unwrap(), false);
        b.hello(GCS, MavType::MAV_TYPE_GCS);
        b.hello(FIRMWARE, MavType::MAV_TYPE_ONBOARD_CONTROLLER);
        let moving: Vec<usize> = (0..b.v.world.layout().len())
            .filter(|&i| b.v.world.layout()[i].is_dynamic())
            .collect();
        assert!(!moving.is_empty(), "urban-hard has moving buildings");
        let item = |b: &mut Harness, port, seq: usize| {
            let req = MISSION_REQUEST_INT_DATA {
                seq: seq as u16 + 4,
                target_system: 1,
                target_component: 1,
                mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
            };
            match b.send(port, &req).first() {
                Some(MavMessage::MISSION_ITEM_INT(i)) => i.param2,
                other => panic!("{other:?}"),
            }
        };
        for i in 0..b.v.world.layout().len() {
            let mark = if moving.contains(&i) {
                wire::MOVING_ITEM_PARAM2
            } else {
                0.0
            };
            assert_eq!(item(&mut b, FIRMWARE, i), mark, "item {i}");
            assert_eq!(item(&mut b, GCS, i), 0.0, "item {i} to a ground station");
        }
        let id = b.v.fence.id;
        for _ in 0..5 {
            for (to, msgs) in b.tick() {
                let arrays: Vec<_> = msgs
                    .iter()
                    .filter_map(|m| match m {
                        MavMessage::DEBUG_FLOAT_ARRAY(a) => Some(a.clone()),
                        _ => None,
                    })
                    .collect();
                if to != addr(FIRMWARE) {
                    assert!(arrays.is_empty(), "only the firmware gets the moves");
                    continue;
                }
                let [a] = &arrays[..] else {
                    panic!("{arrays:?}")
                };
                assert_eq!(a.name.to_str(), Ok(wire::MOVES_ARRAY_NAME));
                assert_eq!(
                    (a.array_id, a.time_usec),
                    (0, u64::from(b.v.time_ms) * 1000)
                );
                for (j, &i) in moving.iter().enumerate() {
                    let c = b.v.world.obstacles()[i].center;
                    let want = [wire::quantize_m(c.y), wire::quantize_m(c.x)];
                    assert_eq!(a.data[2 * j..2 * j + 2], want, "building {i}");
                }
            }
        }
        assert_eq!(b.v.fence.id, id, "the fence outlives the moves");
    }

    fn count(n: u16, kind: MavMissionType) -> MISSION_COUNT_DATA {
        MISSION_COUNT_DATA {
            count: n,
            target_system: 1,
            target_component: 1,
            mission_type: kind,
            opaque_id: 0,
        }
    }

    fn waypoint(seq: u16) -> MISSION_ITEM_INT_DATA {
        MISSION_ITEM_INT_DATA {
            param1: 0.0,
            param2: 0.0,
            param3: 0.0,
            param4: 0.0,
            x: 473_977_000 + i32::from(seq) * 100,
            y: 85_456_000,
            z: 20.0,
            seq,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            target_system: 1,
            target_component: 1,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            current: 0,
            autocontinue: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        }
    }

    fn ack(r: &[MavMessage]) -> Option<MavMissionResult> {
        r.iter().find_map(|m| match m {
            MavMessage::MISSION_ACK(a) => Some(a.mavtype),
            _ => None,
        })
    }

    fn asked(r: &[MavMessage]) -> Option<u16> {
        r.iter().find_map(|m| match m {
            MavMessage::MISSION_REQUEST_INT(q) => Some(q.seq),
            _ => None,
        })
    }

    /// A mission goes up item by item and comes back down as it went.
    #[test]
    fn a_mission_uploads_and_downloads_again() {
        let mut b = Harness::new(false);
        b.hello(GCS, MavType::MAV_TYPE_GCS);
        let mission = MavMissionType::MAV_MISSION_TYPE_MISSION;
        assert_eq!(asked(&b.send(GCS, &count(3, mission))), Some(0));
        assert_eq!(asked(&b.send(GCS, &waypoint(0))), Some(1));
        // The same item again: the vehicle asks for the one it wants.
        assert_eq!(asked(&b.send(GCS, &waypoint(0))), Some(1));
        assert_eq!(asked(&b.send(GCS, &waypoint(1))), Some(2));
        assert_eq!(
            ack(&b.send(GCS, &waypoint(2))),
            Some(MavMissionResult::MAV_MISSION_ACCEPTED)
        );
        assert_eq!(b.v.mission_current().total, 3);
        let list = MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: mission,
        };
        assert!(matches!(&b.send(GCS, &list)[..], [MavMessage::MISSION_COUNT(c)] if c.count == 3));
        for seq in 0..3 {
            let req = MISSION_REQUEST_INT_DATA {
                seq,
                target_system: 1,
                target_component: 1,
                mission_type: mission,
            };
            let r = b.send(GCS, &req);
            assert!(
                matches!(&r[..], [MavMessage::MISSION_ITEM_INT(i)] if i.x == waypoint(seq).x),
                "{r:?}"
            );
        }
        // Rally points are not kept.
        let rally = count(1, MavMissionType::MAV_MISSION_TYPE_RALLY);
        assert_eq!(
            ack(&b.send(GCS, &rally)),
            Some(MavMissionResult::MAV_MISSION_UNSUPPORTED)
        );
    }

    /// The world's fence, downloaded and sent back, is accepted; a fence
    /// with one building moved is refused, naming the item.
    #[test]
    fn an_uploaded_fence_must_be_the_worlds() {
        let mut b = Harness::new(false);
        b.hello(GCS, MavType::MAV_TYPE_GCS);
        let fence = MavMissionType::MAV_MISSION_TYPE_FENCE;
        let n = b.v.fence_len();
        let items: Vec<MISSION_ITEM_INT_DATA> = (0..n)
            .map(|seq| {
                let req = MISSION_REQUEST_INT_DATA {
                    seq,
                    target_system: 1,
                    target_component: 1,
                    mission_type: fence,
                };
                match b.send(GCS, &req).remove(0) {
                    MavMessage::MISSION_ITEM_INT(i) => i,
                    other => panic!("{other:?}"),
                }
            })
            .collect();
        for moved in [None, Some(5)] {
            assert_eq!(asked(&b.send(GCS, &count(n, fence))), Some(0));
            let mut last = Vec::new();
            for (k, item) in items.iter().enumerate() {
                let mut item = MISSION_ITEM_INT_DATA {
                    target_system: 1,
                    target_component: 1,
                    ..item.clone()
                };
                if moved == Some(k) {
                    item.x += 1000;
                }
                last = b.send(GCS, &item);
            }
            let want = match moved {
                None => MavMissionResult::MAV_MISSION_ACCEPTED,
                Some(_) => MavMissionResult::MAV_MISSION_DENIED,
            };
            assert_eq!(ack(&last), Some(want));
        }
        let texts: Vec<String> = b.tick()[0]
            .1
            .iter()
            .filter_map(|m| match m {
                MavMessage::STATUSTEXT(s) => s.text.to_str().ok().map(str::to_owned),
                _ => None,
            })
            .collect();
        assert_eq!(texts, ["Fence refused: item 5 is not the world's"]);
        assert_eq!(
            ack(&b.send(GCS, &count(2, fence))),
            Some(MavMissionResult::MAV_MISSION_DENIED)
        );
    }

    /// An unanswered request goes out again with the telemetry, and an
    /// upload whose client stays silent is given up.
    #[test]
    fn an_upload_asks_again_then_gives_up() {
        let mut b = Harness::new(false);
        b.hello(GCS, MavType::MAV_TYPE_GCS);
        b.send(GCS, &count(2, MavMissionType::MAV_MISSION_TYPE_MISSION));
        let mut asked_again = 0;
        let mut cancelled = false;
        for _ in 0..(UPLOAD_RETRY_MS / 100 + 1) * (UPLOAD_RETRIES + 2) {
            // Still there (a peer silent for long is forgotten), but mute.
            b.hello(GCS, MavType::MAV_TYPE_GCS);
            let out = b.tick();
            asked_again += usize::from(asked(&out[0].1) == Some(0));
            cancelled |= ack(&out[0].1) == Some(MavMissionResult::MAV_MISSION_OPERATION_CANCELLED);
        }
        assert_eq!(asked_again, UPLOAD_RETRIES as usize);
        assert!(cancelled);
        assert!(b.v.missions.upload.is_none());
    }
}
