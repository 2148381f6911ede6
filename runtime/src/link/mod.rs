//! The tracking firmware's MAVLink 2 link: what flies the policy on a real
//! PX4 or ArduPilot vehicle.
//!
//! Everything here is `no_std` and allocation-free, and takes its time from
//! the caller: the state machine is fed received datagrams and `now_ms`, and
//! hands back the bytes to send. It never reads a clock, never blocks, and
//! never panics on received bytes.
//!
//! # Layers
//!
//! 1. [`frame`]: the checked frame scanner ([`Frames`]) and the encoder
//!    ([`Encoder`]). Bad checksums, unknown message ids, truncated frames and
//!    noise are counted in [`RxCounters`] and dropped.
//! 2. [`wire`]: the conventions both sides of the SITL share: system and
//!    component ids, the NED mapping, the fence's fixed-point coordinates,
//!    PX4's custom-mode encoding and the vehicle parameters.
//! 3. [`firmware`]: the state machine ([`Firmware`]): wait for the vehicle's
//!    heartbeat, read its parameters, download the obstacle map (a fence),
//!    arm, take off, stream setpoints, ask for offboard, then decide one move
//!    per telemetry tick and send it as SET_POSITION_TARGET_LOCAL_NED (#84).
//!    It routes each message to the service that owns it. Each service is
//!    its own file with its own state and timers, and reports events that
//!    only the state machine turns into phase changes: `params` (the
//!    `TRK_*` parameter client), `fence` (the fence download, which becomes
//!    the obstacle map) and `command` (one COMMAND_LONG at a time, with its
//!    retry).
//! 4. On a flight controller: [`serial`] cuts a UART's byte stream into
//!    frames ([`SerialFramer`]), one datagram each for the state machine;
//!    [`partition`] is the flash partition the policy blob and the
//!    firmware's settings are read from at boot ([`Partition`]).
//! 5. [`image`]: the camera's frames over MAVLink's image transmission
//!    protocol, sent and put back together ([`ImageReceiver`]).
//! 6. [`signing`]: MAVLink 2 message signing ([`SigningKey`], [`Verifier`]),
//!    on when the firmware's configuration holds a key.
//!
//! The `mavlink` crate is used without `std` (its `embedded` feature) and only
//! for the generated common dialect: message structs, their (de)serialisation
//! and CRC_EXTRA. Framing is done here so that every dropped frame is counted.

/// The `mavlink` crate as this link builds it (no `std`, common dialect,
/// message extensions), so that the simulated vehicle uses the same build.
pub use mavlink;

mod command;
mod fence;
pub mod firmware;
pub mod frame;
pub mod image;
mod params;
pub mod partition;
pub mod serial;
pub mod signing;
pub mod wire;

pub use firmware::{
    Firmware, FirmwareConfig, FirmwareCounters, FirmwareReport, Outbox, Phase, OUTBOX_CAPACITY,
};
pub use frame::{Encoder, FrameError, Frames, OutboxFull, RawFrame, RxCounters, MAX_FRAME_LEN};
pub use image::{ImageCounters, ImageReceiver, ImageRefused};
pub use partition::{
    Partition, PartitionCamera, PartitionError, MPS2_PARTITION_ADDR, MPS2_PARTITION_LEN,
    PARTITION_MAGIC,
};
pub use serial::SerialFramer;
pub use signing::{SignatureError, SigningKey, Verifier};
