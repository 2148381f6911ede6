//! The tfdqn policy runtime: what would be flashed onto a flight controller.
//!
//! It loads a quantised Q-network from a postcard blob held in flash and
//! picks one discrete move per tick. It has no `std`, no allocator, no clock
//! and no randomness of its own, and it never panics on bytes it did not
//! make.
//!
//! # Layers
//!
//! From the sensors to the move, each layer one module:
//!
//! 1. [`perception`]: what the vehicle knows at a tick ([`Perception`]):
//!    own position, the target detection if any, the known obstacles, the
//!    arena and the vehicle's rules. Untrusted: NaN and absurd values are
//!    expected.
//! 2. [`tracker`]: memory between detections ([`Tracker`]): last sighting,
//!    its age `t_nv`, a velocity estimate.
//! 3. [`observation`]: the observation contract. [`encode`] makes the
//!    fixed-length, egocentric, normalised feature vector the network sees,
//!    and [`Contract`] names the contracts this runtime flies (v1, and v2
//!    with the vehicle's own motion and the belief), so a blob made for
//!    another one is refused. The trainer, the evaluator and the SITL firmware all call
//!    this one function.
//! 4. [`format`](mod@format) and [`blob`]: the `.tfdqn` format and its loader. A blob is
//!    decoded zero-copy from a `&'static [u8]` and validated completely
//!    ([`Blob::load`]) before first use; every failure is its own
//!    [`LoadError`] variant carrying the numbers that were wrong.
//! 5. [`quant`] and [`network`]: integer inference in the TFLM / CMSIS-NN
//!    scheme. The move is the argmax of the last layer's int32 accumulators,
//!    so no float is needed past the input quantisation.
//! 6. [`shield`]: masks moves that would collide or leave the arena or the
//!    altitude band, so the best remaining move is flown.
//! 7. [`pilot`]: the decide path around the network ([`Pilot::prepare`]
//!    and [`Pilot::finish`]), which the trainer's environments call too.
//! 8. [`agent`]: one tick of the flight loop, all of the above
//!    ([`Agent::step`]).
//!
//! Beside them, [`detector`]: the camera's int8 car detector (a FOMO-style
//! network of convolutions from its own `.tfdet` blob, run in a scratch
//! buffer the caller provides), which finds the cars a frame shows.
//!
//! With the `std` feature, [`host`] adds the host side, never flashed: float
//! networks and the dueling fold, the quantiser (GPTQ-style rounding, with
//! nalgebra's Cholesky) and the blob writer the trainer exports through, the
//! reference implementation of the integer arithmetic the tests compare
//! against bit for bit, and synthetic observations for calibration and tests.
//!
//! # Memory
//!
//! Every buffer is on the stack or in the caller's statics, sized by the
//! constants in [`limits`] ([`MAX_LAYERS`], [`MAX_WIDTH`], [`MAX_OBSTACLES`],
//! ...). A full buffer is an error (`Perception::push_obstacle` hands the
//! obstacle back), never a panic.
//!
//! # Example
//!
//! ```
//! use runtime::{Agent, Arena, Blob, Perception, VehicleSpec};
//!
//! // In firmware: a flash section or `include_bytes!("policy.tfdqn")`.
//! static POLICY: &[u8] = include_bytes!("../tests/data/golden.tfdqn");
//!
//! let blob = Blob::load(POLICY).expect("validated before first use");
//! let mut agent = Agent::new(blob);
//! let vehicle = VehicleSpec {
//!     step_m: 1.0,
//!     h_min_m: 10.0,
//!     h_max_m: 60.0,
//!     n_levels: 11,
//!     fov_half_angle_rad: 0.6,
//!     margin_m: 0.0,
//!     hold_enabled: false,
//! };
//! for tick in 0..3 {
//!     // What the sensors say this tick (time comes from the caller).
//!     let mut p = Perception::new(tick, [50.0, 50.0, 30.0], Arena::square(100.0), vehicle);
//!     p.target_from_uav_m = Some([4.0, -3.0, -30.0]);
//!     let decision = agent.step(&p);
//!     assert!(decision.action.index() < 6);
//! }
//! ```
#![cfg_attr(not(any(test, feature = "std")), no_std)]
#![deny(unsafe_code)]
#![warn(missing_docs)]

pub mod action;
pub mod agent;
pub mod belief;
pub mod blob;
pub mod detector;
pub mod error;
pub mod fence_grid;
pub mod format;
pub mod limits;
pub mod motion;
pub mod network;
pub mod observation;
pub mod perception;
pub mod pilot;
pub mod quant;
pub mod roadmap;
pub mod shield;
pub mod sweep;
pub mod tracker;

#[cfg(feature = "std")]
pub mod host;

#[cfg(feature = "mavlink")]
pub mod link;

pub use action::{Action, ActionMask, ActionSet};
pub use agent::{Agent, Decision};
pub use blob::{Blob, DenseLayer, RawBlob};
pub use error::{LayerField, LoadError};
#[cfg(feature = "std")]
pub use host::PolicyBlob;
pub use limits::{DEFAULT_HIDDEN, K_NEAREST, MAX_ACTIONS, MAX_LAYERS, MAX_OBSTACLES, MAX_WIDTH};
pub use network::QValues;
pub use observation::{
    encode, BeliefSummary, Context, Contract, Observation, FEATURE_NAMES, OBS_LEN, V1_LEN, V2_LEN,
};
pub use perception::{keep_nearest, Arena, Obstacle, ObstaclesFull, Perception, VehicleSpec};
pub use pilot::{Choice, Pilot, Prepared};
pub use sweep::Sweep;
pub use tracker::Tracker;
