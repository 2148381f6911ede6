//! The fence download client: the mission protocol's download of the
//! vehicle's fence (MAV_MISSION_TYPE_FENCE), which becomes the obstacle
//! [`Map`] the agent flies in.
//!
//! A download asks for the list (MISSION_REQUEST_LIST, #43), is told its
//! length (MISSION_COUNT, #44), asks for each item in turn
//! (MISSION_REQUEST_INT, #51, answered by MISSION_ITEM_INT, #73) and
//! acknowledges the whole (MISSION_ACK, #47, with the count's `opaque_id`).
//! An unanswered request is sent again every `retry_ms`; a duplicate or
//! late item is ignored; a MISSION_ACK error from the vehicle (the fence
//! changed, it was busy) starts the download again.
//!
//! The arena is the inclusion polygon's bounding box; every circular
//! exclusion is a building. Items in the local NED frame are placed as
//! they are; items in a global frame are placed through the home position
//! (HOME_POSITION, #242), which the client keeps, and which it reports
//! [`FenceEvent::NeedsHome`] for until it has it. A fence it cannot use
//! (too many items, a frame it cannot place, a circle that cannot be one)
//! is refused with a NAK to the vehicle and [`FenceEvent::Refused`]. How
//! long a download may take is the firmware's (the set-up timeout of its
//! fence phase; a download while tracking has none).
//!
//! Buildings that move are not downloaded again each tick. Their items are
//! marked ([`wire::MOVING_ITEM_PARAM2`]), the [`Map`] remembers which of
//! its obstacles they are, and each tick the vehicle sends where they are
//! now ([`Moves`], DEBUG_FLOAT_ARRAY `TRK_MOVES`): the map's positions are
//! replaced by the tick's ([`Map::obstacles_at`]), and a tick is answered
//! only once its moves have arrived ([`Map::moves_ready`]).

use mavlink::dialects::common::{
    MavCmd, MavFrame, MavMissionResult, MavMissionType, DEBUG_FLOAT_ARRAY_DATA, HOME_POSITION_DATA,
    MISSION_ACK_DATA, MISSION_COUNT_DATA, MISSION_ITEM_INT_DATA, MISSION_REQUEST_INT_DATA,
    MISSION_REQUEST_LIST_DATA,
};

use crate::limits::{MAX_FENCE_ITEMS, MAX_OBSTACLES};
use crate::link::firmware::{FirmwareCounters, Outbox, Port, SetupFailure};
use crate::link::wire;
use crate::perception::{Arena, Obstacle};

/// Largest fence circle accepted, metres of radius.
pub(crate) const MAX_FENCE_RADIUS_M: f32 = 10_000.0;
/// Height given to a global-frame exclusion circle without a height (PX4's
/// fences have none): a no-fly column.
pub(crate) const NO_FLY_HEIGHT_M: f32 = 10_000.0;

/// What a download tells the firmware.
#[derive(Clone, Debug)]
#[allow(
    clippy::large_enum_variant,
    reason = "no allocator to box the map in, and the event is consumed at once, never stored"
)]
pub(crate) enum FenceEvent {
    /// The download is complete (and acknowledged): the vehicle's map.
    Done(Map),
    /// A global-frame item came before the home position: the firmware
    /// should ask for HOME_POSITION; the retry asks for the item again.
    NeedsHome,
    /// The fence cannot be used: the vehicle got a NAK, the download ended.
    Refused(SetupFailure),
}

/// The obstacle map a download produced.
#[derive(Clone, Debug)]
pub(crate) struct Map {
    /// The fence's id (MISSION_COUNT.opaque_id), which the vehicle stamps
    /// ticks and MISSION_CURRENT with: the map is current while they match.
    pub(crate) fence_id: u32,
    /// The inclusion polygon's bounding box.
    pub(crate) arena: Arena,
    /// Whether the fence had an inclusion polygon (else `arena` is the
    /// runtime's degenerate one and bounds nothing).
    pub(crate) bounded: bool,
    /// The exclusion circles, the first [`MAX_OBSTACLES`] of them.
    pub(crate) obstacles: heapless::Vec<Obstacle, MAX_OBSTACLES>,
    /// Which of `obstacles` move, by index, in fence order: the `j`-th is
    /// the `j`-th centre of each tick's [`Moves`].
    pub(crate) moving: heapless::Vec<u8, MAX_OBSTACLES>,
}

impl Map {
    /// Whether the tick at `time_ms` can be flown on this map: nothing
    /// moves, or that tick's moves have arrived with a centre for every
    /// building that does.
    pub(crate) fn moves_ready(&self, moves: Option<&Moves>, time_ms: u32) -> bool {
        self.moving.is_empty()
            || moves.is_some_and(|m| m.time_ms == time_ms && m.centres.len() >= self.moving.len())
    }

    /// The obstacles, each moving one at its centre in `moves` (as
    /// downloaded where `moves` has none for it).
    pub(crate) fn obstacles_at(
        &self,
        moves: Option<&Moves>,
    ) -> heapless::Vec<Obstacle, MAX_OBSTACLES> {
        let mut obstacles = self.obstacles.clone();
        if let Some(m) = moves {
            for (&i, centre) in self.moving.iter().zip(&m.centres) {
                if let Some(o) = obstacles.get_mut(usize::from(i)) {
                    o.center_m = *centre;
                }
            }
        }
        obstacles
    }
}

/// Where the moving buildings are at one tick: the first
/// [`MAX_OBSTACLES`] centres of a `TRK_MOVES` array with `array_id` 0 (the
/// ones a map can hold: its moving obstacles come first in fence order).
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Moves {
    /// The tick's boot time, ms.
    pub(crate) time_ms: u32,
    /// Centres, world frame (east, north), metres.
    pub(crate) centres: heapless::Vec<[f32; 2], MAX_OBSTACLES>,
}

impl Moves {
    /// The moves a DEBUG_FLOAT_ARRAY carries: `None` for another array
    /// than the first, `Err` for a centre that cannot be a place
    /// (non-finite, or beyond `max_abs_m`).
    pub(crate) fn parse(a: &DEBUG_FLOAT_ARRAY_DATA, max_abs_m: f32) -> Result<Option<Moves>, ()> {
        if a.array_id != 0 {
            return Ok(None);
        }
        let mut centres = heapless::Vec::new();
        for pair in a.data.chunks_exact(2).take(MAX_OBSTACLES) {
            let [north, east] = [pair[0], pair[1]];
            if !(north.is_finite() && east.is_finite())
                || north.abs() > max_abs_m
                || east.abs() > max_abs_m
            {
                return Err(());
            }
            // Cannot fail: at most MAX_OBSTACLES pairs are taken.
            let _ = centres.push([east, north]);
        }
        Ok(Some(Moves {
            time_ms: (a.time_usec / 1000).min(u64::from(u32::MAX)) as u32,
            centres,
        }))
    }
}

/// The home position: its geodetic place and where it is in the local frame.
#[derive(Clone, Copy, Debug)]
struct Home {
    lat_e7: i32,
    lon_e7: i32,
    /// World frame (east, north), metres.
    local_m: [f32; 2],
}

impl Home {
    /// A global (degE7) place in the world frame (east, north), metres.
    fn local(&self, lat_e7: i32, lon_e7: i32) -> [f32; 2] {
        let about_home = wire::geo::Origin {
            lat_e7: self.lat_e7,
            lon_e7: self.lon_e7,
        };
        let [north, east] = about_home.offset_m(lat_e7, lon_e7);
        [
            self.local_m[0] + east as f32,
            self.local_m[1] + north as f32,
        ]
    }
}

/// A download in progress, and the map it is building.
#[derive(Clone, Debug)]
struct Download {
    /// `None` until MISSION_COUNT arrives.
    count: Option<u16>,
    next: u16,
    opaque_id: u32,
    /// When the last request went out: `retry_ms` counts from here.
    sent_ms: u64,
    arena_min: [f32; 2],
    arena_max: [f32; 2],
    vertices: u16,
    obstacles: heapless::Vec<Obstacle, MAX_OBSTACLES>,
    moving: heapless::Vec<u8, MAX_OBSTACLES>,
}

impl Download {
    fn new(now_ms: u64) -> Download {
        Download {
            count: None,
            next: 0,
            opaque_id: 0,
            sent_ms: now_ms,
            arena_min: [f32::INFINITY; 2],
            arena_max: [f32::NEG_INFINITY; 2],
            vertices: 0,
            obstacles: heapless::Vec::new(),
            moving: heapless::Vec::new(),
        }
    }
}

/// The download in progress, if any, and the home position it places
/// global items with.
#[derive(Clone, Debug)]
pub(crate) struct FenceClient {
    download: Option<Download>,
    home: Option<Home>,
}

impl FenceClient {
    /// A client with no download and no home position.
    pub(crate) fn new() -> FenceClient {
        FenceClient {
            download: None,
            home: None,
        }
    }

    /// Whether a download is in progress.
    pub(crate) fn downloading(&self) -> bool {
        self.download.is_some()
    }

    /// Starts a download from scratch (replacing any in progress).
    pub(crate) fn start(&mut self, now_ms: u64, port: &mut Port, out: &mut Outbox) {
        self.download = Some(Download::new(now_ms));
        self.request(now_ms, port, out);
    }

    /// Drops the download in progress (the firmware stopped); the home
    /// position stays.
    pub(crate) fn cancel(&mut self) {
        self.download = None;
    }

    /// Lets time pass: an unanswered request goes out again after `retry_ms`.
    pub(crate) fn poll(&mut self, now_ms: u64, retry_ms: u64, port: &mut Port, out: &mut Outbox) {
        if let Some(d) = &self.download {
            if now_ms.saturating_sub(d.sent_ms) >= retry_ms {
                port.counters.retries += 1;
                self.request(now_ms, port, out);
            }
        }
    }

    /// A HOME_POSITION: kept if it can be a place.
    pub(crate) fn on_home(&mut self, h: &HOME_POSITION_DATA, counters: &mut FirmwareCounters) {
        if !(h.x.is_finite() && h.y.is_finite()) || h.latitude.abs() > 900_000_000 {
            counters.rx.ignored += 1;
            return;
        }
        self.home = Some(Home {
            lat_e7: h.latitude,
            lon_e7: h.longitude,
            local_m: [h.y, h.x],
        });
    }

    /// A MISSION_COUNT for the firmware: the download's length.
    pub(crate) fn on_count(
        &mut self,
        now_ms: u64,
        c: &MISSION_COUNT_DATA,
        port: &mut Port,
        out: &mut Outbox,
    ) -> Option<FenceEvent> {
        let Some(d) = self.download.as_mut() else {
            port.counters.rx.ignored += 1;
            return None;
        };
        if c.mission_type != MavMissionType::MAV_MISSION_TYPE_FENCE || d.count.is_some() {
            port.counters.rx.ignored += 1;
            return None;
        }
        if usize::from(c.count) > MAX_FENCE_ITEMS {
            let why = SetupFailure::FenceTooLarge {
                count: c.count,
                max: MAX_FENCE_ITEMS as u16,
            };
            return Some(self.refuse(MavMissionResult::MAV_MISSION_NO_SPACE, why, port, out));
        }
        d.count = Some(c.count);
        d.opaque_id = c.opaque_id;
        if c.count == 0 {
            self.finish(port, out)
        } else {
            self.request(now_ms, port, out);
            None
        }
    }

    /// A MISSION_ITEM_INT for the firmware: the next item, placed and kept,
    /// or (a duplicate, a late answer to a retried request) ignored.
    pub(crate) fn on_item(
        &mut self,
        now_ms: u64,
        item: &MISSION_ITEM_INT_DATA,
        port: &mut Port,
        out: &mut Outbox,
    ) -> Option<FenceEvent> {
        let Some(d) = self.download.as_ref() else {
            port.counters.rx.ignored += 1;
            return None;
        };
        let expected = d.count.is_some() && item.seq == d.next;
        if item.mission_type != MavMissionType::MAV_MISSION_TYPE_FENCE || !expected {
            // A duplicate or a late answer to a retried request.
            port.counters.rx.ignored += 1;
            return None;
        }
        // Where the item is, world frame (east, north), and a circle's height.
        // The `_INT` frames are superseded but still what older autopilots send.
        #[allow(deprecated)]
        let global = matches!(
            item.frame,
            MavFrame::MAV_FRAME_GLOBAL
                | MavFrame::MAV_FRAME_GLOBAL_INT
                | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT
                | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        );
        let (place, height) = if item.frame == MavFrame::MAV_FRAME_LOCAL_NED {
            // NED z is down: the top of the building is at -z.
            ([wire::fence_m(item.y), wire::fence_m(item.x)], -item.z)
        } else if global {
            let Some(home) = self.home else {
                // Wait for the home position (which the firmware asks for);
                // the retry asks for the item again.
                return Some(FenceEvent::NeedsHome);
            };
            let height = if item.z > 0.0 && item.frame != MavFrame::MAV_FRAME_GLOBAL {
                item.z
            } else {
                NO_FLY_HEIGHT_M
            };
            (home.local(item.x, item.y), height)
        } else {
            let why = SetupFailure::FenceFrame {
                seq: item.seq,
                frame: item.frame as u8,
            };
            let nak = MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME;
            return Some(self.refuse(nak, why, port, out));
        };
        let d = self.download.as_mut()?;
        match item.command {
            MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION => {
                d.vertices += 1;
                d.arena_min = [d.arena_min[0].min(place[0]), d.arena_min[1].min(place[1])];
                d.arena_max = [d.arena_max[0].max(place[0]), d.arena_max[1].max(place[1])];
            }
            MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION => {
                let r = item.param1;
                if !(r > 0.0 && r <= MAX_FENCE_RADIUS_M && height.is_finite()) {
                    let why = SetupFailure::FenceItem { seq: item.seq };
                    let nak = MavMissionResult::MAV_MISSION_INVALID_PARAM1;
                    return Some(self.refuse(nak, why, port, out));
                }
                let obstacle = Obstacle::new(place[0], place[1], r, height);
                let index = d.obstacles.len() as u8;
                if d.obstacles.push(obstacle).is_err() {
                    port.counters.fence_items_dropped += 1;
                } else if item.param2 == wire::MOVING_ITEM_PARAM2 {
                    // Cannot fail: there are no more moving than obstacles.
                    let _ = d.moving.push(index);
                }
            }
            _ => port.counters.rx.ignored += 1,
        }
        d.next += 1;
        if Some(d.next) == d.count {
            self.finish(port, out)
        } else {
            self.request(now_ms, port, out);
            None
        }
    }

    /// A MISSION_ACK for the firmware: an error from the vehicle during a
    /// download starts it again (the set-up timeout bounds how long);
    /// anything else is ignored.
    pub(crate) fn on_ack(
        &mut self,
        now_ms: u64,
        a: &MISSION_ACK_DATA,
        port: &mut Port,
        out: &mut Outbox,
    ) {
        if a.mission_type != MavMissionType::MAV_MISSION_TYPE_FENCE
            || a.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED
            || !self.downloading()
        {
            port.counters.rx.ignored += 1;
            return;
        }
        // The vehicle ended the download (the fence changed, it was busy):
        // start again.
        port.counters.mission_errors += 1;
        self.start(now_ms, port, out);
    }

    /// Sends the download's next request: the list, or the next item.
    fn request(&mut self, now_ms: u64, port: &mut Port, out: &mut Outbox) {
        let Some(d) = self.download.as_mut() else {
            return;
        };
        d.sent_ms = now_ms;
        match d.count {
            None => {
                let req = MISSION_REQUEST_LIST_DATA {
                    target_system: wire::VEHICLE_SYSTEM,
                    target_component: wire::AUTOPILOT_COMPONENT,
                    mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
                };
                port.send(&req, out);
            }
            Some(_) => {
                let req = MISSION_REQUEST_INT_DATA {
                    seq: d.next,
                    target_system: wire::VEHICLE_SYSTEM,
                    target_component: wire::AUTOPILOT_COMPONENT,
                    mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
                };
                port.send(&req, out);
            }
        }
    }

    /// Ends a download the firmware cannot use: a NAK to the vehicle, and
    /// no flight on a map it does not have.
    fn refuse(
        &mut self,
        result: MavMissionResult,
        why: SetupFailure,
        port: &mut Port,
        out: &mut Outbox,
    ) -> FenceEvent {
        send_ack(result, 0, port, out);
        self.download = None;
        FenceEvent::Refused(why)
    }

    /// Ends the download that has every item: acknowledged, and its map.
    fn finish(&mut self, port: &mut Port, out: &mut Outbox) -> Option<FenceEvent> {
        let d = self.download.take()?;
        send_ack(
            MavMissionResult::MAV_MISSION_ACCEPTED,
            d.opaque_id,
            port,
            out,
        );
        port.counters.fence_downloads += 1;
        let bounded = d.vertices >= 3;
        let arena = if bounded {
            Arena {
                min_m: d.arena_min,
                max_m: d.arena_max,
            }
        } else {
            // No inclusion fence: the runtime's degenerate arena, which it handles.
            Arena::square(0.0)
        };
        Some(FenceEvent::Done(Map {
            fence_id: d.opaque_id,
            arena,
            bounded,
            obstacles: d.obstacles,
            moving: d.moving,
        }))
    }
}

/// A MISSION_ACK for the fence, with `result`.
fn send_ack(result: MavMissionResult, opaque_id: u32, port: &mut Port, out: &mut Outbox) {
    let ack = MISSION_ACK_DATA {
        target_system: wire::VEHICLE_SYSTEM,
        target_component: wire::AUTOPILOT_COMPONENT,
        mavtype: result,
        mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
        opaque_id,
    };
    port.send(&ack, out);
}

#[cfg(all(test, feature = "std"))]
mod tests {
    use mavlink::dialects::common::{
        MavAutopilot, MavCmd, MavFrame, MavMessage, MavMissionResult, MavMissionType,
        HOME_POSITION_DATA, MISSION_ACK_DATA, MISSION_COUNT_DATA, MISSION_ITEM_INT_DATA,
    };

    use super::{FenceClient, FenceEvent, Map, Moves, NO_FLY_HEIGHT_M};
    use crate::limits::MAX_FENCE_ITEMS;
    use crate::link::firmware::harness::{port, Harness};
    use crate::link::firmware::{FirmwareConfig, Outbox, Phase, SetupFailure};
    use crate::link::wire;
    use crate::perception::{Arena, Obstacle};
    use mavlink::dialects::common::DEBUG_FLOAT_ARRAY_DATA;

    /// The client on its own: a MISSION_ACK error starts the download
    /// again from the list, a duplicate item is ignored, and the finished
    /// download is acknowledged with the fence's id and hands over its map.
    #[test]
    fn a_download_restarts_on_a_mission_error_and_ignores_a_duplicate() {
        let (mut port, mut out) = (port(), Outbox::new());
        let mut fence = FenceClient::new();
        let fence_type = MavMissionType::MAV_MISSION_TYPE_FENCE;
        fence.start(0, &mut port, &mut out);
        let count = MISSION_COUNT_DATA {
            count: 2,
            target_system: 1,
            target_component: 191,
            mission_type: fence_type,
            opaque_id: 7,
        };
        assert!(fence.on_count(1, &count, &mut port, &mut out).is_none());
        let error = MISSION_ACK_DATA {
            mavtype: MavMissionResult::MAV_MISSION_ERROR,
            mission_type: fence_type,
            ..Default::default()
        };
        out.clear();
        fence.on_ack(2, &error, &mut port, &mut out);
        assert_eq!(port.counters.mission_errors, 1);
        let asked = Harness::answers(&out);
        assert!(
            matches!(asked[..], [MavMessage::MISSION_REQUEST_LIST(_)]),
            "{asked:?}"
        );
        assert!(fence.on_count(3, &count, &mut port, &mut out).is_none());
        let item = |seq| MISSION_ITEM_INT_DATA {
            seq,
            frame: MavFrame::MAV_FRAME_LOCAL_NED,
            command: MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
            param1: 5.0,
            z: -20.0,
            target_system: 1,
            target_component: 191,
            mission_type: fence_type,
            ..Default::default()
        };
        assert!(fence.on_item(4, &item(0), &mut port, &mut out).is_none());
        assert!(fence.on_item(5, &item(0), &mut port, &mut out).is_none());
        assert_eq!(port.counters.rx.ignored, 1, "the duplicate");
        out.clear();
        let done = fence.on_item(6, &item(1), &mut port, &mut out);
        let Some(FenceEvent::Done(map)) = done else {
            panic!("{done:?}");
        };
        assert_eq!(
            (map.fence_id, map.obstacles.len(), map.bounded),
            (7, 2, false)
        );
        assert_eq!(map.obstacles[1].height_m, 20.0);
        let acked = Harness::answers(&out);
        assert!(
            matches!(&acked[..], [MavMessage::MISSION_ACK(a)] if a.opaque_id == 7 && a.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED),
            "{acked:?}"
        );
        assert!(!fence.downloading());
        assert_eq!(port.counters.fence_downloads, 1);
    }

    #[test]
    fn a_huge_fence_is_refused_with_a_nak_instead_of_requested() {
        let cfg = FirmwareConfig::default();
        let mut b = Harness::new(cfg);
        b.heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, 0, false);
        b.poll(cfg.params_timeout_ms);
        let sent = b.fence_count(u16::MAX);
        assert!(sent.iter().any(|m| matches!(m, MavMessage::MISSION_ACK(a) if a.mavtype == MavMissionResult::MAV_MISSION_NO_SPACE)), "{sent:?}");
        assert_eq!(
            b.fw.phase(),
            Phase::Failed(SetupFailure::FenceTooLarge {
                count: u16::MAX,
                max: MAX_FENCE_ITEMS as u16
            })
        );
    }

    #[test]
    fn a_global_fence_is_placed_through_the_home_position() {
        let cfg = FirmwareConfig::default();
        let mut b = Harness::new(cfg);
        b.heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, 0, false);
        b.poll(cfg.params_timeout_ms);
        b.fence_count(1);
        #[allow(deprecated)]
        let global = MavFrame::MAV_FRAME_GLOBAL_INT;
        let circle = MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION;
        // 0.0001 degrees north of home: 11.13 m.
        let (lat0, lon0) = (473_977_420, 85_455_940);
        let sent = b.fence_item(0, global, circle, lat0 + 1000, lon0, 5.0, 0.0);
        assert!(
            sent.iter().any(|m| matches!(m, MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_REQUEST_MESSAGE && c.param1 == 242.0)),
            "asks for home first: {sent:?}"
        );
        b.send(&HOME_POSITION_DATA {
            latitude: lat0,
            longitude: lon0,
            x: 10.0,
            y: 20.0,
            ..Default::default()
        });
        b.fence_item(0, global, circle, lat0 + 1000, lon0, 5.0, 0.0);
        assert_eq!(b.fw.phase(), Phase::Arm);
        let map = b.map().unwrap();
        let o = map.obstacles[0];
        assert_eq!(o.center_m[0], 20.0, "east: home's y");
        assert!((o.center_m[1] - (10.0 + 11.132)).abs() < 0.01, "{o:?}");
        assert_eq!(o.height_m, NO_FLY_HEIGHT_M);
    }

    #[test]
    fn a_fence_in_a_frame_that_cannot_be_placed_is_refused() {
        let cfg = FirmwareConfig::default();
        let mut b = Harness::new(cfg);
        b.heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, 0, false);
        b.poll(cfg.params_timeout_ms);
        b.fence_count(1);
        let sent = b.fence_item(
            0,
            MavFrame::MAV_FRAME_BODY_FRD,
            MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
            0,
            0,
            5.0,
            0.0,
        );
        assert!(sent.iter().any(|m| matches!(m, MavMessage::MISSION_ACK(a) if a.mavtype == MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME)));
        assert!(matches!(
            b.fw.phase(),
            Phase::Failed(SetupFailure::FenceFrame { seq: 0, frame: 12 })
        ));
    }

    #[test]
    fn a_ticks_moves_replace_the_moving_centres_and_nothing_else() {
        let mut map = Map {
            fence_id: 7,
            arena: Arena::square(100.0),
            bounded: true,
            obstacles: heapless::Vec::new(),
            moving: heapless::Vec::new(),
        };
        for x in [10.0, 20.0, 30.0] {
            map.obstacles
                .push(Obstacle::new(x, 5.0, 2.0, 30.0))
                .unwrap();
        }
        // Nothing moves: every tick is ready, and the map flies as is.
        assert!(map.moves_ready(None, 100));
        map.moving.push(1).unwrap();
        map.moving.push(2).unwrap();
        let mut a = DEBUG_FLOAT_ARRAY_DATA {
            time_usec: 100_000,
            name: wire::MOVES_ARRAY_NAME.into(),
            array_id: 0,
            data: [0.0; 58],
        };
        // (north, east) pairs: building 1 to (east 21.5, north 6), 2 to (31, 7.25).
        a.data[..4].copy_from_slice(&[6.0, 21.5, 7.25, 31.0]);
        let m = Moves::parse(&a, 1e6).unwrap().unwrap();
        assert_eq!(m.time_ms, 100);
        assert!(
            !map.moves_ready(None, 100),
            "a moving map waits for its moves"
        );
        assert!(
            !map.moves_ready(Some(&m), 200),
            "another tick's moves do not do"
        );
        assert!(map.moves_ready(Some(&m), 100));
        let o = map.obstacles_at(Some(&m));
        assert_eq!(o[0], map.obstacles[0]);
        assert_eq!((o[1].center_m, o[2].center_m), ([21.5, 6.0], [31.0, 7.25]));
        assert_eq!((o[1].radius_m, o[1].height_m), (2.0, 30.0));
        // A later array (buildings 29 on) is none of the map's; a centre
        // that cannot be a place refuses the whole array.
        a.array_id = 29;
        assert_eq!(Moves::parse(&a, 1e6), Ok(None));
        a.array_id = 0;
        a.data[3] = f32::NAN;
        assert_eq!(Moves::parse(&a, 1e6), Err(()));
        a.data[3] = 2e6;
        assert_eq!(Moves::parse(&a, 1e6), Err(()));
    }
}
