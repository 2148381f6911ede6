//! Writes the golden blob and vectors under `runtime/tests/data/`.
//!
//! Run it only when the format or the arithmetic changes on purpose:
//! `cargo run -p tfdqn-runtime --features std --example make_golden`.
//! The golden tests never regenerate anything; they fail until this is run
//! and the new files are committed.

use std::fmt::Write as _;

use runtime::format::Envelope;
use runtime::host::{quantize, sample_observations, BlobMetadata, FloatNetwork, SplitMix64};
use runtime::observation::FEATURE_LIMIT;
use runtime::{ActionSet, Blob, Observation, OBS_LEN};

/// The recipe `runtime/tests/golden.rs` repeats to check the builder.
const WEIGHT_SEED: u64 = 0x601d;
const CALIBRATION_SEED: u64 = 0xca11;
const VECTOR_SEED: u64 = 0x7e57;
const N_VECTORS: usize = 64;

fn main() {
    let set = ActionSet::Paper;
    let net = FloatNetwork::random(&FloatNetwork::default_shape(set), WEIGHT_SEED);
    let qnet = quantize(&net, set, &sample_observations(CALIBRATION_SEED, 1000))
        .expect("default shape quantises");
    let bytes = qnet.to_blob(&BlobMetadata::new(
        "golden",
        0,
        "make_golden",
        Envelope::PAPER,
    ));
    let blob = Blob::load(&bytes).expect("fresh blob loads");

    let mut text = String::from(
        "# Golden vectors for golden.tfdqn: one observation per line.\n\
         # f32 bits of the 41 features (hex) | int32 Q accumulators | action index\n",
    );
    // Encoded perceptions, then uniform vectors over the whole feature range
    // (a random network picks few actions on realistic inputs), then the
    // extremes of the range.
    let mut observations = sample_observations(VECTOR_SEED, N_VECTORS / 2);
    let mut rng = SplitMix64::new(VECTOR_SEED);
    while observations.len() < N_VECTORS - 3 {
        let mut o = [0.0f32; OBS_LEN];
        for v in o.iter_mut() {
            *v = rng.range_f32(-FEATURE_LIMIT, FEATURE_LIMIT);
        }
        observations.push(Observation(o));
    }
    for v in [0.0, FEATURE_LIMIT, -FEATURE_LIMIT] {
        observations.push(Observation([v; OBS_LEN]));
    }
    for obs in observations {
        let q = blob.q_values(&obs);
        let feats: Vec<String> = obs
            .0
            .iter()
            .map(|v| format!("{:08x}", v.to_bits()))
            .collect();
        let qs: Vec<String> = q.raw().iter().map(|v| v.to_string()).collect();
        writeln!(
            text,
            "{} | {} | {}",
            feats.join(" "),
            qs.join(" "),
            q.argmax()
        )
        .unwrap();
    }
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data");
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(format!("{dir}/golden.tfdqn"), &bytes).unwrap();
    std::fs::write(format!("{dir}/golden_vectors.txt"), text).unwrap();
    println!(
        "wrote {} bytes, crc {:#010x}, {N_VECTORS} vectors",
        bytes.len(),
        blob.crc()
    );
}
