//! The plain element lists [`crate::parse`] makes and [`crate::build`] reads:
//! no PBF types, so the rules are tested on hand-made data.

use rustc_hash::FxHashMap;

/// A node's position, WGS 84 degrees.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LatLon {
    /// Latitude, degrees north.
    pub lat: f64,
    /// Longitude, degrees east.
    pub lon: f64,
}

/// An OSM way: its id, its node references in order and the tags the rules
/// read (the parser keeps only [`KEPT_TAGS`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Way {
    /// OSM way id.
    pub id: i64,
    /// Node ids, in the way's order (a closed way repeats its first).
    pub refs: Vec<i64>,
    /// `(key, value)` pairs.
    pub tags: Vec<(String, String)>,
}

impl Way {
    /// The value of tag `key`, if the way has it.
    pub fn tag(&self, key: &str) -> Option<&str> {
        tag(&self.tags, key)
    }
}

/// An OSM multipolygon relation tagged `building`: the ways of its outer
/// rings, how many inner rings it has, and its tags.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Relation {
    /// OSM relation id.
    pub id: i64,
    /// Ids of its way members with role `outer`.
    pub outer_ways: Vec<i64>,
    /// How many members with role `outer` are not ways (invalid OSM).
    pub n_outer_not_ways: usize,
    /// How many members have role `inner` (the holes, not imported).
    pub n_inner: usize,
    /// `(key, value)` pairs.
    pub tags: Vec<(String, String)>,
}

impl Relation {
    /// The value of tag `key`, if the relation has it.
    pub fn tag(&self, key: &str) -> Option<&str> {
        tag(&self.tags, key)
    }
}

pub(crate) fn tag<'a>(tags: &'a [(String, String)], key: &str) -> Option<&'a str> {
    tags.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
}

/// The tags any rule reads; the parser drops the others.
pub const KEPT_TAGS: [&str; 8] = [
    "type",
    "highway",
    "area",
    "oneway",
    "junction",
    "building",
    "height",
    "building:levels",
];

/// What [`crate::build`] turns into a city.
#[derive(Clone, Debug, Default)]
pub struct Elements {
    /// Node positions by OSM id: at least every node the ways name that the
    /// file holds.
    pub nodes: FxHashMap<i64, LatLon>,
    /// Candidate ways (the parser keeps drivable roads, buildings and the
    /// outer ways of `relations` near the window; a hand-made list may hold
    /// anything).
    pub ways: Vec<Way>,
    /// Building multipolygon relations (the parser keeps those with an outer
    /// way among `ways`).
    pub relations: Vec<Relation>,
}
