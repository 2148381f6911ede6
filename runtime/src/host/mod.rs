//! The host side of the runtime (feature `std`): float networks, the
//! quantiser and blob writer the trainer exports through, and the reference
//! integer arithmetic the tests hold the runtime to.
//!
//! Exporting a trained network is three calls:
//!
//! ```
//! use runtime::host::{quantize, sample_observations, BlobMetadata, FloatNetwork};
//! use runtime::format::Envelope;
//! use runtime::ActionSet;
//! // The trainer fills the float layers from its own weights instead.
//! let net = FloatNetwork::random(&FloatNetwork::default_shape(ActionSet::Paper), 7);
//! let calibration = sample_observations(1, 500); // or observations from replay
//! let qnet = quantize(&net, ActionSet::Paper, &calibration).unwrap();
//! let meta = BlobMetadata::new("paper-n3", 100_000, "tfdqn-trainer 0.1.0", Envelope::PAPER);
//! let bytes = qnet.to_blob(&meta);
//! assert!(runtime::Blob::load(&bytes).is_ok());
//! ```
//!
//! A dueling head (`Q = V + A - mean(A)`) becomes one dense layer with
//! [`fold_dueling`] before quantisation, so the runtime never knows about it.
//!
//! One file per step of that path:
//!
//! - `float.rs`: [`FloatNetwork`], [`FloatLayer`], [`fold_dueling`];
//! - `quantiser.rs`: [`quantize`], [`quantize_with_ranges`], [`Ranges`], the
//!   int8 [`QuantNetwork`];
//! - `rounding.rs`: the GPTQ-style rounding of each channel's weights;
//! - `writer.rs`: [`QuantNetwork::to_blob`] and [`write_blob`];
//! - `error.rs`: [`BuildError`];
//! - [`reference`](mod@reference): the integer arithmetic the runtime is held to;
//! - [`detector`](mod@detector): the camera's car detector, float and int8,
//!   its quantiser, its `.tfdet` writer and its reference forward pass;
//! - `samples.rs`: [`sample_observations`], synthetic calibration and test data.

pub mod detector;
mod error;
mod float;
pub mod policy_blob;
mod quantiser;
pub mod reference;
mod rounding;
mod samples;
mod writer;

pub use error::BuildError;
pub use float::{argmax_f32, fold_dueling, FloatLayer, FloatNetwork};
pub use policy_blob::PolicyBlob;
pub use quantiser::{
    choose_quant, quantize, quantize_multiplier, quantize_with_ranges, QuantLayer, QuantNetwork,
    Ranges,
};
pub use samples::{crowded_perceptions, sample_observations, sample_perceptions};
pub use writer::{rewrite, write_blob, BlobMetadata};

use crate::action::ActionSet;

/// The seeded generator the host side draws weights and samples from.
pub use base::SplitMix64;

/// The seed of the default network's random weights in benches and docs.
pub const DEFAULT_SEED: u64 = 0x7fd9;

/// A blob of the default shape with random weights, calibrated on sampled
/// observations: what benches and size budgets are measured on.
pub fn default_blob(set: ActionSet, seed: u64) -> (FloatNetwork, QuantNetwork, Vec<u8>) {
    let net = FloatNetwork::random(&FloatNetwork::default_shape(set), seed);
    let calibration = sample_observations(seed ^ 0xca1b, 2000);
    // The shape is the default one and the calibration is non-empty.
    let qnet = quantize(&net, set, &calibration).expect("default network quantises");
    let bytes = qnet.to_blob(&BlobMetadata::new(
        "random-weights",
        0,
        concat!("tfdqn-runtime ", env!("CARGO_PKG_VERSION")),
        crate::format::Envelope::PAPER,
    ));
    (net, qnet, bytes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blob::Blob;
    use crate::observation::V1_LEN;

    #[test]
    fn default_blob_loads_and_matches_the_reference() {
        let (_, qnet, bytes) = default_blob(ActionSet::Paper, DEFAULT_SEED);
        let blob = Blob::load(&bytes).unwrap();
        assert_eq!(blob.macs(), qnet.macs());
        assert_eq!(blob.macs(), V1_LEN * 64 + 64 * 64 + 64 * 6);
        for obs in sample_observations(9, 200) {
            assert_eq!(
                blob.q_values(&obs).raw(),
                &reference::q_values(&qnet, &obs.0)[..]
            );
        }
    }
}
