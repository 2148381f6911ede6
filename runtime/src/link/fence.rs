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
//! exclusion is a building, and so is every exclusion polygon
//! (MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION: consecutive items, a vertex
//! each, `param1` the vertex count; its height in `z` as for a circle),
//! which the map knows by its enclosing cylinder
//! ([`Obstacle::enclosing`]), as the world's perception does. The map keeps
//! up to [`MAX_FENCE_OBSTACLES`] buildings; each tick flies the nearest
//! [`MAX_OBSTACLES`] of them ([`Map::perceived`]). Items in the local NED frame are placed as
//! they are; items in a global frame are placed through the home position
//! (HOME_POSITION, #242), which the client keeps, and which it reports
//! [`FenceEvent::NeedsHome`] for until it has it. A fence it cannot use
//! (too many items or buildings, a frame it cannot place, a circle or a
//! polygon that cannot be one)
//! is refused with a NAK to the vehicle and [`FenceEvent::Refused`]. How
//! long a download may take is the firmware's (the set-up timeout of its
//! fence phase; a download while tracking has none).
//!
//! Buildings that move are not downloaded again each tick. Their items are
//! marked ([`wire::MOVING_ITEM_PARAM2`]), the [`Map`] remembers which of
//! its obstacles they are, and each tick the vehicle sends where they are
//! now ([`Moves`], DEBUG_FLOAT_ARRAY `TRK_MOVES`): the map's positions are
//! replaced by the tick's ([`Map::perceived`]), and a tick is answered
//! only once its moves have arrived ([`Map::moves_ready`]).

use mavlink::dialects::common::{
    MavCmd, MavFrame, MavMissionResult, MavMissionType, DEBUG_FLOAT_ARRAY_DATA, HOME_POSITION_DATA,
    MISSION_ACK_DATA, MISSION_COUNT_DATA, MISSION_ITEM_INT_DATA, MISSION_REQUEST_INT_DATA,
    MISSION_REQUEST_LIST_DATA,
};

use crate::fence_grid::{fence_from_m, FENCE_UNITS_PER_M};
use crate::limits::{
    MAX_FENCE_ITEMS, MAX_FENCE_OBSTACLES, MAX_FENCE_POLYGON_VERTICES, MAX_OBSTACLES,
};
use crate::link::firmware::{FirmwareCounters, Outbox, Port, SetupFailure};
use crate::link::wire;
use crate::perception::{keep_nearest, keep_nearest_of, Arena, Obstacle};

/// Largest fence circle accepted, metres of radius.
pub(crate) const MAX_FENCE_RADIUS_M: f32 = 10_000.0;
/// Height given to a global-frame exclusion circle without a height (PX4's
/// fences have none): a no-fly column.
pub(crate) const NO_FLY_HEIGHT_M: f32 = 10_000.0;

/// What a download tells the firmware.
#[derive(Clone, Debug)]
pub(crate) enum FenceEvent {
    /// The download is complete (and acknowledged): the vehicle's map is
    /// [`FenceClient::map`], with this arena.
    Done {
        /// The inclusion polygon's bounding box.
        arena: Arena,
        /// Whether the fence had an inclusion polygon.
        bounded: bool,
    },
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
    /// The buildings, in fence order: the exclusion circles, and the
    /// exclusion polygons as their enclosing cylinders.
    pub(crate) obstacles: heapless::Vec<Obstacle, MAX_FENCE_OBSTACLES>,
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

    /// The obstacles a perception at `xy_m` keeps ([`keep_nearest`]),
    /// each moving one at its centre in `moves` (as downloaded where
    /// `moves` has none for it).
    pub(crate) fn perceived(
        &self,
        moves: Option<&Moves>,
        xy_m: [f32; 2],
    ) -> heapless::Vec<Obstacle, MAX_OBSTACLES> {
        if self.moving.is_empty() {
            return keep_nearest(&self.obstacles, xy_m);
        }
        // Without a copy of the map: it is 4 KiB, the stack a flight
        // controller's.
        let moved = |i: usize| {
            let mut o = self.obstacles[i];
            let j = self.moving.iter().position(|&k| usize::from(k) == i);
            if let Some(c) = j.and_then(|j| moves?.centres.get(j)) {
                o.center_m = *c;
            }
            o
        };
        keep_nearest_of(self.obstacles.len(), moved, xy_m)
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

/// An exclusion polygon whose vertices are still arriving.
#[derive(Clone, Debug)]
struct Polygon {
    /// Its vertex count (`param1` of every vertex).
    count: u16,
    /// Its height, metres (of the first vertex; every vertex repeats it).
    height_m: f32,
    /// The vertices so far, on the fence's grid (metres times 10⁴), as the
    /// world keeps outlines: its enclosing cylinder is then the world's.
    vertices: heapless::Vec<[i32; 2], MAX_FENCE_POLYGON_VERTICES>,
}

impl Polygon {
    /// The vertices, metres, exactly as the world's outline grid has them.
    fn vertices_m(&self) -> impl Iterator<Item = [f64; 2]> + Clone + '_ {
        self.vertices
            .iter()
            .map(|v| v.map(|u| f64::from(u) / FENCE_UNITS_PER_M))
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
    /// The exclusion polygon being received, if any.
    polygon: Option<Polygon>,
    obstacles: heapless::Vec<Obstacle, MAX_FENCE_OBSTACLES>,
    moving: heapless::Vec<u8, MAX_OBSTACLES>,
}

// A moving building's index is a `u8`.
const _: () = assert!(MAX_FENCE_OBSTACLES <= 256);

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
            polygon: None,
            obstacles: heapless::Vec::new(),
            moving: heapless::Vec::new(),
        }
    }

    /// Starts again from nothing, in place.
    fn restart(&mut self, now_ms: u64) {
        let Download {
            count,
            next,
            opaque_id,
            sent_ms,
            arena_min,
            arena_max,
            vertices,
            polygon,
            obstacles,
            moving,
        } = self;
        (*count, *next, *opaque_id, *sent_ms) = (None, 0, 0, now_ms);
        (*arena_min, *arena_max) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
        *vertices = 0;
        *polygon = None;
        obstacles.clear();
        moving.clear();
    }
}

/// The download in progress, if any, the last map it completed, and the
/// home position it places global items with.
///
/// The download and the map are kept in place, never moved: they are
/// kilobytes each, and a flight controller's stack is tens of them.
#[derive(Clone, Debug)]
pub(crate) struct FenceClient {
    /// The download's state, in use while `active`.
    download: Download,
    active: bool,
    /// The map the last completed download gave, while `has_map`.
    map: Map,
    has_map: bool,
    home: Option<Home>,
}

impl FenceClient {
    /// A client with no download, no map and no home position.
    pub(crate) fn new() -> FenceClient {
        FenceClient {
            download: Download::new(0),
            active: false,
            map: Map {
                fence_id: 0,
                arena: Arena::square(0.0),
                bounded: false,
                obstacles: heapless::Vec::new(),
                moving: heapless::Vec::new(),
            },
            has_map: false,
            home: None,
        }
    }

    /// Forgets everything, as [`FenceClient::new`] but in place (after an
    /// autopilot reboot).
    pub(crate) fn reset(&mut self) {
        self.active = false;
        self.has_map = false;
        self.map.obstacles.clear();
        self.map.moving.clear();
        self.home = None;
    }

    /// The map of the last completed download, if any.
    pub(crate) fn map(&self) -> Option<&Map> {
        self.has_map.then_some(&self.map)
    }

    /// The download in progress.
    fn live(&self) -> Option<&Download> {
        self.active.then_some(&self.download)
    }

    /// The download in progress.
    fn live_mut(&mut self) -> Option<&mut Download> {
        self.active.then_some(&mut self.download)
    }

    /// Whether a download is in progress.
    pub(crate) fn downloading(&self) -> bool {
        self.active
    }

    /// Starts a download from scratch (replacing any in progress).
    pub(crate) fn start(&mut self, now_ms: u64, port: &mut Port, out: &mut Outbox) {
        self.download.restart(now_ms);
        self.active = true;
        self.request(now_ms, port, out);
    }

    /// Drops the download in progress (the firmware stopped); the home
    /// position stays.
    pub(crate) fn cancel(&mut self) {
        self.active = false;
    }

    /// Lets time pass: an unanswered request goes out again after `retry_ms`.
    pub(crate) fn poll(&mut self, now_ms: u64, retry_ms: u64, port: &mut Port, out: &mut Outbox) {
        if let Some(d) = self.live() {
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
        let Some(d) = self.live_mut() else {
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
        let Some(d) = self.live() else {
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
        // Where, on the fence's grid too: a polygon's vertices are kept there.
        let (place, grid, height) = if item.frame == MavFrame::MAV_FRAME_LOCAL_NED {
            // NED z is down: the top of the building is at -z.
            (
                [wire::fence_m(item.y), wire::fence_m(item.x)],
                [item.y, item.x],
                -item.z,
            )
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
            let place = home.local(item.x, item.y);
            let grid = place.map(|m| fence_from_m(f64::from(m)));
            (place, grid, height)
        } else {
            let why = SetupFailure::FenceFrame {
                seq: item.seq,
                frame: item.frame as u8,
            };
            let nak = MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME;
            return Some(self.refuse(nak, why, port, out));
        };
        let d = self.live_mut()?;
        let vertex = MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION;
        if d.polygon.is_some() && item.command != vertex {
            // A polygon's vertices come together.
            let why = SetupFailure::FencePolygon { seq: item.seq };
            let nak = MavMissionResult::MAV_MISSION_INVALID_SEQUENCE;
            return Some(self.refuse(nak, why, port, out));
        }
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
                    return Some(self.too_many_buildings(port, out));
                }
                if item.param2 == wire::MOVING_ITEM_PARAM2 {
                    // Beyond the MAX_OBSTACLES first, a moving building
                    // stays where the fence put it.
                    let _ = d.moving.push(index);
                }
            }
            MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION => {
                let n = item.param1;
                // A whole number of vertices (no `f32::fract` without std).
                let whole = f32::from(n as u16) == n;
                let fits = n >= 3.0 && n <= MAX_FENCE_POLYGON_VERTICES as f32 && whole;
                // Built in place: a polygon is 4 KiB, too much to pass around
                // on a flight controller's stack.
                let polygon = d.polygon.get_or_insert_with(|| Polygon {
                    count: n as u16,
                    height_m: height,
                    vertices: heapless::Vec::new(),
                });
                let agrees = f32::from(polygon.count) == n && polygon.height_m == height;
                if !(fits && agrees && height.is_finite()) {
                    let why = SetupFailure::FencePolygon { seq: item.seq };
                    let nak = MavMissionResult::MAV_MISSION_INVALID_PARAM1;
                    return Some(self.refuse(nak, why, port, out));
                }
                // Cannot fail: `count` is at most the capacity, and the
                // polygon ends when it has them all.
                let _ = polygon.vertices.push(grid);
                if polygon.vertices.len() == usize::from(polygon.count) {
                    let enclosing = Obstacle::enclosing(polygon.vertices_m(), polygon.height_m)?;
                    d.polygon = None;
                    if d.obstacles.push(enclosing).is_err() {
                        return Some(self.too_many_buildings(port, out));
                    }
                }
            }
            _ => port.counters.rx.ignored += 1,
        }
        d.next += 1;
        if Some(d.next) == d.count {
            if d.polygon.is_some() {
                // The fence ended inside a polygon.
                let why = SetupFailure::FencePolygon { seq: item.seq };
                let nak = MavMissionResult::MAV_MISSION_INVALID_SEQUENCE;
                return Some(self.refuse(nak, why, port, out));
            }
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
        let Some(d) = self.live_mut() else {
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
        self.active = false;
        FenceEvent::Refused(why)
    }

    /// Ends a download with more buildings than the map holds: flying on
    /// a map without some of them could fly into one.
    fn too_many_buildings(&mut self, port: &mut Port, out: &mut Outbox) -> FenceEvent {
        let why = SetupFailure::FenceBuildings {
            max: MAX_FENCE_OBSTACLES as u16,
        };
        self.refuse(MavMissionResult::MAV_MISSION_NO_SPACE, why, port, out)
    }

    /// Ends the download that has every item: acknowledged, and its map.
    fn finish(&mut self, port: &mut Port, out: &mut Outbox) -> Option<FenceEvent> {
        if !self.active {
            return None;
        }
        let d = &mut self.download;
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
        // Swapped, not moved: the buildings are 4 KiB.
        let map = &mut self.map;
        (map.fence_id, map.arena, map.bounded) = (d.opaque_id, arena, bounded);
        core::mem::swap(&mut map.obstacles, &mut d.obstacles);
        core::mem::swap(&mut map.moving, &mut d.moving);
        self.has_map = true;
        self.active = false;
        Some(FenceEvent::Done { arena, bounded })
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
    use crate::limits::{MAX_FENCE_ITEMS, MAX_FENCE_OBSTACLES, MAX_FENCE_POLYGON_VERTICES};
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
        let Some(FenceEvent::Done { .. }) = done else {
            panic!("{done:?}");
        };
        let map = fence.map().unwrap();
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

    /// A PX4 with its parameters read, asking for a fence of `count` items.
    fn fence_of(count: u16) -> Harness {
        let cfg = FirmwareConfig::default();
        let mut b = Harness::new(cfg);
        b.heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, 0, false);
        b.poll(cfg.params_timeout_ms);
        b.fence_count(count);
        b
    }

    /// Sends `vertices` (east, north, metres) as one exclusion polygon of
    /// `count` from item `first`, `height_m` high, in the local frame.
    fn polygon(b: &mut Harness, first: u16, vertices: &[[f64; 2]], count: f32, height_m: f32) {
        let vertex = MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION;
        for (i, &[east, north]) in vertices.iter().enumerate() {
            let (x, y) = (wire::fence_from_m(north), wire::fence_from_m(east));
            let seq = first + i as u16;
            b.fence_item(
                seq,
                MavFrame::MAV_FRAME_LOCAL_NED,
                vertex,
                x,
                y,
                count,
                -height_m,
            );
        }
    }

    /// An exclusion polygon is a building: its enclosing cylinder, after
    /// the circle before it, with its height.
    #[test]
    fn an_exclusion_polygon_becomes_its_enclosing_cylinder() {
        let mut b = fence_of(6);
        let circle = MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION;
        let local = MavFrame::MAV_FRAME_LOCAL_NED;
        b.fence_item(0, local, circle, 500_000, 300_000, 2.0, -10.0);
        // An L, 4 x 3 m, whose box centre is (12, 21.5), 2.5 m from a corner.
        let ell = [
            [10.0, 20.0],
            [14.0, 20.0],
            [14.0, 21.0],
            [11.0, 21.0],
            [11.0, 23.0],
        ];
        polygon(&mut b, 1, &ell, 5.0, 25.0);
        assert_eq!(b.fw.phase(), Phase::Arm);
        let map = b.map().unwrap();
        assert_eq!(map.obstacles.len(), 2);
        let o = map.obstacles[1];
        assert_eq!((o.center_m, o.height_m), ([12.0, 21.5], 25.0));
        let far = (2.0f32 * 2.0 + 1.5 * 1.5).sqrt();
        assert!((far..far + 1e-5).contains(&o.radius_m), "{o:?}");
    }

    #[test]
    fn a_polygon_that_cannot_be_one_is_refused() {
        let square = [[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]];
        let refused = |b: &Harness, seq: u16| {
            assert_eq!(
                b.fw.phase(),
                Phase::Failed(SetupFailure::FencePolygon { seq })
            );
        };
        // Too few vertices, a count that is not whole, too many.
        for count in [2.0, 3.5, (MAX_FENCE_POLYGON_VERTICES + 1) as f32, f32::NAN] {
            let mut b = fence_of(4);
            polygon(&mut b, 0, &square[..1], count, 10.0);
            refused(&b, 0);
        }
        // A vertex that disagrees on the count, or on the height.
        let mut b = fence_of(4);
        polygon(&mut b, 0, &square[..2], 4.0, 10.0);
        polygon(&mut b, 2, &square[2..3], 5.0, 10.0);
        refused(&b, 2);
        let mut b = fence_of(4);
        polygon(&mut b, 0, &square[..2], 4.0, 10.0);
        polygon(&mut b, 2, &square[2..3], 4.0, 12.0);
        refused(&b, 2);
        // A circle between its vertices, or the fence's end.
        let mut b = fence_of(5);
        polygon(&mut b, 0, &square[..2], 4.0, 10.0);
        let circle = MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION;
        b.fence_item(2, MavFrame::MAV_FRAME_LOCAL_NED, circle, 0, 0, 2.0, -10.0);
        refused(&b, 2);
        let mut b = fence_of(3);
        polygon(&mut b, 0, &square[..3], 4.0, 10.0);
        refused(&b, 2);
    }

    /// A fence with more buildings than the map holds is refused whole:
    /// a map without one of them could fly into it.
    #[test]
    fn more_buildings_than_the_map_holds_are_refused() {
        let n = MAX_FENCE_OBSTACLES as u16 + 1;
        let mut b = fence_of(n);
        let circle = MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION;
        let mut last = Vec::new();
        for seq in 0..n {
            last = b.fence_item(seq, MavFrame::MAV_FRAME_LOCAL_NED, circle, 0, 0, 1.0, -5.0);
        }
        assert!(last.iter().any(|m| matches!(m, MavMessage::MISSION_ACK(a) if a.mavtype == MavMissionResult::MAV_MISSION_NO_SPACE)), "{last:?}");
        assert_eq!(
            b.fw.phase(),
            Phase::Failed(SetupFailure::FenceBuildings {
                max: MAX_FENCE_OBSTACLES as u16
            })
        );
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
        let o = map.perceived(Some(&m), [0.0, 0.0]);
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
