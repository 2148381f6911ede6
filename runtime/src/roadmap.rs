//! The road map the vehicle flies over: the junctions and straight roads
//! the target drives on, which a road-constrained belief of where the
//! target can be needs (runtime/README.md, "The road map").
//!
//! On a flight controller the map lives in flash beside the blob and is
//! read in place, never copied to RAM. [`RoadMap::load`] checks it once:
//! magic, version, CRC, capacity ([`MAX_MAP_NODES`], [`MAX_MAP_EDGES`]),
//! every junction finite and inside the arena, every road between two
//! distinct junctions of the map, and the incidence lists (which roads
//! meet at each junction) exactly the roads' ends. After that each
//! accessor reads a few bytes and cannot fail.
//!
//! # Format (version 1)
//!
//! A postcard-encoded [`MapFile`] followed by the CRC-32/ISO-HDLC of those
//! bytes, little-endian: the blob's layout (`crate::format`). The sections
//! are byte strings of little-endian records, so they are borrowed from
//! flash whatever its alignment:
//!
//! | section | record | meaning |
//! |---|---|---|
//! | `nodes` | `x: f32, y: f32` | a junction, metres, in the world frame (x east, y north) |
//! | `edges` | `a: u16, b: u16` | a straight road between junctions `a` and `b` (undirected) |
//! | `lengths` | `f32` | each road's length, metres: the distance between its ends, stored so that a belief moving hundreds of particles a tick takes no square root for it |
//! | `incidence_start` | `u16` | for junction `i`, where its roads start in `incidence`; one record more than the junctions, the last one the length of `incidence` |
//! | `incidence` | `u16` | road indices, each road listed at both of its ends |
//!
//! The incidence lists are stored rather than built at load: building them
//! needs a buffer the size of the map, and a flight controller has the
//! flash for it, not the RAM.

use serde::{Deserialize, Serialize};

use crate::format::{CRC32, CRC_LEN};
use crate::limits::{MAX_MAP_EDGES, MAX_MAP_NODES};
use crate::perception::Arena;

/// The first four bytes of every road map.
pub const MAP_MAGIC: [u8; 4] = *b"TFRM";

/// The road-map format version this runtime reads and writes.
pub const MAP_VERSION: u16 = 1;

/// Bytes of one `nodes` record.
const NODE_BYTES: usize = 8;
/// Bytes of one `edges` record.
const EDGE_BYTES: usize = 4;
/// Bytes of one `lengths` record.
const LENGTH_BYTES: usize = 4;
/// Bytes of one `incidence_start` or `incidence` record.
const INDEX_BYTES: usize = 2;

/// A road map as stored: what postcard encodes before the CRC trailer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct MapFile<'a> {
    /// Always [`MAP_MAGIC`].
    pub magic: [u8; 4],
    /// Always [`MAP_VERSION`] for maps this runtime reads.
    pub version: u16,
    /// Junctions: `x, y` as little-endian `f32`, metres.
    #[serde(borrow)]
    pub nodes: &'a [u8],
    /// Roads: `a, b` as little-endian `u16` junction indices.
    #[serde(borrow)]
    pub edges: &'a [u8],
    /// Each road's length, metres, as little-endian `f32`.
    #[serde(borrow)]
    pub lengths: &'a [u8],
    /// Per junction, where its roads start in `incidence`, little-endian
    /// `u16`; one more record than there are junctions.
    #[serde(borrow)]
    pub incidence_start: &'a [u8],
    /// Road indices by junction, little-endian `u16`.
    #[serde(borrow)]
    pub incidence: &'a [u8],
}

/// Which section of a [`MapFile`] an error is in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MapSection {
    /// `nodes`.
    Nodes,
    /// `edges`.
    Edges,
    /// `lengths`.
    Lengths,
    /// `incidence_start`.
    IncidenceStart,
    /// `incidence`.
    Incidence,
}

impl MapSection {
    fn name(self) -> &'static str {
        match self {
            MapSection::Nodes => "nodes",
            MapSection::Edges => "edges",
            MapSection::Lengths => "lengths",
            MapSection::IncidenceStart => "incidence_start",
            MapSection::Incidence => "incidence",
        }
    }
}

/// Why a road map was refused.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum RoadMapError {
    /// The bytes do not start with [`MAP_MAGIC`].
    BadMagic {
        /// The first bytes found (zero-padded when there are fewer).
        found: [u8; 4],
    },
    /// A map of another format version.
    UnsupportedVersion {
        /// The version stored.
        found: u16,
        /// [`MAP_VERSION`].
        supported: u16,
    },
    /// The bytes end before the map does, or do not decode as one.
    Malformed {
        /// Bytes given.
        len: usize,
    },
    /// The CRC trailer does not match the bytes before it.
    BadCrc {
        /// The CRC stored.
        stored: u32,
        /// The CRC of the bytes.
        computed: u32,
    },
    /// Bytes after the CRC trailer.
    TrailingBytes {
        /// How many.
        count: usize,
    },
    /// A section's length is not a whole number of its records, or not the
    /// number the other sections ask for.
    SectionLength {
        /// The section.
        section: MapSection,
        /// Its length, bytes.
        len: usize,
        /// The length it should have, bytes.
        expected: usize,
    },
    /// More junctions than [`MAX_MAP_NODES`].
    TooManyNodes {
        /// Junctions in the map.
        count: usize,
        /// [`MAX_MAP_NODES`].
        max: usize,
    },
    /// More roads than [`MAX_MAP_EDGES`].
    TooManyEdges {
        /// Roads in the map.
        count: usize,
        /// [`MAX_MAP_EDGES`].
        max: usize,
    },
    /// A map with no roads (a target on it could never move).
    NoEdges,
    /// A junction with a non-finite coordinate.
    NodeNotFinite {
        /// The junction.
        node: usize,
    },
    /// A junction outside the arena the vehicle tracks in.
    NodeOutsideArena {
        /// The junction.
        node: usize,
        /// Its coordinates, metres.
        at: [f32; 2],
    },
    /// A road names a junction the map does not have.
    DanglingEdge {
        /// The road.
        edge: usize,
        /// The junction it names.
        node: usize,
        /// Junctions in the map.
        nodes: usize,
    },
    /// A road from a junction to itself, or between two junctions at the
    /// same place.
    DegenerateEdge {
        /// The road.
        edge: usize,
    },
    /// A road's stored length is not the distance between its ends.
    EdgeLength {
        /// The road.
        edge: usize,
        /// The length stored, metres.
        stored: f32,
    },
    /// A junction's incidence list is not exactly the roads that end there.
    Incidence {
        /// The junction.
        node: usize,
    },
}

impl core::fmt::Display for RoadMapError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            RoadMapError::BadMagic { found } => write!(
                f,
                "not a road map: it starts with {found:02x?}, not {MAP_MAGIC:02x?}"
            ),
            RoadMapError::UnsupportedVersion { found, supported } => write!(
                f,
                "road map version {found}, this runtime reads version {supported}"
            ),
            RoadMapError::Malformed { len } => {
                write!(f, "the road map ({len} bytes) is cut short or does not decode")
            }
            RoadMapError::BadCrc { stored, computed } => write!(
                f,
                "the road map's CRC is {stored:#010x}, its bytes give {computed:#010x}"
            ),
            RoadMapError::TrailingBytes { count } => {
                write!(f, "{count} bytes after the road map's CRC")
            }
            RoadMapError::SectionLength {
                section,
                len,
                expected,
            } => write!(
                f,
                "road map section `{}` is {len} bytes, the map needs {expected}",
                section.name()
            ),
            RoadMapError::TooManyNodes { count, max } => write!(
                f,
                "the road map has {count} junctions (`nodes`), the runtime holds {max} (MAX_MAP_NODES)"
            ),
            RoadMapError::TooManyEdges { count, max } => write!(
                f,
                "the road map has {count} roads (`edges`), the runtime holds {max} (MAX_MAP_EDGES)"
            ),
            RoadMapError::NoEdges => write!(f, "the road map has no roads (`edges` is empty)"),
            RoadMapError::NodeNotFinite { node } => {
                write!(f, "road map `nodes[{node}]` has a coordinate that is not a number")
            }
            RoadMapError::NodeOutsideArena { node, at } => write!(
                f,
                "road map `nodes[{node}]` at ({}, {}) m lies outside the arena",
                at[0], at[1]
            ),
            RoadMapError::DanglingEdge { edge, node, nodes } => write!(
                f,
                "road map `edges[{edge}]` names junction {node}, but the map has {nodes}"
            ),
            RoadMapError::DegenerateEdge { edge } => write!(
                f,
                "road map `edges[{edge}]` joins a junction to itself or to one at the same place"
            ),
            RoadMapError::EdgeLength { edge, stored } => write!(
                f,
                "road map `lengths[{edge}]` is {stored} m, not the distance between the road's ends"
            ),
            RoadMapError::Incidence { node } => write!(
                f,
                "road map `incidence` of junction {node} is not the roads that end there"
            ),
        }
    }
}

/// Whether `at` lies in `arena`, its edges included.
fn inside(arena: &Arena, at: [f32; 2]) -> bool {
    (arena.min_m[0]..=arena.max_m[0]).contains(&at[0])
        && (arena.min_m[1]..=arena.max_m[1]).contains(&at[1])
}

/// A checked road map, borrowed from the bytes it was loaded from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RoadMap<'a> {
    file: MapFile<'a>,
    n_nodes: usize,
    n_edges: usize,
}

impl<'a> RoadMap<'a> {
    /// Checks `bytes` as a road map of `arena` (see the module docs).
    pub fn load(bytes: &'a [u8], arena: &Arena) -> Result<RoadMap<'a>, RoadMapError> {
        let file = parse(bytes)?;
        let n_nodes = records(file.nodes, NODE_BYTES, MapSection::Nodes)?;
        let n_edges = records(file.edges, EDGE_BYTES, MapSection::Edges)?;
        if n_nodes > MAX_MAP_NODES {
            return Err(RoadMapError::TooManyNodes {
                count: n_nodes,
                max: MAX_MAP_NODES,
            });
        }
        if n_edges > MAX_MAP_EDGES {
            return Err(RoadMapError::TooManyEdges {
                count: n_edges,
                max: MAX_MAP_EDGES,
            });
        }
        if n_edges == 0 {
            return Err(RoadMapError::NoEdges);
        }
        let map = RoadMap {
            file,
            n_nodes,
            n_edges,
        };
        // Junctions and roads first (their accessors read only their own
        // sections): a bad road is named as such, not as the lists it breaks.
        map.check_nodes(arena)?;
        map.check_edges()?;
        expect_len(file.lengths, n_edges * LENGTH_BYTES, MapSection::Lengths)?;
        map.check_lengths()?;
        expect_len(
            file.incidence_start,
            (n_nodes + 1) * INDEX_BYTES,
            MapSection::IncidenceStart,
        )?;
        expect_len(
            file.incidence,
            2 * n_edges * INDEX_BYTES,
            MapSection::Incidence,
        )?;
        map.check_incidence()?;
        Ok(map)
    }

    /// Junctions in the map.
    pub fn n_nodes(&self) -> usize {
        self.n_nodes
    }

    /// Roads in the map.
    pub fn n_edges(&self) -> usize {
        self.n_edges
    }

    /// Junction `node`, metres (the origin for an index out of range).
    pub fn node(&self, node: usize) -> [f32; 2] {
        let at = node * NODE_BYTES;
        match self.file.nodes.get(at..at + NODE_BYTES) {
            Some(r) => [f32_at(r, 0), f32_at(r, 4)],
            None => [0.0; 2],
        }
    }

    /// The junctions at the ends of road `edge` (`[0, 0]` out of range).
    pub fn edge(&self, edge: usize) -> [usize; 2] {
        let at = edge * EDGE_BYTES;
        match self.file.edges.get(at..at + EDGE_BYTES) {
            Some(r) => [u16_at(r, 0), u16_at(r, 2)],
            None => [0; 2],
        }
    }

    /// The length of road `edge`, metres (stored, and checked at load;
    /// 0 out of range).
    pub fn edge_length(&self, edge: usize) -> f32 {
        let at = edge * LENGTH_BYTES;
        self.file
            .lengths
            .get(at..at + LENGTH_BYTES)
            .map_or(0.0, |r| f32_at(r, 0))
    }

    /// The distance between road `edge`'s ends, metres.
    fn measured_length(&self, edge: usize) -> f32 {
        let [a, b] = self.edge(edge);
        let (p, q) = (self.node(a), self.node(b));
        libm::hypotf(q[0] - p[0], q[1] - p[1])
    }

    /// The roads that meet at junction `node`, each with the junction at
    /// its other end: `(edge, other)`. Empty for an index out of range.
    pub fn roads_at(&self, node: usize) -> impl Iterator<Item = (usize, usize)> + '_ {
        let (start, end) = if node < self.n_nodes {
            (self.incidence_start(node), self.incidence_start(node + 1))
        } else {
            (0, 0)
        };
        (start..end).map(move |k| {
            let edge = u16_at(self.file.incidence, k * INDEX_BYTES);
            let [a, b] = self.edge(edge);
            (edge, if a == node { b } else { a })
        })
    }

    fn incidence_start(&self, node: usize) -> usize {
        u16_at(self.file.incidence_start, node * INDEX_BYTES)
    }

    fn check_nodes(&self, arena: &Arena) -> Result<(), RoadMapError> {
        for node in 0..self.n_nodes {
            let at = self.node(node);
            if !(at[0].is_finite() && at[1].is_finite()) {
                return Err(RoadMapError::NodeNotFinite { node });
            }
            if !inside(arena, at) {
                return Err(RoadMapError::NodeOutsideArena { node, at });
            }
        }
        Ok(())
    }

    /// The first junction outside `arena` (its edges included), if any: the
    /// check [`RoadMap::load`] makes, for a map loaded before its arena was
    /// known (the firmware places its flashed map in each fence's arena).
    pub fn first_node_outside(&self, arena: &Arena) -> Option<usize> {
        (0..self.n_nodes).find(|&node| !inside(arena, self.node(node)))
    }

    fn check_edges(&self) -> Result<(), RoadMapError> {
        for edge in 0..self.n_edges {
            let [a, b] = self.edge(edge);
            for node in [a, b] {
                if node >= self.n_nodes {
                    return Err(RoadMapError::DanglingEdge {
                        edge,
                        node,
                        nodes: self.n_nodes,
                    });
                }
            }
            if a == b || self.node(a) == self.node(b) {
                return Err(RoadMapError::DegenerateEdge { edge });
            }
        }
        Ok(())
    }

    /// Each stored length within a millimetre (or a millionth) of the
    /// distance between the road's ends.
    fn check_lengths(&self) -> Result<(), RoadMapError> {
        for edge in 0..self.n_edges {
            let (stored, measured) = (self.edge_length(edge), self.measured_length(edge));
            let tolerance = 1e-3 + 1e-6 * measured;
            // NaN fails the test below as it should: `<=` is false for it.
            let agrees = (stored - measured).abs() <= tolerance;
            if !agrees {
                return Err(RoadMapError::EdgeLength { edge, stored });
            }
        }
        Ok(())
    }

    /// Every junction's list runs from its start to the next junction's,
    /// in order, and names only roads that end at it, each once; with the
    /// lengths checked (two entries per road), that makes every road listed
    /// at exactly its two ends. No buffer: a road's duplicate in one list
    /// is found by scanning that list, at most the junction's degree long.
    fn check_incidence(&self) -> Result<(), RoadMapError> {
        let total = 2 * self.n_edges;
        if self.incidence_start(0) != 0 || self.incidence_start(self.n_nodes) != total {
            return Err(RoadMapError::Incidence { node: 0 });
        }
        for node in 0..self.n_nodes {
            let (start, end) = (self.incidence_start(node), self.incidence_start(node + 1));
            if start > end || end > total {
                return Err(RoadMapError::Incidence { node });
            }
            let entry = |k: usize| u16_at(self.file.incidence, k * INDEX_BYTES);
            for k in start..end {
                let edge = entry(k);
                let ends_here = edge < self.n_edges && self.edge(edge).contains(&node);
                let repeated = (start..k).any(|j| entry(j) == edge);
                if !ends_here || repeated {
                    return Err(RoadMapError::Incidence { node });
                }
            }
        }
        Ok(())
    }
}

/// Decodes the structure: magic, version, the sections, the CRC trailer.
fn parse(bytes: &[u8]) -> Result<MapFile<'_>, RoadMapError> {
    let len = bytes.len();
    let prefix = &bytes[..len.min(MAP_MAGIC.len())];
    if prefix != &MAP_MAGIC[..prefix.len()] || len < MAP_MAGIC.len() {
        let mut found = [0u8; 4];
        found[..prefix.len()].copy_from_slice(prefix);
        return Err(RoadMapError::BadMagic { found });
    }
    // The version alone first, so a map of another version is named as
    // such rather than failing somewhere in a layout it does not have.
    let (head, _) = postcard::take_from_bytes::<([u8; 4], u16)>(bytes)
        .map_err(|_| RoadMapError::Malformed { len })?;
    if head.1 != MAP_VERSION {
        return Err(RoadMapError::UnsupportedVersion {
            found: head.1,
            supported: MAP_VERSION,
        });
    }
    let (file, rest) = postcard::take_from_bytes::<MapFile<'_>>(bytes)
        .map_err(|_| RoadMapError::Malformed { len })?;
    let body_len = len - rest.len();
    let Some((trailer, after)) = rest.split_first_chunk::<CRC_LEN>() else {
        return Err(RoadMapError::Malformed { len });
    };
    let (stored, computed) = (
        u32::from_le_bytes(*trailer),
        CRC32.checksum(&bytes[..body_len]),
    );
    if stored != computed {
        return Err(RoadMapError::BadCrc { stored, computed });
    }
    if !after.is_empty() {
        return Err(RoadMapError::TrailingBytes { count: after.len() });
    }
    Ok(file)
}

/// How many `size`-byte records `section` holds.
fn records(bytes: &[u8], size: usize, section: MapSection) -> Result<usize, RoadMapError> {
    if !bytes.len().is_multiple_of(size) {
        return Err(RoadMapError::SectionLength {
            section,
            len: bytes.len(),
            expected: bytes.len() / size * size,
        });
    }
    Ok(bytes.len() / size)
}

fn expect_len(bytes: &[u8], expected: usize, section: MapSection) -> Result<(), RoadMapError> {
    if bytes.len() == expected {
        Ok(())
    } else {
        Err(RoadMapError::SectionLength {
            section,
            len: bytes.len(),
            expected,
        })
    }
}

/// The little-endian `u16` at `at` (0 past the end: callers index checked sections).
fn u16_at(bytes: &[u8], at: usize) -> usize {
    bytes
        .get(at..at + 2)
        .map_or(0, |r| usize::from(u16::from_le_bytes([r[0], r[1]])))
}

/// The little-endian `f32` at `at` of a record.
fn f32_at(record: &[u8], at: usize) -> f32 {
    record
        .get(at..at + 4)
        .map_or(0.0, |r| f32::from_le_bytes([r[0], r[1], r[2], r[3]]))
}

/// Writes a road map: junctions `nodes` (metres) and roads `edges`, with
/// the incidence lists built here. Not checked: [`RoadMap::load`] is the
/// one check, so that a map written wrong is refused as any other.
#[cfg(feature = "std")]
pub fn write_road_map(nodes: &[[f32; 2]], edges: &[[u16; 2]]) -> Vec<u8> {
    let node_bytes: Vec<u8> = nodes
        .iter()
        .flat_map(|p| p.iter().flat_map(|v| v.to_le_bytes()))
        .collect();
    let edge_bytes: Vec<u8> = edges
        .iter()
        .flat_map(|e| e.iter().flat_map(|v| v.to_le_bytes()))
        .collect();
    let at = |n: u16| nodes.get(usize::from(n)).copied().unwrap_or([0.0; 2]);
    let length_bytes: Vec<u8> = edges
        .iter()
        .flat_map(|&[a, b]| {
            let (p, q) = (at(a), at(b));
            libm::hypotf(q[0] - p[0], q[1] - p[1]).to_le_bytes()
        })
        .collect();
    // Counting sort of the roads' ends by junction: each road at its two
    // ends, in road order. An end beyond `nodes` is left out (the map is
    // then refused for the road, not the lists).
    let mut degree = vec![0usize; nodes.len() + 1];
    for e in edges {
        for &n in e {
            if let Some(d) = degree.get_mut(usize::from(n) + 1) {
                *d += 1;
            }
        }
    }
    for i in 1..degree.len() {
        degree[i] += degree[i - 1];
    }
    let mut incidence = vec![0u16; degree[nodes.len()]];
    let mut next = degree.clone();
    for (i, e) in edges.iter().enumerate() {
        for &n in e {
            if let Some(slot) = next
                .get_mut(usize::from(n))
                .filter(|_| usize::from(n) < nodes.len())
            {
                incidence[*slot] = i as u16;
                *slot += 1;
            }
        }
    }
    let start_bytes: Vec<u8> = degree
        .iter()
        .flat_map(|&s| (s as u16).to_le_bytes())
        .collect();
    let incidence_bytes: Vec<u8> = incidence.iter().flat_map(|i| i.to_le_bytes()).collect();
    let file = MapFile {
        magic: MAP_MAGIC,
        version: MAP_VERSION,
        nodes: &node_bytes,
        edges: &edge_bytes,
        lengths: &length_bytes,
        incidence_start: &start_bytes,
        incidence: &incidence_bytes,
    };
    // Serialising into a Vec cannot fail for these types.
    postcard::to_stdvec_crc32(&file, CRC32.digest()).unwrap_or_default()
}

/// A square lattice of roads: `per_side` x `per_side` junctions evenly
/// over `[0, side_m]` in both axes, each joined to its east and north
/// neighbours (the world's `RoadGraph::lattice`, in this file's order).
/// The golden map (`tests/data/lattice.tfdqnmap`) is one.
#[cfg(feature = "std")]
pub fn lattice_map(side_m: f32, per_side: u16) -> Vec<u8> {
    let n = per_side.max(2);
    let spacing = side_m / f32::from(n - 1);
    let mut nodes = Vec::new();
    let mut edges = Vec::new();
    for j in 0..n {
        for i in 0..n {
            nodes.push([f32::from(i) * spacing, f32::from(j) * spacing]);
            let k = j * n + i;
            if i + 1 < n {
                edges.push([k, k + 1]);
            }
            if j + 1 < n {
                edges.push([k, k + n]);
            }
        }
    }
    write_road_map(&nodes, &edges)
}

#[cfg(all(test, feature = "std"))]
mod tests {
    use proptest::prelude::*;

    use super::*;

    proptest! {
        /// Whatever the bytes (a good map with bytes changed, or noise),
        /// loading answers, and what loads reads within itself.
        #[test]
        fn any_bytes_load_or_are_refused_without_panicking(
            noise in proptest::collection::vec(any::<u8>(), 0..200),
            changes in proptest::collection::vec((any::<usize>(), any::<u8>()), 0..4),
        ) {
            let (nodes, edges) = square();
            let good = write_road_map(&nodes, &edges);
            let mut bytes = good.clone();
            // The same changes inside the sections, under a fresh CRC: past
            // the framing, into the checks of junctions, roads and lists.
            let file = parse(&good).unwrap();
            let mut sections = [
                file.nodes,
                file.edges,
                file.lengths,
                file.incidence_start,
                file.incidence,
            ]
            .map(|s| s.to_vec());
            for &(at, v) in &changes {
                let n = bytes.len();
                bytes[at % n] = v;
                let section = &mut sections[at % 5];
                let len = section.len();
                section[(at / 4) % len] = v;
            }
            let resealed = postcard::to_stdvec_crc32(
                &MapFile {
                    nodes: &sections[0],
                    edges: &sections[1],
                    lengths: &sections[2],
                    incidence_start: &sections[3],
                    incidence: &sections[4],
                    ..file
                },
                CRC32.digest(),
            )
            .unwrap();
            for candidate in [bytes, noise, resealed] {
                if let Ok(map) = RoadMap::load(&candidate, &arena()) {
                    for node in 0..map.n_nodes() {
                        for (edge, other) in map.roads_at(node) {
                            prop_assert!(edge < map.n_edges() && other < map.n_nodes());
                        }
                    }
                }
            }
        }
    }

    /// A 2 x 2 block: four junctions on a 100 m square's corners, and one
    /// diagonal.
    fn square() -> (Vec<[f32; 2]>, Vec<[u16; 2]>) {
        let nodes = vec![[0.0, 0.0], [100.0, 0.0], [100.0, 100.0], [0.0, 100.0]];
        let edges = vec![[0, 1], [1, 2], [2, 3], [3, 0], [0, 2]];
        (nodes, edges)
    }

    fn arena() -> Arena {
        Arena::square(100.0)
    }

    fn load(nodes: &[[f32; 2]], edges: &[[u16; 2]]) -> Result<(), RoadMapError> {
        let bytes = write_road_map(nodes, edges);
        RoadMap::load(&bytes, &arena()).map(|_| ())
    }

    #[test]
    fn a_written_map_loads_and_reads_back() {
        let (nodes, edges) = square();
        let bytes = write_road_map(&nodes, &edges);
        let map = RoadMap::load(&bytes, &arena()).unwrap();
        assert_eq!((map.n_nodes(), map.n_edges()), (4, 5));
        for (i, p) in nodes.iter().enumerate() {
            assert_eq!(map.node(i), *p);
        }
        for (i, e) in edges.iter().enumerate() {
            assert_eq!(map.edge(i), [usize::from(e[0]), usize::from(e[1])]);
        }
        assert_eq!(map.edge_length(0), 100.0);
        assert_eq!(map.edge_length(4), libm::hypotf(100.0, 100.0));
        let at_0: Vec<_> = map.roads_at(0).collect();
        assert_eq!(at_0, [(0, 1), (3, 3), (4, 2)]);
        let at_1: Vec<_> = map.roads_at(1).collect();
        assert_eq!(at_1, [(0, 0), (1, 2)]);
        assert_eq!(map.roads_at(99).count(), 0, "no junction 99");
        assert_eq!(map.node(99), [0.0; 2]);
    }

    #[test]
    fn bad_maps_are_refused_naming_what_is_wrong() {
        let (nodes, edges) = square();
        let dangling = [edges.as_slice(), &[[2, 7]]].concat();
        assert_eq!(
            load(&nodes, &dangling),
            Err(RoadMapError::DanglingEdge {
                edge: 5,
                node: 7,
                nodes: 4
            })
        );
        let mut outside = nodes.clone();
        outside[2] = [100.5, 100.0];
        assert_eq!(
            load(&outside, &edges),
            Err(RoadMapError::NodeOutsideArena {
                node: 2,
                at: [100.5, 100.0]
            })
        );
        let mut nan = nodes.clone();
        nan[3][1] = f32::NAN;
        assert_eq!(
            load(&nan, &edges),
            Err(RoadMapError::NodeNotFinite { node: 3 })
        );
        let looped = [edges.as_slice(), &[[1, 1]]].concat();
        assert_eq!(
            load(&nodes, &looped),
            Err(RoadMapError::DegenerateEdge { edge: 5 })
        );
        let mut twin = nodes.clone();
        twin.push([100.0, 0.0]);
        let to_twin = [edges.as_slice(), &[[1, 4]]].concat();
        assert_eq!(
            load(&twin, &to_twin),
            Err(RoadMapError::DegenerateEdge { edge: 5 })
        );
        assert_eq!(load(&nodes, &[]), Err(RoadMapError::NoEdges));
        let message = load(&nodes, &dangling).unwrap_err().to_string();
        assert!(
            message.contains("edges[5]") && message.contains("junction 7"),
            "{message}"
        );
    }

    #[test]
    fn a_map_over_capacity_is_refused() {
        let many: Vec<[f32; 2]> = (0..=MAX_MAP_NODES)
            .map(|i| [i as f32 / MAX_MAP_NODES as f32 * 100.0, 0.0])
            .collect();
        assert_eq!(
            load(&many, &[[0, 1]]),
            Err(RoadMapError::TooManyNodes {
                count: MAX_MAP_NODES + 1,
                max: MAX_MAP_NODES
            })
        );
        let (nodes, _) = square();
        let roads = vec![[0u16, 1u16]; MAX_MAP_EDGES + 1];
        assert_eq!(
            load(&nodes, &roads),
            Err(RoadMapError::TooManyEdges {
                count: MAX_MAP_EDGES + 1,
                max: MAX_MAP_EDGES
            })
        );
    }

    /// The file's own framing: magic, version, CRC, trailing bytes,
    /// section lengths, and incidence lists that do not match the roads.
    #[test]
    fn broken_files_are_refused_never_read() {
        let (nodes, edges) = square();
        let good = write_road_map(&nodes, &edges);
        let a = arena();
        assert!(matches!(
            RoadMap::load(b"TFDQ....", &a),
            Err(RoadMapError::BadMagic {
                found: [b'T', b'F', b'D', b'Q']
            })
        ));
        assert!(matches!(
            RoadMap::load(b"TF", &a),
            Err(RoadMapError::BadMagic { .. })
        ));
        for cut in 4..good.len() {
            assert!(RoadMap::load(&good[..cut], &a).is_err(), "cut at {cut}");
        }
        // Magic (4), version (1), the nodes' length (1), then 32 bytes of
        // nodes: flip a bit of the last one.
        let mut flipped = good.clone();
        flipped[4 + 1 + 1 + 31] ^= 1;
        assert!(matches!(
            RoadMap::load(&flipped, &a),
            Err(RoadMapError::BadCrc { .. })
        ));
        let mut longer = good.clone();
        longer.push(0);
        assert_eq!(
            RoadMap::load(&longer, &a),
            Err(RoadMapError::TrailingBytes { count: 1 })
        );

        // The good map's own sections, to build broken ones from.
        let sections = parse(&good).unwrap();
        let (node_bytes, edge_bytes) = (sections.nodes.to_vec(), sections.edges.to_vec());
        let length_bytes = sections.lengths.to_vec();
        // Road 1 stored 1 cm too long.
        let mut long = length_bytes.clone();
        long[4..8].copy_from_slice(&100.01f32.to_le_bytes());
        let resealed = postcard::to_stdvec_crc32(
            &MapFile {
                lengths: &long,
                ..parse(&good).unwrap()
            },
            CRC32.digest(),
        )
        .unwrap();
        assert_eq!(
            RoadMap::load(&resealed, &a),
            Err(RoadMapError::EdgeLength {
                edge: 1,
                stored: 100.01
            })
        );
        let write = |starts: &[u16], incidence: &[u16], version: u16, nodes: &[u8]| {
            let s: Vec<u8> = starts.iter().flat_map(|v| v.to_le_bytes()).collect();
            let i: Vec<u8> = incidence.iter().flat_map(|v| v.to_le_bytes()).collect();
            let file = MapFile {
                magic: MAP_MAGIC,
                version,
                nodes,
                edges: &edge_bytes,
                lengths: &length_bytes,
                incidence_start: &s,
                incidence: &i,
            };
            postcard::to_stdvec_crc32(&file, CRC32.digest()).unwrap()
        };
        // What write_road_map stores for the square.
        let starts = [0, 3, 5, 8, 10];
        let incidence = [0, 3, 4, 0, 1, 1, 2, 4, 2, 3];
        assert_eq!(write(&starts, &incidence, MAP_VERSION, &node_bytes), good);
        assert_eq!(
            RoadMap::load(&write(&starts, &incidence, 2, &node_bytes), &a),
            Err(RoadMapError::UnsupportedVersion {
                found: 2,
                supported: MAP_VERSION
            })
        );
        assert!(matches!(
            RoadMap::load(
                &write(&starts, &incidence, MAP_VERSION, &node_bytes[..30]),
                &a
            ),
            Err(RoadMapError::SectionLength {
                section: MapSection::Nodes,
                len: 30,
                ..
            })
        ));
        // Junction 0 lists road 1, which does not end there; junction 1
        // lists road 0 twice; the starts run backwards.
        let not_here = [0, 3, 1, 4, 0, 1, 1, 2, 4, 2, 3][1..].to_vec();
        let cases: [(&[u16], Vec<u16>, usize); 3] = [
            (&starts, not_here, 0),
            (&starts, vec![0, 3, 4, 0, 0, 1, 2, 4, 2, 3], 1),
            (&[0, 5, 3, 8, 10], incidence.to_vec(), 0),
        ];
        for (starts, incidence, node) in cases {
            assert_eq!(
                RoadMap::load(&write(starts, &incidence, MAP_VERSION, &node_bytes), &a),
                Err(RoadMapError::Incidence { node }),
                "{starts:?} {incidence:?}"
            );
        }
    }
}
