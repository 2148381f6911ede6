//! Every capacity of the runtime, in one place.
//!
//! All buffers in the crate are sized from these constants, so the memory a
//! decision needs is known at compile time. A blob or a perception that asks
//! for more is refused with an error that names the constant it exceeded.

/// Most layers a policy blob may have.
pub const MAX_LAYERS: usize = 4;

/// Widest layer (input or output) a policy blob may have.
///
/// It sizes the two activation buffers of a decision. It also bounds the
/// int32 accumulator: `MAX_WIDTH * 127 * 255` stays far below `i32::MAX`, so a
/// dot product can never overflow whatever weights a blob carries.
pub const MAX_WIDTH: usize = 128;

/// Most actions a network may score (the paper's six moves plus `hold`).
pub const MAX_ACTIONS: usize = crate::Action::ALL.len();

/// Most vehicles a blob's training envelope lists
/// ([`crate::format::Envelope::vehicles`]): the three the shipped scenarios
/// fly, and one more.
pub const MAX_ENVELOPE_VEHICLES: usize = 4;

/// Most obstacles a [`crate::Perception`] can hold.
pub const MAX_OBSTACLES: usize = 16;

/// Most junctions a road map may have ([`crate::roadmap::RoadMap`]).
///
/// A map is read in place from flash, never copied to RAM, so this bounds
/// flash, not RAM: 10 bytes a junction (its place and its incidence start)
/// and 12 a road (its ends, its length and its two incidence entries),
/// about 136 KiB at these limits, an eighth of the MPS2 board's policy partition. Indices are
/// `u16` on the wire, so neither may pass 65,535.
pub const MAX_MAP_NODES: usize = 4096;

/// Most roads a road map may have ([`MAX_MAP_NODES`] says why).
pub const MAX_MAP_EDGES: usize = 8192;

// Junction indices are `u16`, and each road is listed at both of its ends
// in a list that `u16` offsets index.
const _: () = assert!(MAX_MAP_NODES <= u16::MAX as usize);
const _: () = assert!(2 * MAX_MAP_EDGES <= u16::MAX as usize);

/// Most particles the target belief flies ([`crate::belief::Belief`]): 16
/// bytes of RAM each (the particle and its weight), and 12 more on the
/// stack while resampling copies them.
pub const MAX_PARTICLES: usize = 512;

/// Obstacles the observation describes: the nearest `K_NEAREST` by clearance.
pub const K_NEAREST: usize = 4;

/// Most MAVLink frames one call of the firmware link can emit: a heartbeat,
/// a request or command, the shield's five counters and a setpoint, with
/// room to spare.
#[cfg(feature = "mavlink")]
pub const MAX_FRAMES_PER_CALL: usize = 12;

/// Most items a fence download may announce (MISSION_COUNT): the arena's
/// polygon and the buildings, a circle each or a polygon of a vertex an
/// item (a 450 m window of central Helsinki has about 2,000). A larger
/// count is refused with MAV_MISSION_NO_SPACE rather than requested item by
/// item.
#[cfg(feature = "mavlink")]
pub const MAX_FENCE_ITEMS: usize = 4096;

/// Most buildings the firmware's map keeps from a fence (16 bytes of RAM
/// each, twice while a download completes), of which each tick's
/// perception keeps the nearest [`MAX_OBSTACLES`] (`perception::keep_nearest`):
/// the 64 a cylinder scenario may hold, or the 91 of the densest 400 m
/// window of the shipped Helsinki, with room to spare. One more is refused
/// with MAV_MISSION_NO_SPACE: a map without a building would fly into it.
#[cfg(feature = "mavlink")]
pub const MAX_FENCE_OBSTACLES: usize = 256;

/// Most vertices of one exclusion polygon in a fence (8 bytes of RAM each,
/// kept until its last vertex arrives and its enclosing circle is known):
/// real footprints have tens, the largest a few hundred.
#[cfg(feature = "mavlink")]
pub const MAX_FENCE_POLYGON_VERTICES: usize = 512;

/// Signed streams (link id, system, component) whose timestamps the
/// firmware tracks: the vehicle's autopilot and camera, and room for a few
/// ground stations. A signed frame from one stream more is refused.
#[cfg(feature = "mavlink")]
pub const MAX_SIGNING_STREAMS: usize = 8;

/// Largest frame on the wire, bytes: a signed MAVLink 2 frame with a full
/// payload (a 10-byte header, 255 bytes of payload, a 2-byte checksum and a
/// 13-byte signature; `link::frame` checks the sum against its own parts).
/// Here, as a number, so that this file depends on nothing it sizes.
#[cfg(feature = "mavlink")]
pub const MAX_FRAME_LEN: usize = 280;

/// Bytes of one outgoing datagram of the firmware link (`link::Outbox`):
/// [`MAX_FRAMES_PER_CALL`] frames of the longest MAVLink 2 frame.
#[cfg(feature = "mavlink")]
pub const OUTBOX_CAPACITY: usize = MAX_FRAMES_PER_CALL * MAX_FRAME_LEN;

/// Most convolution layers a detector blob may have.
pub const MAX_CONV_LAYERS: usize = 8;

/// Most channels a detector layer may read or write. With
/// [`MAX_CONV_KERNEL`] it bounds an accumulator: `3 * 3 * 64` products of
/// at most `128 * 255` each stay far below `i32::MAX`.
pub const MAX_CONV_CHANNELS: usize = 64;

/// Widest convolution window, pixels a side (windows are 1 or 3).
pub const MAX_CONV_KERNEL: usize = 3;

/// Longest window of one output pixel, values: the kernel's area times
/// the input channels. It sizes the stack buffer a convolution gathers
/// each window into.
pub const MAX_CONV_PATCH: usize = MAX_CONV_KERNEL * MAX_CONV_KERNEL * MAX_CONV_CHANNELS;

/// Largest cell of a detector's heat map, input pixels a side (the
/// product of its layers' strides).
pub const MAX_CELL_PX: usize = 32;

/// Smallest and largest input side a detector runs on, pixels: the
/// camera's frame sizes (`world::camera::PIXELS_RANGE` is 16-256), and
/// down to 8 for a frame resampled from a low altitude.
pub const DETECTOR_SIDE_RANGE: core::ops::RangeInclusive<usize> = 8..=256;

/// Most cars one detection reports: the strongest cells.
pub const MAX_DETECTIONS: usize = 8;

/// Largest camera frame the firmware's image receiver takes, pixels a
/// side: the largest a detector runs on.
pub const MAX_IMAGE_SIDE: usize = 256;

/// Most ENCAPSULATED_DATA packets of one frame: a [`MAX_IMAGE_SIDE`]
/// square at the protocol's 253 bytes a packet.
pub const MAX_IMAGE_PACKETS: usize = (MAX_IMAGE_SIDE * MAX_IMAGE_SIDE).div_ceil(253);

/// Hidden-layer widths of the default network. The trainer builds networks of
/// this shape, and the budgets in the README are measured on it.
pub const DEFAULT_HIDDEN: [usize; 2] = [64, 64];

// The default network has to fit the capacities it is measured against.
const _: () = assert!(DEFAULT_HIDDEN.len() < MAX_LAYERS);
const _: () = assert!(DEFAULT_HIDDEN[0] <= MAX_WIDTH && DEFAULT_HIDDEN[1] <= MAX_WIDTH);
const _: () = assert!(K_NEAREST <= MAX_OBSTACLES);
const _: () = assert!(MAX_IMAGE_SIDE == *DETECTOR_SIDE_RANGE.end());
