//! What an import makes: a city in the window's local metres.

use crate::{Bbox, Report};

/// A city cut from OpenStreetMap: its road graph and buildings in local
/// metres (x east, y north, from the window's south-west corner).
#[derive(Clone, Debug, PartialEq)]
pub struct City {
    /// The window it was cut from.
    pub bbox: Bbox,
    /// The window's width (east-west) and height (north-south), metres.
    pub size_m: [f64; 2],
    /// The drivable road graph, clipped to the window, one connected component.
    pub roads: Roads,
    /// The buildings with a vertex in the window, whole (not clipped).
    pub buildings: Vec<Building>,
    /// What was kept and skipped, and why.
    pub report: Report,
}

/// The road graph: junctions and bends as nodes, road segments as edges.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Roads {
    /// Node positions `[x, y]`, metres, each inside `[0, w] x [0, h]`.
    pub nodes: Vec<[f64; 2]>,
    /// Segments between nodes: no loops, no two between the same pair, and
    /// (undirected) connected.
    pub edges: Vec<RoadEdge>,
}

/// One road segment.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RoadEdge {
    /// Index into [`Roads::nodes`]; for a one-way edge, where travel starts.
    pub from: usize,
    /// Index into [`Roads::nodes`]; for a one-way edge, where travel ends.
    pub to: usize,
    /// Whether travel is legal only `from -> to`.
    pub one_way: bool,
}

/// A building's footprint and height.
#[derive(Clone, Debug, PartialEq)]
pub struct Building {
    /// The OSM id of the way that draws the outline.
    pub osm_id: i64,
    /// The multipolygon relation whose outer ring the way is, if it is one
    /// (its tags gave the height).
    pub relation: Option<i64>,
    /// Outline `[x, y]`, metres: a simple polygon, counter-clockwise, at
    /// least three vertices, the closing vertex not repeated. It may reach
    /// outside the window.
    pub outline: Vec<[f64; 2]>,
    /// Height above ground, metres, in `(0, MAX_HEIGHT_M]`.
    pub height_m: f64,
    /// Where the height came from.
    pub height_source: HeightSource,
}

/// Where a building's height came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HeightSource {
    /// Its `height` tag.
    Tag,
    /// Its `building:levels` tag times [`crate::ImportOptions::level_height_m`].
    Levels,
    /// [`crate::ImportOptions::default_height_m`].
    Default,
}
