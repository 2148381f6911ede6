//! Format stability: the committed golden blob still loads and decides
//! exactly as it did when it was written. Nothing here regenerates the files
//! (`examples/make_golden.rs` does, on purpose only).

use runtime::{format, ActionSet, Blob, Contract, Observation, RawBlob, OBS_LEN, V1_LEN};

static GOLDEN: &[u8] = include_bytes!("data/golden.tfdqn");
static VECTORS: &str = include_str!("data/golden_vectors.txt");
/// The golden blob and vectors as the builder wrote them before it rounded
/// weights with error feedback (round to nearest): same format, older
/// weights. A blob already in the field must keep loading and deciding
/// exactly as it did.
/// A network on observation contract v2 (60 features) and its vectors.
static GOLDEN_V2: &[u8] = include_bytes!("data/golden_v2.tfdqn");
static VECTORS_V2: &str = include_str!("data/golden_v2_vectors.txt");
static LEGACY: &[u8] = include_bytes!("data/legacy_nearest.tfdqn");
static LEGACY_VECTORS: &str = include_str!("data/legacy_nearest_vectors.txt");

struct Vector {
    obs: Observation,
    q: Vec<i32>,
    action: usize,
}

fn vectors() -> Vec<Vector> {
    parse_vectors(VECTORS)
}

fn parse_vectors(text: &str) -> Vec<Vector> {
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|line| {
            let parts: Vec<&str> = line.split('|').map(str::trim).collect();
            assert_eq!(parts.len(), 3, "bad vector line {line}");
            let feats: Vec<f32> = parts[0]
                .split_whitespace()
                .map(|h| f32::from_bits(u32::from_str_radix(h, 16).unwrap()))
                .collect();
            // A blob's vectors: its contract's first features.
            let mut obs = [0.0f32; OBS_LEN];
            obs[..feats.len()].copy_from_slice(&feats);
            Vector {
                obs: Observation(obs),
                q: parts[1]
                    .split_whitespace()
                    .map(|v| v.parse().unwrap())
                    .collect(),
                action: parts[2].parse().unwrap(),
            }
        })
        .collect()
}

#[test]
fn golden_blob_loads_with_the_expected_header() {
    let blob = Blob::load(GOLDEN).unwrap();
    let h = blob.header();
    assert_eq!(h.magic, format::MAGIC);
    assert_eq!(h.version, format::FORMAT_VERSION);
    assert_eq!(h.spec_id, Contract::V1.id());
    assert_eq!(blob.contract(), Contract::V1);
    assert_eq!(blob.action_set(), ActionSet::Paper);
    let shapes: Vec<(usize, usize, bool)> = blob
        .layers()
        .iter()
        .map(|l| (l.in_len(), l.out_len(), l.relu()))
        .collect();
    assert_eq!(shapes, [(V1_LEN, 64, true), (64, 64, true), (64, 6, false)]);
    assert_eq!(blob.metadata().scenario, "golden");
    assert_eq!(blob.crc(), 0xb0bb_cdf3);
    assert_eq!(blob.len_bytes(), 9206);
}

#[test]
fn golden_blob_starts_with_the_documented_bytes() {
    // magic, version 3 (varint), spec id (varint), obs_len 41, action set 0.
    let mut expected = b"TFDQ\x03".to_vec();
    let mut id = Contract::V1.id();
    while id >= 0x80 {
        expected.push((id as u8 & 0x7f) | 0x80);
        id >>= 7;
    }
    expected.push(id as u8);
    expected.extend_from_slice(&[41, 0]);
    assert_eq!(&GOLDEN[..expected.len()], &expected[..]);
    // The CRC trailer covers everything before it.
    let raw = RawBlob::parse(GOLDEN).unwrap();
    assert_eq!(raw.body_len + format::CRC_LEN, GOLDEN.len());
    assert_eq!(
        raw.stored_crc,
        format::CRC32.checksum(&GOLDEN[..raw.body_len])
    );
}

#[test]
fn golden_vectors_match_bit_for_bit() {
    let blob = Blob::load(GOLDEN).unwrap();
    check_vectors(&blob, &vectors());
}

/// All 64 of `vectors` give `blob`'s Q-values, argmax and decision bit for
/// bit, and they use at least three moves.
fn check_vectors(blob: &Blob<'_>, vectors: &[Vector]) {
    assert_eq!(vectors.len(), 64);
    let mut actions = std::collections::BTreeSet::new();
    for (i, v) in vectors.iter().enumerate() {
        let q = blob.q_values(&v.obs);
        assert_eq!(q.raw(), &v.q[..], "vector {i}");
        assert_eq!(q.argmax(), v.action, "vector {i}");
        assert_eq!(
            blob.decide(&v.obs).map(|a| a.index()),
            Some(v.action),
            "vector {i}"
        );
        actions.insert(v.action);
    }
    // A constant network would pass trivially; this one does not.
    assert!(actions.len() >= 3, "golden decisions use only {actions:?}");
}

/// The v2 golden blob decides as the host did when it was written: its
/// 60-wide first layer is the one the Cortex-M4F check also runs
/// (`runtime/mcu`).
#[test]
fn v2_golden_vectors_match_bit_for_bit() {
    let blob = Blob::load(GOLDEN_V2).unwrap();
    assert_eq!(blob.contract(), Contract::V2);
    assert_eq!(blob.header().obs_len, 60);
    let vectors = parse_vectors(VECTORS_V2);
    check_vectors(&blob, &vectors);
    // v2's own features move its Q-values: the vectors do not all agree
    // with the same features past v1's zeroed.
    let moved = vectors.iter().filter(|v| {
        let mut cut = v.obs;
        cut.0[V1_LEN..].fill(0.0);
        blob.q_values(&cut).raw() != &v.q[..]
    });
    assert!(moved.count() > 32);
}

#[test]
fn legacy_blob_still_loads_and_matches_its_vectors() {
    let blob = Blob::load(LEGACY).unwrap();
    assert_eq!(blob.crc(), 0xd01f_c3be);
    assert_eq!(blob.len_bytes(), 9206);
    let vectors = parse_vectors(LEGACY_VECTORS);
    assert_eq!(vectors.len(), 64);
    for (i, v) in vectors.iter().enumerate() {
        assert_eq!(blob.q_values(&v.obs).raw(), &v.q[..], "vector {i}");
        assert_eq!(
            blob.decide(&v.obs).map(|a| a.index()),
            Some(v.action),
            "vector {i}"
        );
    }
}

/// The builder still writes the golden bytes from the same recipe
/// (`examples/make_golden.rs`): quantiser and writer are stable too.
#[cfg(feature = "std")]
#[test]
fn builder_reproduces_the_golden_blob() {
    use runtime::host::{quantize, sample_observations, BlobMetadata, FloatNetwork};
    let net = FloatNetwork::random(&FloatNetwork::default_shape(ActionSet::Paper), 0x601d);
    let qnet = quantize(&net, ActionSet::Paper, &sample_observations(0xca11, 1000)).unwrap();
    let bytes = qnet.to_blob(&BlobMetadata::new(
        "golden",
        0,
        "make_golden",
        format::Envelope::PAPER,
    ));
    assert!(
        bytes == GOLDEN,
        "the builder's output changed; if on purpose, rerun make_golden"
    );
}

/// The golden road map still loads as the 5 x 5 lattice it was written as,
/// and the writer still writes it byte for byte.
#[test]
fn golden_road_map_loads_and_the_writer_is_stable() {
    use runtime::roadmap::{lattice_map, RoadMap};
    let golden: &[u8] = include_bytes!("data/lattice.tfdqnmap");
    let map = RoadMap::load(golden, &runtime::Arena::square(100.0)).unwrap();
    assert_eq!((map.n_nodes(), map.n_edges()), (25, 40));
    assert_eq!(map.node(6), [25.0, 25.0]);
    assert_eq!(map.roads_at(12).count(), 4, "the centre junction");
    assert_eq!(lattice_map(100.0, 5), golden);
}
