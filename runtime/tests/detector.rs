//! The detector: bit for bit against the host's reference, every loader
//! check by one mutation, hostile bytes, and where a detection lands.
#![cfg(feature = "std")]

use runtime::detector::format::{ConvLayer, DetectorBody, DetectorMetadata};
use runtime::detector::{self, DetectError, Detections, Detector, DetectorLoadError};
use runtime::format::QuantParams;
use runtime::host::detector::{
    quantize_detector, FloatConv, FloatDetector, QuantDetector, FOMO_LAYERS,
};
use runtime::host::SplitMix64;
use runtime::LayerField;

const META: DetectorMetadata<'static> = DetectorMetadata {
    scenario: "test",
    frames: 0,
    tool_version: "test",
};

/// A frame of `side` with blobs of light and dark, drawn from `seed`.
fn frame(side: usize, seed: u64) -> Vec<u8> {
    let mut rng = SplitMix64::new(seed);
    let spots: Vec<(f32, f32, f32)> = (0..6)
        .map(|_| {
            (
                rng.next_f32() * side as f32,
                rng.next_f32() * side as f32,
                rng.next_f32() * 255.0,
            )
        })
        .collect();
    (0..side * side)
        .map(|i| {
            let (r, c) = ((i / side) as f32, (i % side) as f32);
            let near = spots
                .iter()
                .find(|(sr, sc, _)| (sr - r).abs() < 3.0 && (sc - c).abs() < 2.0);
            near.map_or((rng.next_f32() * 120.0) as u8, |s| s.2 as u8)
        })
        .collect()
}

fn resampled(det: &Detector<'_>, f: &[u8], side: usize, footprint: f32) -> (Vec<i8>, usize) {
    let m = detector::input_side(side, footprint, det.gsd_m(), det.max_side());
    let mut q = vec![0i8; m * m];
    detector::resample(f, side, m, &mut q);
    (q, m)
}

/// The FOMO-shaped detector, random weights, quantised on a few frames.
fn quantised(seed: u64) -> QuantDetector {
    let mut net = FloatDetector::random(&FOMO_LAYERS, 0.5, 96, seed);
    for l in &mut net.layers {
        for (i, b) in l.bias.iter_mut().enumerate() {
            *b = 0.05 * (i as f32 - 2.0);
        }
    }
    let calibration: Vec<(Vec<i8>, usize)> = (0..4)
        .map(|k| {
            let f = frame(96, 100 + k);
            let mut q = vec![0i8; 96 * 96];
            detector::resample(&f, 96, 96, &mut q);
            (q, 96)
        })
        .collect();
    quantize_detector(&net, &calibration, 0.0)
}

#[test]
fn heat_maps_equal_the_reference_bit_for_bit() {
    let q = quantised(7);
    let bytes = q.to_blob(META);
    let det = Detector::load(&bytes).unwrap();
    let mut scratch = vec![0i8; det.scratch_len()];
    // Frames of several sides and footprints: every resampled size from
    // the floor of 8 to the whole frame.
    for (k, (side, footprint)) in [
        (96, 46.2),
        (96, 5.8),
        (96, 23.0),
        (64, 30.0),
        (96, 200.0),
        (32, 14.0),
    ]
    .into_iter()
    .enumerate()
    {
        let f = frame(side, k as u64);
        let (input, m) = resampled(&det, &f, side, footprint);
        let (want, want_side) = q.reference_heat(&input, m);
        let (heat, cells, got_m) = det.heat_map(&f, side, footprint, &mut scratch).unwrap();
        assert_eq!(
            (got_m, cells),
            (m, want_side),
            "side {side} footprint {footprint}"
        );
        assert_eq!(heat, want.as_slice(), "side {side} footprint {footprint}");
        // A random network's logits are not all one value.
        assert!(want.iter().any(|&v| v != want[0]), "side {side}");
    }
}

#[test]
fn resampling_averages_and_keeps_sizes() {
    // 4 x 4 to 2 x 2: each output the rounded mean of a 2 x 2 block.
    let f: Vec<u8> = (0..16).map(|i| (i * 10) as u8).collect();
    let mut out = [0i8; 4];
    detector::resample(&f, 4, 2, &mut out);
    let means = [25, 45, 105, 125]; // (0+10+40+50)/4 = 25, ...
    let got: Vec<i32> = out.iter().map(|&v| i32::from(v) + 128).collect();
    assert_eq!(got, means);
    assert_eq!(detector::input_side(96, 46.19, 0.5, 96), 92);
    assert_eq!(detector::input_side(96, 5.77, 0.5, 96), 12);
    assert_eq!(detector::input_side(96, 2.0, 0.5, 96), 8, "the floor");
    assert_eq!(
        detector::input_side(96, 69.3, 0.5, 96),
        96,
        "the frame's own side"
    );
    assert_eq!(detector::input_side(96, f32::NAN, 0.5, 96), 8);
}

/// A one-layer detector whose logit is the pixel's brightness, at one
/// pixel a cell: a bright spot is a detection where the spot is.
fn brightness_detector() -> Vec<u8> {
    let head = FloatConv {
        in_ch: 1,
        out_ch: 1,
        kernel: 1,
        stride: 1,
        relu: false,
        weights: vec![1.0],
        bias: vec![0.0],
    };
    let net = FloatDetector {
        layers: vec![head],
        gsd_m: 1.0,
        max_side: 32,
    };
    let calibration = [((0..=255).map(|v: i32| (v - 128) as i8).collect(), 16)];
    let mut q = quantize_detector(&net, &calibration[..1], 0.5);
    q.max_side = 32;
    q.to_blob(META)
}

#[test]
fn a_detection_lands_where_the_car_is() {
    let bytes = brightness_detector();
    let det = Detector::load(&bytes).unwrap();
    let mut scratch = vec![0i8; det.scratch_len()];
    let mut out = Detections::new();
    let side = 32;
    let mut f = vec![20u8; side * side];
    // A bright pixel at row 5, column 20, a dimmer one at row 25, column 3.
    f[5 * side + 20] = 250;
    f[25 * side + 3] = 200;
    det.detect(&f, side, 32.0, &mut scratch, &mut out).unwrap();
    assert_eq!(out.len(), 2, "{out:?}");
    let d = out[0];
    assert_eq!((d.row_px, d.col_px), (5.5, 20.5));
    // 32 m a side, 1 m a pixel: 10.5 m north and 4.5 m east of the centre.
    assert_eq!((d.north_m, d.east_m), (10.5, 4.5));
    assert!(out[1].level < d.level);
    assert_eq!((out[1].row_px, out[1].col_px), (25.5, 3.5));
    // Nothing bright, nothing found.
    det.detect(&vec![20u8; side * side], side, 32.0, &mut scratch, &mut out)
        .unwrap();
    assert!(out.is_empty());
}

#[test]
fn bad_frames_and_scratch_are_errors() {
    let bytes = brightness_detector();
    let det = Detector::load(&bytes).unwrap();
    let mut out = Detections::new();
    let mut small = vec![0i8; det.scratch_len() - 1];
    let f = vec![0u8; 32 * 32];
    let err = det.detect(&f, 32, 32.0, &mut small, &mut out).unwrap_err();
    assert_eq!(
        err,
        DetectError::ScratchTooSmall {
            needed: det.scratch_len(),
            given: det.scratch_len() - 1
        }
    );
    let mut scratch = vec![0i8; det.scratch_len()];
    assert_eq!(
        det.detect(&f[1..], 32, 32.0, &mut scratch, &mut out),
        Err(DetectError::BadFrame {
            side: 32,
            len: 1023
        })
    );
    assert_eq!(
        det.detect(&f, 32, f32::NAN, &mut scratch, &mut out),
        Err(DetectError::BadFootprint)
    );
    assert_eq!(
        det.detect(&[0; 16], 4, 4.0, &mut scratch, &mut out),
        Err(DetectError::BadFrame { side: 4, len: 16 })
    );
}

/// The quantised detector's blob after `mutate`, written with a fresh CRC
/// (`QuantDetector::to_blob_with`): loading it must fail with `expected`.
fn check(
    mutate: impl FnOnce(&mut DetectorBody<'_, Vec<ConvLayer<'_>>>),
    expected: DetectorLoadError,
) {
    let q = quantised(3);
    assert!(
        Detector::load(&q.to_blob(META)).is_ok(),
        "unmutated, it loads"
    );
    let bytes = q.to_blob_with(META, mutate);
    assert_eq!(Detector::load(&bytes), Err(expected), "expected {expected}");
    assert!(expected.to_string().len() > 10);
}

#[test]
fn every_loader_check_refuses_its_mutation() {
    use DetectorLoadError::*;
    check(
        |b| b.header.version = 9,
        UnsupportedVersion {
            found: 9,
            supported: 1,
        },
    );
    check(|b| b.max_side = 4, BadMaxSide { found: 4 });
    check(|b| b.gsd_m = -1.0, BadGsd { found: -1.0 });
    check(|b| b.layers.clear(), NoLayers);
    check(
        |b| b.layers[0].kind = 0,
        UnsupportedLayer { layer: 0, kind: 0 },
    );
    check(
        |b| b.layers[2].activation = 7,
        UnsupportedActivation {
            layer: 2,
            activation: 7,
        },
    );
    check(
        |b| b.layers[5].activation = 1,
        FinalActivation { activation: 1 },
    );
    check(
        |b| b.layers[1].kernel = 5,
        BadKernel {
            layer: 1,
            kernel: 5,
        },
    );
    check(
        |b| b.layers[1].stride = 3,
        BadStride {
            layer: 1,
            stride: 3,
        },
    );
    check(
        |b| b.layers[0].in_ch = 3,
        ChannelMismatch {
            layer: 0,
            expected: 1,
            found: 3,
        },
    );
    check(
        |b| b.layers[1].out_ch = 0,
        BadChannels { layer: 1, found: 0 },
    );
    check(
        |b| {
            b.layers.pop();
        },
        FinalActivation { activation: 1 },
    );
    check(
        |b| b.layers[0].weights = &[0u8; 3],
        BufferLength {
            layer: 0,
            field: LayerField::Weights,
            expected: 72,
            found: 3,
        },
    );
    check(
        |b| b.layers[3].shifts = &[],
        BufferLength {
            layer: 3,
            field: LayerField::Shifts,
            expected: 32,
            found: 0,
        },
    );
    check(
        |b| b.layers[2].weight_scales = &[0u8; 128],
        BadWeightScale {
            layer: 2,
            channel: 0,
        },
    );
    check(
        |b| b.layers[4].multipliers = &[1u8; 128],
        BadRequant {
            layer: 4,
            channel: 0,
        },
    );
    check(
        |b| {
            b.layers[5].output = QuantParams {
                scale: f32::INFINITY,
                zero_point: 0,
            }
        },
        BadOutputScale { layer: 5 },
    );
    let needed = quantised(3).scratch_len();
    check(
        |b| b.scratch_len += 1,
        ScratchMismatch {
            declared: needed as u32 + 1,
            needed,
        },
    );
}

#[test]
fn framing_errors_are_named() {
    let bytes = quantised(5).to_blob(META);
    assert!(Detector::load(&bytes).is_ok());
    let mut bad = bytes.clone();
    bad[30] ^= 0x40;
    assert!(matches!(
        Detector::load(&bad),
        Err(DetectorLoadError::BadCrc { .. }) | Err(DetectorLoadError::Malformed)
    ));
    let mut longer = bytes.clone();
    longer.push(0);
    assert_eq!(
        Detector::load(&longer),
        Err(DetectorLoadError::TrailingBytes { count: 1 })
    );
    assert_eq!(
        Detector::load(&bytes[..bytes.len() - 2]),
        Err(DetectorLoadError::Truncated {
            len: bytes.len() - 2
        })
    );
    // A policy blob is not a detector, and a detector is not a policy.
    let policy = include_bytes!("data/golden.tfdqn");
    assert_eq!(
        Detector::load(policy),
        Err(DetectorLoadError::BadMagic { found: *b"TFDQ" })
    );
    assert!(matches!(
        runtime::Blob::load(&bytes),
        Err(runtime::LoadError::BadMagic { .. })
    ));
}

#[test]
fn hostile_bytes_never_panic() {
    let bytes = quantised(9).to_blob(META);
    let mut rng = SplitMix64::new(11);
    let f = frame(96, 1);
    let mut out = Detections::new();
    for round in 0..400 {
        let mut b = bytes.clone();
        match round % 3 {
            0 => {
                let n = 1 + (rng.next_u64() % 4) as usize;
                for _ in 0..n {
                    let i = (rng.next_u64() as usize) % b.len();
                    b[i] = rng.next_u64() as u8;
                }
            }
            1 => b.truncate((rng.next_u64() as usize) % b.len()),
            _ => {
                b = (0..(rng.next_u64() % 300) as usize)
                    .map(|_| rng.next_u64() as u8)
                    .collect()
            }
        }
        if let Ok(det) = Detector::load(&b) {
            let mut scratch = vec![0i8; det.scratch_len()];
            let _ = det.detect(&f, 96, 40.0, &mut scratch, &mut out);
        };
    }
}

/// The shipped detector on its golden frames gives, on this host, the
/// heat maps and detections `detector_vectors.txt` keeps (which the
/// Cortex-M4F check compares too): a change to the arithmetic, the
/// resampling or the peaks shows here first.
#[test]
fn the_shipped_detector_gives_its_golden_vectors() {
    static DETECTOR: &[u8] = include_bytes!("../../policies/detector.tfdet");
    static FRAMES: &[u8] = include_bytes!("data/detector_frames.bin");
    static VECTORS: &str = include_str!("data/detector_vectors.txt");
    let det = Detector::load(DETECTOR).unwrap();
    let mut scratch = vec![0i8; det.scratch_len()];
    let mut found = Detections::new();
    let lines: Vec<&str> = VECTORS.lines().filter(|l| !l.starts_with('#')).collect();
    assert_eq!(lines.len(), FRAMES.len() / (96 * 96));
    let mut any = 0;
    for (line, frame) in lines.iter().zip(FRAMES.chunks_exact(96 * 96)) {
        let parts: Vec<&str> = line.split('|').map(str::trim).collect();
        let footprint = f32::from_bits(u32::from_str_radix(parts[0], 16).unwrap());
        let (heat, _, _) = det.heat_map(frame, 96, footprint, &mut scratch).unwrap();
        let digest = detector::fnv1a(heat.iter().map(|&v| v as u8));
        assert_eq!(format!("{digest:08x}"), parts[1], "{line}");
        det.detect(frame, 96, footprint, &mut scratch, &mut found)
            .unwrap();
        let got: Vec<String> = found
            .iter()
            .map(|d| {
                format!(
                    "{:08x} {:08x} {}",
                    d.row_px.to_bits(),
                    d.col_px.to_bits(),
                    d.level
                )
            })
            .collect();
        assert_eq!(got.join(" "), parts[2], "{line}");
        any += found.len();
    }
    assert!(any > 0, "the golden frames show cars");
}
