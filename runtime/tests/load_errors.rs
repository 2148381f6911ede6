//! Every loader check, one mutation each, with the exact error expected.
#![cfg(feature = "std")]

use runtime::format::{Body, Layer};
use runtime::host::rewrite;
use runtime::{Blob, Contract, LayerField, LoadError, RawBlob, V1_LEN};

static GOLDEN: &[u8] = include_bytes!("data/golden.tfdqn");

/// Re-writes the golden blob after `mutate`, with a valid CRC, and checks
/// that loading it fails with `expected`.
fn check(mutate: impl FnOnce(&mut Body<'static, Vec<Layer<'static>>>), expected: LoadError) {
    let bytes = rewrite(&RawBlob::parse(GOLDEN).unwrap(), mutate);
    let got = Blob::load(&bytes);
    assert_eq!(got, Err(expected), "expected {expected}");
    // Display says it in words, with the numbers.
    let text = expected.to_string();
    assert!(text.len() > 10, "{text}");
}

fn leak(v: Vec<u8>) -> &'static [u8] {
    Box::leak(v.into_boxed_slice())
}

fn f32s(vals: &[f32]) -> &'static [u8] {
    leak(vals.iter().flat_map(|v| v.to_le_bytes()).collect())
}

#[test]
fn unchanged_rewrite_loads() {
    let bytes = rewrite(&RawBlob::parse(GOLDEN).unwrap(), |_| {});
    assert_eq!(bytes, GOLDEN, "write(parse(golden)) is the identity");
}

#[test]
fn header_checks() {
    check(
        |b| b.header.spec_id ^= 1,
        LoadError::SpecMismatch {
            found: Contract::V1.id() ^ 1,
        },
    );
    // The refusal names what this runtime flies.
    let bytes = rewrite(&RawBlob::parse(GOLDEN).unwrap(), |b| b.header.spec_id ^= 1);
    let e = Blob::load(&bytes).unwrap_err().to_string();
    for c in Contract::ALL {
        assert!(
            e.contains(&format!("{} ({:#010x})", c.name(), c.id())),
            "{e}"
        );
    }
    check(
        |b| b.header.obs_len = 40,
        LoadError::ObsLenMismatch {
            found: 40,
            expected: V1_LEN,
        },
    );
    check(
        |b| b.header.action_set = 9,
        LoadError::UnknownActionSet { found: 9 },
    );
    // The header also says 7 actions but the last layer has 6.
    check(
        |b| b.header.action_set = 1,
        LoadError::OutputMismatch {
            expected: 7,
            found: 6,
        },
    );
}

#[test]
fn layer_count_checks() {
    check(|b| b.layers.clear(), LoadError::NoLayers);
    check(
        |b| {
            let l = b.layers[1];
            b.layers.insert(1, l);
            b.layers.insert(1, l);
        },
        LoadError::TooManyLayers { found: 5, max: 4 },
    );
}

#[test]
fn swapped_layers_are_shape_mismatches() {
    check(
        |b| b.layers.swap(0, 1),
        LoadError::ShapeMismatch {
            layer: 0,
            expected: V1_LEN,
            found: 64,
        },
    );
    // The 64 -> 6 head moved into the middle has no requantisation arrays.
    check(
        |b| b.layers.swap(1, 2),
        LoadError::BufferLength {
            layer: 1,
            field: LayerField::Multipliers,
            expected: 24,
            found: 0,
        },
    );
    // A duplicated hidden layer chains (64 -> 64), but its copy's
    // multipliers were made for the scale of the layer before the original.
    let e = refuse(|b| {
        let hidden = b.layers[1];
        b.layers.insert(1, hidden);
    });
    assert!(
        matches!(e, LoadError::MultiplierMismatch { layer: 2, .. }),
        "{e}"
    );
}

#[test]
fn layer_descriptor_checks() {
    check(
        |b| b.layers[1].kind = 3,
        LoadError::UnsupportedLayer { layer: 1, kind: 3 },
    );
    check(
        |b| b.layers[0].activation = 7,
        LoadError::UnsupportedActivation {
            layer: 0,
            activation: 7,
        },
    );
    check(
        |b| b.layers[2].activation = 1,
        LoadError::FinalActivation { activation: 1 },
    );
    check(
        |b| b.layers[1].out_len = 0,
        LoadError::EmptyLayer { layer: 1 },
    );
    check(
        |b| b.layers[1].out_len = 200,
        LoadError::TooWide {
            layer: 1,
            width: 200,
            max: 128,
        },
    );
    check(
        |b| b.layers[1].in_len = 63,
        LoadError::ShapeMismatch {
            layer: 1,
            expected: 64,
            found: 63,
        },
    );
}

#[test]
fn buffer_length_checks() {
    let cases: [(usize, LayerField, usize, usize); 5] = [
        (0, LayerField::Weights, 41 * 64, 41 * 64 - 1),
        (1, LayerField::WeightScales, 256, 252),
        (1, LayerField::Bias, 256, 260),
        (0, LayerField::Multipliers, 256, 0),
        (2, LayerField::Shifts, 0, 1),
    ];
    for (layer, field, expected, found) in cases {
        check(
            |b| {
                let l = &mut b.layers[layer];
                let junk = leak(vec![0; found]);
                match field {
                    LayerField::Weights => l.weights = junk,
                    LayerField::WeightScales => l.weight_scales = junk,
                    LayerField::Bias => l.bias = junk,
                    LayerField::Multipliers => l.multipliers = junk,
                    LayerField::Shifts => l.shifts = junk,
                    _ => unreachable!(),
                }
            },
            LoadError::BufferLength {
                layer,
                field,
                expected,
                found,
            },
        );
    }
    check(
        |b| b.input.zero_points = leak(vec![0; 3]),
        LoadError::BufferLength {
            layer: 0,
            field: LayerField::InputZeroPoints,
            expected: V1_LEN,
            found: 3,
        },
    );
}

#[test]
fn scale_checks() {
    let mut scales = vec![0.01f32; V1_LEN];
    scales[5] = -2.0;
    let negative = f32s(&scales);
    check(
        |b| b.input.scales = negative,
        LoadError::BadInputScale {
            feature: 5,
            scale: -2.0,
        },
    );
    scales[5] = f32::NAN;
    let nan_scales = f32s(&scales);
    // NaN != NaN, so compare that one through its words.
    let err = refuse(|b| b.input.scales = nan_scales);
    assert_eq!(
        err.to_string(),
        "input feature 5 scale NaN is outside [5.421011e-20, 4]"
    );
    // Positive and finite, but subnormal or coarser than the feature range:
    // they used to load as valid.
    for bad in [1e-45f32, 1e-30, 3e38, 4.5] {
        scales[5] = bad;
        let crafted = f32s(&scales);
        check(
            |b| b.input.scales = crafted,
            LoadError::BadInputScale {
                feature: 5,
                scale: bad,
            },
        );
    }
}

/// Loads the golden blob after `mutate` and returns the refusal.
fn refuse(mutate: impl FnOnce(&mut Body<'static, Vec<Layer<'static>>>)) -> LoadError {
    Blob::load(&rewrite(&RawBlob::parse(GOLDEN).unwrap(), mutate))
        .expect_err("the crafted blob should be refused")
}

#[test]
fn scales_must_agree_with_the_integer_arithmetic() {
    // All-zero multipliers: every hidden unit would output its zero point.
    let zeros = leak(vec![0u8; 4 * 64]);
    let e = refuse(|b| b.layers[0].multipliers = zeros);
    assert!(
        matches!(e, LoadError::MultiplierMismatch { layer: 0, channel: 0, stored, expected }
            if stored == 0.0 && expected > 0.0),
        "{e}"
    );
    // An output scale that contradicts the next layer's multipliers.
    let e = refuse(|b| b.layers[1].output.scale *= 2.0);
    assert!(
        matches!(e, LoadError::MultiplierMismatch { layer: 1, channel: 0, stored, expected }
            if (stored / expected - 2.0).abs() < 1e-3),
        "{e}"
    );
    // The Q-value scale of the last layer.
    let e = refuse(|b| b.layers[2].output.scale *= 1.5);
    assert!(
        matches!(e, LoadError::OutputScaleMismatch { found, expected }
            if (found / expected - 1.5).abs() < 1e-3),
        "{e}"
    );
    assert!(e.to_string().contains("input times weight scale"), "{e}");
}

#[test]
fn gate_and_envelope_checks() {
    check(
        |b| {
            b.metadata.gate.states = 10;
            b.metadata.gate.agreeing = 11;
        },
        LoadError::BadGate {
            states: 10,
            agreeing: 11,
            min_agreement_ppm: 0,
        },
    );
    check(
        |b| b.metadata.gate.min_agreement_ppm = 1_000_001,
        LoadError::BadGate {
            states: 0,
            agreeing: 0,
            min_agreement_ppm: 1_000_001,
        },
    );
    type Mutation = fn(&mut runtime::format::Envelope);
    let cases: [(Mutation, &str); 20] = [
        (|e| e.vehicles[0].step_m = 0.0, "step_m"),
        // Valid floats that no vehicle has: the firmware would fly them.
        (|e| e.vehicles[0].h_max_m = 3.4e38, "h_max_m"),
        (|e| e.vehicles[0].h_min_m = 2e4, "h_min_m"),
        (|e| e.vehicles[0].step_m = 1e5, "step_m"),
        (|e| e.vehicles[0].n_levels = 200, "n_levels"),
        (|e| e.side_m = [100.0, 1e9], "side_m"),
        (|e| e.target_speed = [0.5, f32::INFINITY], "target_speed"),
        (|e| e.vehicles[0].h_min_m = f32::NAN, "h_min_m"),
        (|e| e.vehicles[0].h_max_m = 4.0, "h_max_m"),
        (|e| e.vehicles[0].n_levels = 1, "n_levels"),
        (|e| e.vehicles[0].footprint = 9, "footprint"),
        (
            |e| e.vehicles[0].fov_half_angle_deg = 90.0,
            "fov_half_angle_deg",
        ),
        (|e| e.n_vehicles = 0, "n_vehicles"),
        (|e| e.n_vehicles = 5, "n_vehicles"),
        // An unused slot must be empty.
        (|e| e.vehicles[1].n_levels = 8, "vehicles"),
        // A second vehicle is checked as the first is.
        (
            |e| {
                e.n_vehicles = 2;
                e.vehicles[1] = runtime::format::TrainedVehicle {
                    h_max_m: 1.0,
                    ..e.vehicles[0]
                };
            },
            "h_max_m",
        ),
        (
            |e| {
                e.n_vehicles = 4;
                e.vehicles = [runtime::format::TrainedVehicle::PAPER; 4];
                e.vehicles[3].fov_half_angle_deg = -1.0;
            },
            "fov_half_angle_deg",
        ),
        (|e| e.side_m = [100.0, 50.0], "side_m"),
        (|e| e.target_speed = [-1.0, 1.0], "target_speed"),
        (|e| e.buildings = [5, 3], "buildings"),
    ];
    for (mutate, field) in cases {
        check(
            |b| mutate(&mut b.metadata.envelope),
            LoadError::BadEnvelope { field },
        );
    }
}

#[test]
fn quantisation_checks() {
    check(
        |b| b.layers[1].output.scale = -1.0,
        LoadError::BadOutputScale {
            layer: 1,
            scale: -1.0,
        },
    );
    let mut ws = vec![0.01f32; 64];
    ws[9] = 0.0;
    let zero_scale = f32s(&ws);
    check(
        |b| b.layers[0].weight_scales = zero_scale,
        LoadError::BadWeightScale {
            layer: 0,
            channel: 9,
            scale: 0.0,
        },
    );
    let mut ws = vec![0.01f32; 6];
    ws[4] = 0.02;
    let uneven = f32s(&ws);
    check(
        |b| b.layers[2].weight_scales = uneven,
        LoadError::NonUniformOutputScale { channel: 4 },
    );
    check(
        |b| b.layers[2].output.zero_point = 3,
        LoadError::OutputZeroPoint { found: 3 },
    );
    let mut m: Vec<u8> = GOLDEN_MULTIPLIERS.with(|v| v.clone());
    m[8..12].copy_from_slice(&(-7i32).to_le_bytes());
    let neg = leak(m);
    check(
        |b| b.layers[0].multipliers = neg,
        LoadError::MultiplierOutOfRange {
            layer: 0,
            channel: 2,
            found: -7,
        },
    );
    let mut s = vec![0xffu8; 64];
    s[63] = 31;
    let big_shift = leak(s);
    check(
        |b| b.layers[1].shifts = big_shift,
        LoadError::ShiftOutOfRange {
            layer: 1,
            channel: 63,
            found: 31,
        },
    );
}

thread_local! {
    static GOLDEN_MULTIPLIERS: Vec<u8> = RawBlob::parse(GOLDEN).unwrap().body.layers.kept[0].multipliers.to_vec();
}
