//! The fence, served over MAVLink's mission protocol (MISSION_REQUEST_LIST,
//! then MISSION_REQUEST_INT per item, for MAV_MISSION_TYPE_FENCE): the
//! arena's four corners as an inclusion polygon, then one circular
//! exclusion per building, in the local frame to the firmware and in
//! latitude and longitude to ground stations ([`FenceFrames`]).
//!
//! The fence's own state is its id ([`Fence`]): it changes whenever the map
//! does (a new episode, or buildings that move every tick), and every peer
//! sees it in MISSION_CURRENT, in MISSION_COUNT's `opaque_id` and in the
//! tick's `TRK_FENCE` stamp, so that it knows when to download again.
//!
//! [`FenceFrames`]: super::FenceFrames

use runtime::link::mavlink::dialects::common::{
    MavCmd, MavFrame, MavMissionResult, MavMissionType, MISSION_ACK_DATA, MISSION_COUNT_DATA,
    MISSION_ITEM_INT_DATA, MISSION_REQUEST_INT_DATA, MISSION_REQUEST_LIST_DATA,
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

impl Vehicle {
    /// MISSION_REQUEST_LIST: MISSION_COUNT, the fence's items and id for a
    /// fence, none for another mission type.
    pub(super) fn on_mission_request_list(
        &mut self,
        peer: usize,
        r: &MISSION_REQUEST_LIST_DATA,
        frame: &RawFrame<'_>,
        reply: &mut Datagram,
    ) {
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
                self.fence.id
            } else {
                0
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
        let global = self.cfg.fence_frames == FenceFrames::Global
            || self.peers.get(peer).kind == PeerKind::GroundStation;
        let item = (r.mission_type == MavMissionType::MAV_MISSION_TYPE_FENCE)
            .then(|| self.fence_item(r.seq, frame, global))
            .flatten();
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

    /// Fence items: the arena's four corners as an inclusion polygon, then
    /// one circular exclusion per building.
    fn fence_len(&self) -> u16 {
        u16::try_from(4 + self.world.obstacles().len()).unwrap_or(u16::MAX)
    }

    /// Fence item `seq`, in the local frame (x, y: metres × 10⁴; z: −height)
    /// or, with `global`, as latitude and longitude (degE7) with the height
    /// above home in z (MAV_FRAME_GLOBAL_RELATIVE_ALT).
    fn fence_item(
        &self,
        seq: u16,
        frame: &RawFrame<'_>,
        global: bool,
    ) -> Option<MISSION_ITEM_INT_DATA> {
        // This episode's arena: a scenario family draws one per episode.
        let side = self.world.scenario().side_m;
        let corners = [(0.0, 0.0), (side, 0.0), (side, side), (0.0, side)];
        let (command, x_east, y_north, param1, height) = match usize::from(seq) {
            i @ 0..=3 => (
                MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                corners[i].0,
                corners[i].1,
                4.0,
                0.0,
            ),
            i => {
                let c = self.world.obstacles().get(i - 4)?;
                (
                    MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
                    c.center.x,
                    c.center.y,
                    c.radius_m as f32,
                    c.height_m as f32,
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
            param2: 0.0,
            param3: 0.0,
            param4: 0.0,
            x,
            y,
            z,
            seq,
            command,
            target_system: frame.system_id,
            target_component: frame.component_id,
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

    #[test]
    fn a_ground_station_gets_the_fence_in_latitude_and_longitude() {
        let mut b = Bench::new(false);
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
}
