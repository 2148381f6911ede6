//! The fence, served over MAVLink's mission protocol (MISSION_REQUEST_LIST,
//! then MISSION_REQUEST_INT per item, for MAV_MISSION_TYPE_FENCE): the
//! arena's four corners as an inclusion polygon, then one circular
//! exclusion per building, in the local frame to the firmware and in
//! latitude and longitude to ground stations ([`FenceFrames`]).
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

use runtime::link::mavlink::dialects::common::{
    MavCmd, MavFrame, MavMissionResult, MavMissionType, DEBUG_FLOAT_ARRAY_DATA, MISSION_ACK_DATA,
    MISSION_COUNT_DATA, MISSION_ITEM_INT_DATA, MISSION_REQUEST_INT_DATA, MISSION_REQUEST_LIST_DATA,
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
        let kind = self.peers.get(peer).kind;
        let global =
            self.cfg.fence_frames == FenceFrames::Global || kind == PeerKind::GroundStation;
        let item = (r.mission_type == MavMissionType::MAV_MISSION_TYPE_FENCE)
            .then(|| self.fence_item(r.seq, frame, global, kind == PeerKind::Onboard))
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
    /// one circular exclusion per building.
    fn fence_len(&self) -> u16 {
        u16::try_from(4 + self.world.obstacles().len()).unwrap_or(u16::MAX)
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
        frame: &RawFrame<'_>,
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
            i => {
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
}
