//! Bytes no one should trust: empty, random, truncated and mutated PBF
//! files, and windows with nothing in them. None may panic.

mod common;

use base::Rng;
use common::check_city;
use osm::{import_bytes, Bbox, ImportError, ImportOptions, HELSINKI_BBOX, HELSINKI_PBF};

/// Imports `pbf` over the whole extract: a city that passes every check, or
/// a parse error or no roads; never a panic or another error.
fn import_or_refuse(pbf: &[u8], what: &str) -> Result<(), String> {
    let opts = ImportOptions::default();
    match import_bytes(pbf, &HELSINKI_BBOX, &opts) {
        Ok(city) => {
            check_city(&city, &opts);
            Ok(())
        }
        Err(e @ (ImportError::Parse { .. } | ImportError::NoRoads { .. })) => Err(e.to_string()),
        Err(e) => panic!("{what}: unexpected error {e:?}"),
    }
}

#[test]
fn empty_bytes_are_a_parse_error_that_says_so() {
    let err = import_bytes(&[], &HELSINKI_BBOX, &ImportOptions::default()).unwrap_err();
    assert!(matches!(err, ImportError::Parse { .. }), "{err:?}");
    assert_eq!(
        err.to_string(),
        "in-memory bytes is not a readable OpenStreetMap PBF file: it is empty"
    );
}

#[test]
fn random_bytes_are_parse_errors() {
    let mut rng = Rng::new(7);
    for len in [1, 2, 3, 4, 5, 16, 100, 1_000, 65_536] {
        let bytes: Vec<u8> = (0..len).map(|_| rng.next_u64() as u8).collect();
        let err = import_or_refuse(&bytes, "random").unwrap_err();
        assert!(
            err.contains("not a readable OpenStreetMap PBF file"),
            "{len} bytes: {err}"
        );
    }
}

#[test]
fn files_cut_inside_a_block_are_parse_errors() {
    let n = HELSINKI_PBF.len();
    for len in [
        1,
        3,
        4,
        10,
        100,
        1_000,
        10_000,
        n / 3,
        n / 2,
        n - 100,
        n - 1,
    ] {
        let err = import_or_refuse(&HELSINKI_PBF[..len], "truncated").unwrap_err();
        assert!(
            err.contains("not a readable OpenStreetMap PBF file"),
            "{len} bytes: {err}"
        );
    }
}

#[test]
fn a_cut_between_blocks_reads_as_a_smaller_file() {
    // PBF has no trailer: the file cut after any whole block is valid. The
    // extract's five blobs are its header, three node blocks and one block
    // of ways and relations, so every such cut keeps nodes and loses every
    // road: no roads, not a parse error.
    let mut reader = osmpbf::BlobReader::new_seekable(std::io::Cursor::new(HELSINKI_PBF)).unwrap();
    let offsets: Vec<u64> = reader
        .by_ref()
        .map(|b| b.unwrap().offset().unwrap().0)
        .collect();
    assert_eq!(offsets.len(), 5);
    for &offset in &offsets[2..] {
        let err = import_or_refuse(&HELSINKI_PBF[..offset as usize], "cut between blocks");
        assert!(
            err.unwrap_err().starts_with("no drivable road"),
            "cut at {offset}"
        );
    }
}

#[test]
fn mutated_files_never_panic() {
    let mut rng = Rng::new(2024);
    let n = HELSINKI_PBF.len() as u64;
    let mut n_ok = 0;
    for round in 0..40 {
        let mut bytes = HELSINKI_PBF.to_vec();
        let n_mutations = 1 + rng.below(4);
        for _ in 0..n_mutations {
            // Half the rounds hit the first kilobyte (headers, the first
            // block's sizes), the rest anywhere.
            let pos = if round % 2 == 0 {
                rng.below(1024)
            } else {
                rng.below(n)
            };
            bytes[pos as usize] = rng.next_u64() as u8;
        }
        n_ok += usize::from(import_or_refuse(&bytes, &format!("mutation round {round}")).is_ok());
    }
    // Most mutations land in zlib data, whose checksum catches them.
    eprintln!("{n_ok} of 40 mutated files imported");
    assert!(n_ok < 40, "{n_ok}");
}

#[test]
fn windows_without_roads_say_which_window() {
    for text in [
        "0,0,0.01,0.01",
        // Just north of the extract: no node there, no segment crossing in.
        "60.1792,24.94,60.1800,24.95",
    ] {
        let bbox: Bbox = text.parse().unwrap();
        let err = import_bytes(HELSINKI_PBF, &bbox, &ImportOptions::default()).unwrap_err();
        assert!(
            matches!(err, ImportError::NoRoads { .. }),
            "{text}: {err:?}"
        );
        assert!(err.to_string().contains(&bbox.to_string()), "{err}");
    }
}

/// The file's framing, read and written by hand (protobuf wire format,
/// `fileformat.proto`): so a test can rewrite every block uncompressed and
/// mutate the block bytes themselves, past zlib's checksum.
mod raw_blocks {
    use std::io::Read as _;

    fn varint(bytes: &[u8], at: &mut usize) -> u64 {
        let mut value = 0u64;
        for shift in (0..64).step_by(7) {
            let b = bytes[*at];
            *at += 1;
            value |= u64::from(b & 0x7f) << shift;
            if b & 0x80 == 0 {
                break;
            }
        }
        value
    }

    /// The length-delimited field `field` of message `msg`.
    fn field(msg: &[u8], field: u64) -> Option<&[u8]> {
        let mut at = 0;
        while at < msg.len() {
            let key = varint(msg, &mut at);
            match key & 7 {
                0 => {
                    varint(msg, &mut at);
                }
                2 => {
                    let len = varint(msg, &mut at) as usize;
                    if key >> 3 == field {
                        return Some(&msg[at..at + len]);
                    }
                    at += len;
                }
                wire => panic!("unexpected wire type {wire}"),
            }
        }
        None
    }

    fn put_varint(out: &mut Vec<u8>, mut v: u64) {
        while v >= 0x80 {
            out.push(v as u8 | 0x80);
            v >>= 7;
        }
        out.push(v as u8);
    }

    fn put_bytes(out: &mut Vec<u8>, field: u64, bytes: &[u8]) {
        put_varint(out, field << 3 | 2);
        put_varint(out, bytes.len() as u64);
        out.extend_from_slice(bytes);
    }

    /// Each blob of `pbf` as (type, uncompressed block bytes).
    pub fn blocks(pbf: &[u8]) -> Vec<(Vec<u8>, Vec<u8>)> {
        let mut out = Vec::new();
        let mut at = 0;
        while at < pbf.len() {
            let header_len = u32::from_be_bytes(pbf[at..at + 4].try_into().unwrap()) as usize;
            let header = &pbf[at + 4..at + 4 + header_len];
            let kind = field(header, 1).unwrap().to_vec();
            // `datasize` (field 3) is the only varint field of the header.
            let mut i = 0;
            let mut datasize = 0;
            while i < header.len() {
                let key = varint(header, &mut i);
                if key & 7 == 0 {
                    let v = varint(header, &mut i);
                    if key >> 3 == 3 {
                        datasize = v as usize;
                    }
                } else {
                    let len = varint(header, &mut i) as usize;
                    i += len;
                }
            }
            let blob = &pbf[at + 4 + header_len..at + 4 + header_len + datasize];
            let data = match (field(blob, 1), field(blob, 3)) {
                (Some(raw), _) => raw.to_vec(),
                (None, Some(zlib)) => {
                    let mut data = Vec::new();
                    flate2::read::ZlibDecoder::new(zlib)
                        .read_to_end(&mut data)
                        .unwrap();
                    data
                }
                _ => panic!("a blob neither raw nor zlib"),
            };
            out.push((kind, data));
            at += 4 + header_len + datasize;
        }
        out
    }

    /// A PBF file holding `blocks` as raw (uncompressed) blobs.
    pub fn file(blocks: &[(Vec<u8>, Vec<u8>)]) -> Vec<u8> {
        let mut out = Vec::new();
        for (kind, data) in blocks {
            let mut blob = Vec::new();
            put_bytes(&mut blob, 1, data);
            put_varint(&mut blob, 2 << 3);
            put_varint(&mut blob, data.len() as u64);
            let mut header = Vec::new();
            put_bytes(&mut header, 1, kind);
            put_varint(&mut header, 3 << 3);
            put_varint(&mut header, blob.len() as u64);
            out.extend_from_slice(&(header.len() as u32).to_be_bytes());
            out.extend_from_slice(&header);
            out.extend_from_slice(&blob);
        }
        out
    }
}

#[test]
fn mutated_blocks_past_the_checksum_never_panic() {
    let blocks = raw_blocks::blocks(HELSINKI_PBF);
    let opts = ImportOptions::default();
    // The rewrite itself changes nothing.
    let same = import_bytes(&raw_blocks::file(&blocks), &HELSINKI_BBOX, &opts).unwrap();
    assert_eq!(
        same,
        import_bytes(HELSINKI_PBF, &HELSINKI_BBOX, &opts).unwrap()
    );
    let mut rng = Rng::new(99);
    let mut n_ok = 0;
    for round in 0..40 {
        let mut mutated = blocks.clone();
        for _ in 0..1 + rng.below(3) {
            let block = &mut mutated[1 + rng.below(blocks.len() as u64 - 1) as usize].1;
            let pos = rng.below(block.len() as u64) as usize;
            block[pos] = rng.next_u64() as u8;
        }
        let what = format!("block mutation round {round}");
        n_ok += usize::from(import_or_refuse(&raw_blocks::file(&mutated), &what).is_ok());
    }
    // Measured: most mutated blocks still decode, to a (slightly) different city.
    eprintln!("{n_ok} of 40 mutated block sets imported");
    assert!(n_ok > 0);
}
