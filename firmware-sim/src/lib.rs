//! MAVLink software-in-the-loop: proof that what the trainer exports flies.
//!
//! The world model runs behind a simulated autopilot that speaks MAVLink 2
//! over UDP ([`vehicle`]), and the runtime, acting as the vehicle's tracking
//! firmware ([`runtime::link::Firmware`], run on a socket by [`firmware_udp`]),
//! flies it through the same wire protocol a real PX4 or ArduPilot vehicle
//! would see. Between them a seeded [`fault_proxy`] can lose, delay,
//! duplicate, reorder and corrupt datagrams or cut the link; [`session`] runs
//! all of it on loopback in one process. With [`qemu`] the firmware runs on
//! an emulated Cortex-M4F instead (processor in the loop), built for the
//! target from `runtime/mcu` and speaking over the board's UART. Both halves
//! can sign with one key (MAVLink 2 signing); the vehicle then obeys nothing
//! unsigned (`vehicle/signing.rs`).
//!
//! `docs/mavlink.md` lists every message and command each side sends and
//! receives, the NED mapping, the camera message and the lockstep protocol.
//!
//! Architecture invariant: the vehicle knows the world; the firmware knows
//! only what arrives over MAVLink. Nothing here panics on received bytes.

pub mod fault_proxy;
pub mod firmware_udp;
pub mod peers;
pub mod qemu;
pub mod session;
pub mod vehicle;
pub mod vehicle_udp;

pub use fault_proxy::{FaultConfig, FaultProxy, ProxyCounters};
pub use qemu::Qemu;
pub use session::{run, Processor, SitlCamera, SitlConfig, SitlReport};
pub use vehicle::{Clock, Vehicle, VehicleConfig, VehicleCounters};
