//! The TF-DQN trainer: learns Q-networks on the world model with candle and
//! exports them as `.tfdqn` blobs for the runtime.
//!
//! - [`config`]: every setting in one struct, the `default` and `paper` presets;
//! - [`net`]: the MLP (optional dueling head), its hand-written backward pass
//!   on candle matmuls, seeded initialisation, Adam with open moments;
//! - [`replay_buffer`]: the replay buffer (uniform or prioritized) and n-step returns;
//! - [`envs`]: worlds driven through the runtime's own decide path (`runtime::Pilot`);
//! - [`domain`]: the flying world's domain randomisation (`[domain]`);
//! - [`dqn`]: the learner and the lockstep acting loop;
//! - [`checkpoint`]: atomic, verified checkpoints and exact resume;
//! - [`output_file`]: the workspace's one way to write a file: atomic for a
//!   regular file, straight through for a device or FIFO, never replacing one;
//! - [`run`]: the run directory (config, `metrics.csv`, checkpoints, blob);
//! - [`metrics`]: the rows of `metrics.csv` and `validation.csv`, one serde type each;
//! - [`export`]: int8 export with calibration and the agreement report;
//! - [`detector`]: the camera's car detector: frames from the world, training,
//!   export, and the score `tfdqn bench detector` reports.
//!
//! What the network sees comes from the `tfdqn-perception` crate's
//! `perceive`, the conversion `tfdqn eval` and SITL use too.
//!
//! Architecture invariant: the trainer never encodes an observation itself;
//! it calls `runtime::encode`, the function the firmware calls.

pub mod checkpoint;
pub mod config;
pub mod detector;
pub mod domain;
pub mod dqn;
pub mod envs;
pub mod export;
pub mod metrics;
pub mod net;
pub mod output_file;
pub mod replay_buffer;
pub mod run;
