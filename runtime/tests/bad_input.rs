//! Bad input never panics: mutated, truncated, extended and re-framed blobs,
//! every loader check by name, and `encode` on absurd perceptions.
//!
//! Deterministic: every generator below is seeded.

use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};
use runtime::{
    encode, Arena, Blob, LoadError, Observation, Obstacle, Perception, RawBlob, Tracker,
    VehicleSpec,
};

static GOLDEN: &[u8] = include_bytes!("data/golden.tfdqn");

/// Mutations, drawn from SplitMix64.
struct Rng(base::SplitMix64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0.next_u64()
    }
    fn below(&mut self, n: usize) -> usize {
        self.0.below(n)
    }
}

fn reframe(body: &[u8]) -> Vec<u8> {
    let mut out = body.to_vec();
    out.extend_from_slice(&runtime::format::CRC32.checksum(body).to_le_bytes());
    out
}

/// Loads `bytes`; a blob that loads must also decide without panicking.
fn exercise(bytes: &[u8]) -> Result<(), LoadError> {
    let blob = Blob::load(bytes)?;
    let obs = Observation([0.5; runtime::OBS_LEN]);
    let q = blob.q_values(&obs);
    assert!(q.argmax() < blob.action_set().len());
    Ok(())
}

#[derive(Default, Debug)]
struct Tally {
    loaded: usize,
    refused: usize,
}

impl Tally {
    fn add(&mut self, r: Result<(), LoadError>) {
        match r {
            Ok(()) => self.loaded += 1,
            Err(e) => {
                // Every error says something in words.
                assert!(!e.to_string().is_empty());
                self.refused += 1;
            }
        }
    }
    fn total(&self) -> usize {
        self.loaded + self.refused
    }
}

/// 120,000 mutated blobs in four families. Raw bit flips must all be caught
/// (by the CRC if nothing earlier); flips under a fixed-up CRC reach the
/// structural and semantic checks and may load (a flipped weight is still a
/// valid network), in which case the blob must decide.
#[test]
fn one_hundred_thousand_mutated_blobs() {
    let raw = RawBlob::parse(GOLDEN).unwrap();
    let body = &GOLDEN[..raw.body_len];
    let mut rng = Rng(base::SplitMix64::new(0xf022));
    let mut tally = Tally::default();
    let mut buf = Vec::with_capacity(GOLDEN.len() + 64);
    for i in 0..120_000usize {
        buf.clear();
        match i % 4 {
            // Bit flips of the framed blob: never loads.
            0 => {
                buf.extend_from_slice(GOLDEN);
                for _ in 0..1 + rng.below(3) {
                    let bit = rng.below(buf.len() * 8);
                    buf[bit / 8] ^= 1 << (bit % 8);
                }
                let r = exercise(&buf);
                assert!(r.is_err(), "a flipped blob loaded (iteration {i})");
                tally.add(r);
            }
            // Bit flips and byte stores in the body, CRC fixed up.
            1 => {
                let mut b = body.to_vec();
                for _ in 0..1 + rng.below(4) {
                    let at = rng.below(b.len());
                    if rng.below(2) == 0 {
                        b[at] ^= 1 << rng.below(8);
                    } else {
                        b[at] = rng.next() as u8;
                    }
                }
                buf = reframe(&b);
                tally.add(exercise(&buf));
            }
            // Truncations, framed and re-framed.
            2 => {
                let r = if rng.below(2) == 0 {
                    exercise(&GOLDEN[..rng.below(GOLDEN.len())])
                } else {
                    exercise(&reframe(&body[..rng.below(body.len())]))
                };
                assert!(r.is_err(), "a truncated blob loaded (iteration {i})");
                tally.add(r);
            }
            // Extensions: random bytes after the CRC, or inside the framing.
            _ => {
                let n = 1 + rng.below(32);
                let extra: Vec<u8> = (0..n).map(|_| rng.next() as u8).collect();
                let r = if rng.below(2) == 0 {
                    buf.extend_from_slice(GOLDEN);
                    buf.extend_from_slice(&extra);
                    let r = exercise(&buf);
                    assert_eq!(r, Err(LoadError::TrailingBytes { count: n }));
                    r
                } else {
                    let mut b = body.to_vec();
                    b.extend_from_slice(&extra);
                    exercise(&reframe(&b))
                };
                assert!(r.is_err());
                tally.add(r);
            }
        }
    }
    println!("{tally:?}");
    assert_eq!(tally.total(), 120_000);
    // Fixed-up flips in weight bytes load; if none did, the mutator would be broken.
    assert!(tally.loaded > 1000, "{tally:?}");
}

/// Arbitrary bytes, and the golden prefix followed by arbitrary bytes.
#[test]
fn arbitrary_bytes_never_panic() {
    let config = Config {
        cases: 20_000,
        rng_seed: RngSeed::Fixed(0x5eed),
        failure_persistence: None,
        ..Config::default()
    };
    proptest!(config, |(bytes in proptest::collection::vec(any::<u8>(), 0..256), keep in 0usize..200)| {
        prop_assert!(exercise(&bytes).is_err());
        let mut framed = GOLDEN[..keep.min(GOLDEN.len())].to_vec();
        framed.extend_from_slice(&bytes);
        let _ = exercise(&framed);
        let _ = exercise(&reframe(&framed));
    });
}

#[test]
fn short_and_foreign_blobs_name_their_fault() {
    assert_eq!(Blob::load(&[]), Err(LoadError::Truncated { len: 0 }));
    assert_eq!(Blob::load(b"TF"), Err(LoadError::Truncated { len: 2 }));
    assert_eq!(Blob::load(b"TFDQ"), Err(LoadError::Truncated { len: 4 }));
    assert_eq!(
        Blob::load(b"PK\x03\x04rest"),
        Err(LoadError::BadMagic {
            found: *b"PK\x03\x04"
        })
    );
    assert_eq!(
        Blob::load(b"X"),
        Err(LoadError::BadMagic {
            found: [b'X', 0, 0, 0]
        })
    );
    // A version 1 blob (no gate or envelope in its metadata), a version 2
    // one (one vehicle in its envelope) and a future one.
    for found in [1u8, 2, 4] {
        let bytes = [b'T', b'F', b'D', b'Q', found, b'r', b'e', b's', b't'];
        assert_eq!(
            Blob::load(&bytes),
            Err(LoadError::UnsupportedVersion {
                found: u16::from(found),
                supported: 3
            })
        );
    }
    let mut flipped = GOLDEN.to_vec();
    let last = flipped.len() - 1;
    flipped[last] ^= 0x80;
    assert!(matches!(
        Blob::load(&flipped),
        Err(LoadError::BadCrc { .. })
    ));
}

fn spec() -> VehicleSpec {
    VehicleSpec {
        step_m: 1.0,
        h_min_m: 10.0,
        h_max_m: 60.0,
        n_levels: 11,
        fov_half_angle_rad: 0.6,
        margin_m: 0.0,
        hold_enabled: false,
    }
}

fn any_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        Just(f32::NAN),
        Just(f32::INFINITY),
        Just(f32::NEG_INFINITY),
        Just(f32::MAX),
        Just(f32::MIN),
        Just(0.0f32),
        Just(-0.0f32),
        Just(f32::MIN_POSITIVE),
        -1e6f32..1e6f32,
        any::<f32>(),
    ]
}

/// `encode` on extreme perceptions: always finite, always in range, and a
/// full obstacle buffer refuses the extra obstacle instead of panicking.
#[test]
fn encode_survives_extreme_perceptions() {
    let config = Config {
        cases: 20_000,
        rng_seed: RngSeed::Fixed(0xe4c0),
        failure_persistence: None,
        ..Config::default()
    };
    let fields = (
        proptest::array::uniform3(any_f32()),
        proptest::option::of(proptest::array::uniform3(any_f32())),
        proptest::collection::vec(proptest::array::uniform4(any_f32()), 0..24),
        proptest::array::uniform4(any_f32()),
        proptest::array::uniform5(any_f32()),
        any::<u32>(),
        any::<u16>(),
    );
    proptest!(config, |((uav, target, obstacles, arena, vehicle, tick, levels) in fields)| {
        let spec = VehicleSpec {
            step_m: vehicle[0],
            h_min_m: vehicle[1],
            h_max_m: vehicle[2],
            n_levels: levels,
            fov_half_angle_rad: vehicle[3],
            margin_m: vehicle[4],
            ..spec()
        };
        let arena = Arena { min_m: [arena[0], arena[1]], max_m: [arena[2], arena[3]] };
        let mut p = Perception::new(tick, uav, arena, spec);
        p.target_from_uav_m = target;
        let mut refused = 0;
        for o in &obstacles {
            if p.push_obstacle(Obstacle::new(o[0], o[1], o[2], o[3])).is_err() {
                refused += 1;
            }
        }
        prop_assert_eq!(refused, obstacles.len().saturating_sub(runtime::MAX_OBSTACLES));
        let mut tracker = Tracker::new();
        tracker.update(&p);
        p.tick = p.tick.wrapping_add(3);
        p.target_from_uav_m = None;
        tracker.update(&p);
        let obs = encode(&p, &tracker, &runtime::Context::default());
        prop_assert!(obs.0.iter().all(|v| v.is_finite() && v.abs() <= runtime::observation::FEATURE_LIMIT));
        let _ = runtime::shield::safe_actions(&p, runtime::ActionSet::WithHold);
        let blob = Blob::load(GOLDEN).unwrap();
        let mut agent = runtime::Agent::new(blob);
        let d = agent.step(&p);
        prop_assert!(d.action.index() < 6);
    });
}
