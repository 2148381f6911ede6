//! Writes the golden blobs and vectors under `runtime/tests/data/`: one
//! network on each observation contract.
//!
//! Run it only when the format or the arithmetic changes on purpose:
//! `cargo run -p tfdqn-runtime --features std --example make_golden`.
//! The golden tests never regenerate anything; they fail until this is run
//! and the new files are committed.

use std::fmt::Write as _;

use runtime::format::Envelope;
use runtime::host::{quantize, sample_observations, BlobMetadata, FloatNetwork, SplitMix64};
use runtime::observation::FEATURE_LIMIT;
use runtime::{ActionSet, Blob, Contract, Observation, OBS_LEN};

/// The recipe `runtime/tests/golden.rs` repeats to check the builder.
const WEIGHT_SEED: u64 = 0x601d;
const CALIBRATION_SEED: u64 = 0xca11;
const VECTOR_SEED: u64 = 0x7e57;
const N_VECTORS: usize = 64;

fn main() {
    // The v1 golden blob has the default shape; the v2 one reads 60
    // features, so the target's kernels are checked on both widths.
    let v1 = FloatNetwork::default_shape(ActionSet::Paper);
    let mut v2 = v1.clone();
    v2[0] = Contract::V2.len();
    write_golden(Contract::V1, &v1, "golden");
    write_golden(Contract::V2, &v2, "golden_v2");
}

/// Writes `<stem>.tfdqn` and `<stem>_vectors.txt` for a random network of
/// widths `shape` on `contract`.
fn write_golden(contract: Contract, shape: &[usize], stem: &str) {
    let set = ActionSet::Paper;
    let width = contract.len();
    let net = FloatNetwork::random(shape, WEIGHT_SEED);
    let qnet = quantize(&net, set, &sample_observations(CALIBRATION_SEED, 1000))
        .expect("the golden shapes quantise");
    let bytes = qnet.to_blob(&BlobMetadata::new(
        "golden",
        0,
        "make_golden",
        Envelope::PAPER,
    ));
    let blob = Blob::load(&bytes).expect("fresh blob loads");
    assert_eq!(blob.contract(), contract);

    let mut text = format!(
        "# Golden vectors for {stem}.tfdqn: one observation per line.\n\
         # f32 bits of the {width} features (hex) | int32 Q accumulators | action index\n",
    );
    // Encoded perceptions, then uniform vectors over the whole feature range
    // (a random network picks few actions on realistic inputs), then the
    // extremes of the range.
    let mut observations = sample_observations(VECTOR_SEED, N_VECTORS / 2);
    let mut rng = SplitMix64::new(VECTOR_SEED);
    while observations.len() < N_VECTORS - 3 {
        let mut o = [0.0f32; OBS_LEN];
        for v in o.iter_mut().take(width) {
            *v = rng.range_f32(-FEATURE_LIMIT, FEATURE_LIMIT);
        }
        observations.push(Observation(o));
    }
    for v in [0.0, FEATURE_LIMIT, -FEATURE_LIMIT] {
        let mut o = [0.0f32; OBS_LEN];
        o[..width].fill(v);
        observations.push(Observation(o));
    }
    for obs in observations {
        let q = blob.q_values(&obs);
        let feats: Vec<String> = obs.0[..width]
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
    std::fs::write(format!("{dir}/{stem}.tfdqn"), &bytes).unwrap();
    std::fs::write(format!("{dir}/{stem}_vectors.txt"), text).unwrap();
    println!(
        "{stem}: wrote {} bytes, crc {:#010x}, {N_VECTORS} vectors",
        bytes.len(),
        blob.crc()
    );
}
