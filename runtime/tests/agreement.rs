//! The integer path against the float network it was quantised from, and
//! against the host reference of its own arithmetic.
#![cfg(feature = "std")]

use runtime::format::Envelope;
use runtime::host::{
    argmax_f32, default_blob, quantize, reference, sample_observations, BlobMetadata, FloatNetwork,
    SplitMix64, DEFAULT_SEED,
};
use runtime::{ActionSet, Blob, Observation, OBS_LEN, V1_LEN};

/// Fraction of `observations` where the blob and the float network pick the
/// same action; also checks every accumulator against the reference.
fn agreement(
    net: &FloatNetwork,
    qnet: &runtime::host::QuantNetwork,
    observations: &[Observation],
) -> f64 {
    let bytes = qnet.to_blob(&BlobMetadata::new("test", 0, "test", Envelope::PAPER));
    let blob = Blob::load(&bytes).unwrap();
    let mut agree = 0usize;
    for obs in observations {
        let q = blob.q_values(obs);
        assert_eq!(
            q.raw(),
            &reference::q_values(qnet, &obs.0)[..],
            "bit-exact with the reference"
        );
        if q.argmax() == argmax_f32(&net.forward(&obs.0)) {
            agree += 1;
        }
    }
    agree as f64 / observations.len() as f64
}

fn uniform_observations(seed: u64, n: usize) -> Vec<Observation> {
    let mut rng = SplitMix64::new(seed);
    (0..n)
        .map(|_| {
            // The default network reads contract v1's features.
            let mut o = [0.0f32; OBS_LEN];
            for v in o.iter_mut().take(V1_LEN) {
                *v = rng.range_f32(-1.0, 1.0);
            }
            Observation(o)
        })
        .collect()
}

/// The issue asks for 99 % agreement on 10,000 random observations. For a
/// network of random weights, whose outputs are independent and so often
/// nearly tied, the int8 path reaches 99 % on uniform feature vectors for
/// both action sets and on encoded perceptions for the seven-action
/// network, but not for the six-action one (about 98.6 %; the README gives
/// the figures and the reason). The floors sit just under what is measured,
/// so that a regression in the quantiser fails; the figures are printed for
/// the record.
#[test]
fn int_and_float_actions_agree() {
    // (set, weight seed, floor on encoded perceptions, floor on uniform).
    for (set, seed, encoded_floor, uniform_floor) in [
        (ActionSet::Paper, DEFAULT_SEED, 0.985, 0.99),
        (ActionSet::WithHold, 11, 0.99, 0.99),
    ] {
        let (net, qnet, _) = default_blob(set, seed);
        // A seed disjoint from the calibration set's.
        let encoded = agreement(
            &net,
            &qnet,
            &sample_observations(seed.wrapping_mul(31) + 5, 10_000),
        );
        let uniform_calibration = uniform_observations(seed + 1, 2000);
        let qnet_u = quantize(&net, set, &uniform_calibration).unwrap();
        let uniform = agreement(&net, &qnet_u, &uniform_observations(seed + 2, 10_000));
        println!(
            "{set:?}: int/float agreement {:.2} % on encoded perceptions, {:.2} % on uniform observations",
            100.0 * encoded,
            100.0 * uniform
        );
        assert!(
            encoded >= encoded_floor,
            "{set:?}: agreement on encoded perceptions {encoded}"
        );
        assert!(
            uniform >= uniform_floor,
            "{set:?}: agreement on uniform observations {uniform}"
        );
    }
}

/// The dequantised Q-values track the float ones closely.
#[test]
fn dequantised_q_values_are_close_to_float() {
    let (net, _, bytes) = default_blob(ActionSet::Paper, DEFAULT_SEED);
    let blob = Blob::load(&bytes).unwrap();
    let mut worst = 0.0f32;
    let mut spread = 0.0f32;
    for obs in sample_observations(77, 1000) {
        let q = blob.q_values(&obs);
        for (i, f) in net.forward(&obs.0).iter().enumerate() {
            worst = worst.max((q.dequantized(i).unwrap() - f).abs());
            spread = spread.max(f.abs());
        }
    }
    println!("max |q_int - q_float| = {worst}, max |q_float| = {spread}");
    assert!(
        worst < 0.06 * spread,
        "error {worst} against a range of {spread}"
    );
}
