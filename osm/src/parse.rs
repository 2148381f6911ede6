//! From PBF bytes to [`Elements`], keeping only what a window needs.
//!
//! Three sequential passes over the file's blocks, so memory follows the
//! window, not the file, and the file's element order does not matter:
//!
//! 1. **Nodes near the window and building relations**: the positions of
//!    the nodes inside the window widened by [`MARGIN_M`] on every side, and
//!    the multipolygon relations tagged `building` with their outer and
//!    inner members.
//! 2. **Ways**: the drivable roads, buildings and outer ways of those
//!    relations ([`crate::roads::is_road`], [`crate::buildings::is_building`])
//!    that name at least one of those nodes, with only the tags the rules
//!    read ([`KEPT_TAGS`]). The relations none of whose outer ways is kept
//!    are dropped.
//! 3. **Nodes far out**: the positions of the other nodes those ways name
//!    (a road leaves the window; a building straddles its edge). Skipped when
//!    pass 1 found them all.
//!
//! A road segment that crosses the window with both ends more than
//! [`MARGIN_M`] outside it (so at least `2 · MARGIN_M`, 4 km, long) is
//! missed; OSM roads bend and meet far more often than that.
//!
//! Everything kept counts against [`MAX_KEPT_ELEMENTS`]: past it the import
//! stops with [`ImportError::TooLarge`] instead of allocating without bound.
//!
//! **No panic.** `osmpbf` returns errors for malformed protobuf and zlib
//! data, but a few hostile inputs make it panic: a relation member of an
//! unknown type (`EnumOrUnknown::unwrap`) and, in builds with overflow
//! checks, delta-coded ids or coordinates that overflow `i64`. Each pass runs
//! under [`std::panic::catch_unwind`], and a panic becomes
//! [`ImportError::Parse`]; nothing of the failed pass is kept.
//!
//! **Truncation.** PBF has no trailer, so a file cut exactly between two
//! blocks reads as a valid, smaller file (its ways may then name missing
//! nodes, which the build counts); any other cut is a parse error, the
//! 1 to 3 stray bytes that `osmpbf` alone would take for the end of the
//! file included.

use std::io::{Cursor, SeekFrom};
use std::panic::{catch_unwind, AssertUnwindSafe};

use osmpbf::{BlobDecode, BlobReader, PrimitiveBlock, RelMemberType};
use rustc_hash::{FxHashMap, FxHashSet};

use crate::elements::{Elements, LatLon, Relation, Way, KEPT_TAGS};
use crate::projection::Projection;
use crate::{buildings, roads, Bbox, ImportError};

/// How far outside the window pass 1 keeps nodes, metres.
pub const MARGIN_M: f64 = 2_000.0;

/// The most node positions plus way references one import keeps. A
/// reference costs 8 bytes plus its share of two id sets, a position 25 to
/// 60 bytes in its hash map, so an import at the cap holds under 1 GiB; a
/// 10 km window over the densest city centres needs a few million.
pub const MAX_KEPT_ELEMENTS: usize = 16_000_000;

/// The PBF features this reader understands (PBF format, `HeaderBlock`).
/// A file requiring another (such as `HistoricalInformation`) is refused.
const SUPPORTED_FEATURES: [&str; 2] = ["OsmSchema-V0.6", "DenseNodes"];

/// The elements of `pbf` that a city in `bbox` needs (see the module docs).
/// `input` names the bytes in errors. `bbox` must be valid.
pub fn parse(pbf: &[u8], input: &str, bbox: &Bbox) -> Result<Elements, ImportError> {
    parse_capped(pbf, input, bbox, MAX_KEPT_ELEMENTS)
}

/// [`parse`] keeping at most `max` node positions and references.
fn parse_capped(pbf: &[u8], input: &str, bbox: &Bbox, max: usize) -> Result<Elements, ImportError> {
    let too_large = || ImportError::TooLarge {
        input: input.to_owned(),
        bbox: *bbox,
        max,
    };
    let (dlat, dlon) = Projection::new(bbox).degrees_for(MARGIN_M);
    let near = Bbox {
        south: (bbox.south - dlat).max(-90.0),
        west: (bbox.west - dlon).max(-180.0),
        north: (bbox.north + dlat).min(90.0),
        east: (bbox.east + dlon).min(180.0),
    };

    // Pass 1: the nodes near the window, and the building relations.
    let mut nodes: FxHashMap<i64, LatLon> = FxHashMap::default();
    let mut relations: Vec<Relation> = Vec::new();
    let mut n_members = 0usize;
    let mut over = false;
    for_each_block(pbf, input, |block| {
        each_node(block, |id, at| {
            if !over && near.contains(at.lat, at.lon) {
                nodes.insert(id, at);
                over = nodes.len().saturating_add(n_members) > max;
            }
        });
        for group in block.groups() {
            for relation in group.relations() {
                if over {
                    return;
                }
                let mut kept = Relation {
                    id: relation.id(),
                    tags: kept_tags(relation.tags()),
                    ..Relation::default()
                };
                if !buildings::is_building_relation(&kept) {
                    continue;
                }
                for member in relation.members() {
                    match (member.role(), member.member_type) {
                        (Ok("outer"), RelMemberType::Way) => kept.outer_ways.push(member.member_id),
                        (Ok("outer"), _) => kept.n_outer_not_ways += 1,
                        (Ok("inner"), _) => kept.n_inner += 1,
                        _ => {}
                    }
                }
                n_members += kept.outer_ways.len();
                over = nodes.len().saturating_add(n_members) > max;
                relations.push(kept);
            }
        }
    })?;
    if over {
        return Err(too_large());
    }
    let outer_ways: FxHashSet<i64> = relations
        .iter()
        .flat_map(|r| r.outer_ways.iter().copied())
        .collect();

    // Pass 2: the candidate ways that reach those nodes.
    let mut ways = Vec::new();
    let mut n_refs = 0usize;
    for_each_block(pbf, input, |block| {
        for group in block.groups() {
            for way in group.ways() {
                if over {
                    return;
                }
                let mut kept = Way {
                    id: way.id(),
                    refs: Vec::new(),
                    tags: kept_tags(way.tags()),
                };
                let candidate = roads::is_road(&kept)
                    || buildings::is_building(&kept)
                    || outer_ways.contains(&kept.id);
                if !candidate || !way.refs().any(|r| nodes.contains_key(&r)) {
                    continue;
                }
                n_refs += way.refs().len();
                over = nodes.len().saturating_add(n_members).saturating_add(n_refs) > max;
                if !over {
                    kept.refs = way.refs().collect();
                    ways.push(kept);
                }
            }
        }
    })?;
    if over {
        return Err(too_large());
    }
    // The relations none of whose outer ways come near the window go.
    let kept_ways: FxHashSet<i64> = ways.iter().map(|w| w.id).collect();
    relations.retain(|r| r.outer_ways.iter().any(|id| kept_ways.contains(id)));

    // Only the nodes the ways name stay; pass 3 fetches the rest of them.
    let named: FxHashSet<i64> = ways.iter().flat_map(|w| w.refs.iter().copied()).collect();
    nodes.retain(|id, _| named.contains(id));
    let far: FxHashSet<i64> = named
        .into_iter()
        .filter(|id| !nodes.contains_key(id))
        .collect();
    if !far.is_empty() {
        for_each_block(pbf, input, |block| {
            each_node(block, |id, at| {
                if far.contains(&id) {
                    nodes.insert(id, at);
                }
            });
        })?;
    }
    // Pass 3 inserts only named ids, each once: `nodes` stays within the
    // references already counted against the cap.
    Ok(Elements {
        nodes,
        ways,
        relations,
    })
}

/// The tags of `tags` that a rule reads.
fn kept_tags<'a>(tags: impl Iterator<Item = (&'a str, &'a str)>) -> Vec<(String, String)> {
    tags.filter(|(k, _)| KEPT_TAGS.contains(k))
        .map(|(k, v)| (k.to_owned(), v.to_owned()))
        .collect()
}

/// The smallest window holding every node of `pbf` (`None` for a file
/// without nodes): how the shipped extract's extent was measured.
pub fn extent(pbf: &[u8], input: &str) -> Result<Option<Bbox>, ImportError> {
    let mut bbox: Option<Bbox> = None;
    for_each_block(pbf, input, |block| {
        each_node(block, |_, at| {
            if !(at.lat.is_finite() && at.lon.is_finite()) {
                return;
            }
            let b = bbox.get_or_insert(Bbox {
                south: at.lat,
                west: at.lon,
                north: at.lat,
                east: at.lon,
            });
            b.south = b.south.min(at.lat);
            b.north = b.north.max(at.lat);
            b.west = b.west.min(at.lon);
            b.east = b.east.max(at.lon);
        });
    })?;
    Ok(bbox)
}

/// Calls `f` on each node of `block`, plain or dense.
fn each_node(block: &PrimitiveBlock, mut f: impl FnMut(i64, LatLon)) {
    for group in block.groups() {
        for node in group.nodes() {
            f(
                node.id(),
                LatLon {
                    lat: node.lat(),
                    lon: node.lon(),
                },
            );
        }
        for node in group.dense_nodes() {
            f(
                node.id(),
                LatLon {
                    lat: node.lat(),
                    lon: node.lon(),
                },
            );
        }
    }
}

/// Decodes `pbf` block by block, calling `f` on each data block, after
/// checking that it starts with a header whose required features we read.
/// Decoder errors and panics become [`ImportError::Parse`].
fn for_each_block(
    pbf: &[u8],
    input: &str,
    mut f: impl FnMut(&PrimitiveBlock),
) -> Result<(), ImportError> {
    let fail = |cause: String| ImportError::Parse {
        input: input.to_owned(),
        cause,
    };
    let pass = catch_unwind(AssertUnwindSafe(|| -> Result<(), String> {
        let mut reader = BlobReader::new_seekable(Cursor::new(pbf)).map_err(|e| e.to_string())?;
        let mut n_blobs = 0usize;
        // Where the last whole blob ends: `osmpbf` takes 1 to 3 bytes that
        // cannot start a blob for the end of the file.
        let mut end = 0u64;
        // Not a `for` loop: the reader's position is read between blobs.
        while let Some(blob) = reader.next() {
            let blob = blob.map_err(|e| e.to_string())?;
            end = reader
                .seek_raw(SeekFrom::Current(0))
                .map_err(|e| e.to_string())?;
            let decoded = blob.decode().map_err(|e| e.to_string())?;
            match (n_blobs, decoded) {
                (_, BlobDecode::OsmHeader(header)) => {
                    if let Some(feature) = header
                        .required_features()
                        .iter()
                        .find(|f| !SUPPORTED_FEATURES.contains(&f.as_str()))
                    {
                        return Err(format!("it requires the unsupported feature {feature:?}"));
                    }
                }
                (0, _) => return Err("it does not start with an OSMHeader block".into()),
                (_, BlobDecode::OsmData(block)) => f(&block),
                // The format asks readers to skip blob types they do not know.
                (_, BlobDecode::Unknown(_)) => {}
            }
            n_blobs += 1;
        }
        if pbf.is_empty() {
            return Err("it is empty".into());
        }
        let trailing = pbf.len() as u64 - end.min(pbf.len() as u64);
        if trailing > 0 {
            return Err(format!(
                "its last {trailing} bytes are not a whole block (is it truncated?)"
            ));
        }
        Ok(())
    }));
    match pass {
        Ok(result) => result.map_err(fail),
        Err(panic) => {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "a panic".into());
            Err(fail(format!("the PBF decoder failed on it ({what})")))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{HELSINKI_BBOX, HELSINKI_PBF};

    #[test]
    fn keeps_what_the_window_needs_and_refuses_more_than_the_cap() {
        let elements = parse(HELSINKI_PBF, "helsinki", &HELSINKI_BBOX).unwrap();
        // Measured: 1429 road and building ways, 67 outer ways of the 67
        // building relations, and the 7422 nodes they name.
        assert_eq!(elements.ways.len(), 1496);
        assert_eq!(elements.relations.len(), 67);
        assert_eq!(elements.nodes.len(), 7422);
        let named: FxHashSet<i64> = elements
            .ways
            .iter()
            .flat_map(|w| w.refs.iter().copied())
            .collect();
        assert!(elements.nodes.keys().all(|id| named.contains(id)));
        let err = parse_capped(HELSINKI_PBF, "helsinki", &HELSINKI_BBOX, 5_000).unwrap_err();
        assert!(
            matches!(err, ImportError::TooLarge { max: 5_000, .. }),
            "{err:?}"
        );
        assert!(
            err.to_string().contains("helsinki holds more than 5000"),
            "{err}"
        );
    }

    #[test]
    fn a_panic_while_decoding_is_a_parse_error() {
        // What `osmpbf` does on an unknown relation member type, here
        // raised by the block callback, which runs in the same unwind scope.
        let err = for_each_block(HELSINKI_PBF, "helsinki", |_| panic!("unknown member type"))
            .unwrap_err();
        assert!(matches!(err, ImportError::Parse { .. }), "{err:?}");
        assert!(
            err.to_string()
                .contains("decoder failed on it (unknown member type)"),
            "{err}"
        );
    }

    #[test]
    fn a_file_must_start_with_its_header() {
        // The Helsinki file without its first blob, the header.
        let mut reader = BlobReader::new_seekable(std::io::Cursor::new(HELSINKI_PBF)).unwrap();
        let first = reader.next().unwrap().unwrap();
        assert!(matches!(first.decode().unwrap(), BlobDecode::OsmHeader(_)));
        let second = reader.next().unwrap().unwrap().offset().unwrap();
        let headless = &HELSINKI_PBF[second.0 as usize..];
        let err = parse(headless, "headless", &HELSINKI_BBOX).unwrap_err();
        assert!(
            err.to_string()
                .contains("does not start with an OSMHeader block"),
            "{err}"
        );
    }
}
