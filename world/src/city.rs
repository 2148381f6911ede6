//! A real city as the world flies it: an OpenStreetMap import
//! ([`osm::City`]) made into a road graph the target can drive and
//! buildings over polygons ([`Prism`]s).
//!
//! Two things change on the way, both documented in `docs/scenarios.md`:
//!
//! - **Short roads are contracted.** OpenStreetMap draws a curve as many
//!   nodes a metre or two apart, and a dual carriageway's junctions lie a
//!   few metres from each other. The target must cover no more than the
//!   shortest road in a tick (scenario validation), so every road shorter
//!   than [`CityOptions::min_road_m`] is contracted, shortest first: its
//!   two ends become one node, where the end with more roads was (the
//!   lower index on a tie), so that junctions stay put and bends give way.
//!   Contraction keeps the graph connected; loops and second roads between
//!   the same two nodes that it makes are dropped.
//! - **One-way streets are driven both ways.** The world's road graph is
//!   undirected (so are the runtime's road map and belief); the import's
//!   one-way flags are counted, not obeyed.
//!
//! A building whose outline the world's own check refuses
//! ([`Prism::new`], stricter than the import's: no edge may touch another)
//! is left out and counted.

use std::path::Path;

use nalgebra::Vector2;

use crate::prism::{Prism, PrismError};
use crate::roads::{Edge, RoadError, RoadGraph};

/// How an import becomes the world's city.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CityOptions {
    /// Roads shorter than this are contracted, metres (4 m by default:
    /// above every shipped target's top speed of 1.5 m a tick).
    pub min_road_m: f64,
}

impl Default for CityOptions {
    fn default() -> Self {
        CityOptions { min_road_m: 4.0 }
    }
}

/// A city ready for a scenario: roads in `[0, w] x [0, h]` and buildings.
#[derive(Clone, Debug, PartialEq)]
pub struct CityMap {
    /// The window's width and height, metres.
    pub size_m: [f64; 2],
    /// Road nodes, metres.
    pub nodes: Vec<Vector2<f64>>,
    /// Roads between them: connected, none shorter than the minimum.
    pub edges: Vec<Edge>,
    /// The buildings.
    pub prisms: Vec<Prism>,
    /// What the conversion changed.
    pub report: CityReport,
}

/// What [`city_map`] contracted, ignored and left out.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CityReport {
    /// Roads contracted into a node for being shorter than the minimum.
    pub roads_contracted: usize,
    /// Roads dropped as loops or repeats that contraction made.
    pub roads_merged: usize,
    /// One-way roads, driven both ways.
    pub one_way_roads: usize,
    /// Buildings the world's outline check refused, with why.
    pub buildings_refused: Vec<(i64, PrismError)>,
}

/// Why a city cannot be flown.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum CityError {
    /// The minimum road length is not a positive number.
    BadMinRoad(f64),
    /// After contraction no road is left (the window's roads are all
    /// shorter than the minimum, together).
    NoRoads,
    /// The contracted graph is not one the world accepts.
    Roads(RoadError),
}

impl std::fmt::Display for CityError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CityError::BadMinRoad(m) => {
                write!(f, "the minimum road length {m} m is not a positive number")
            }
            CityError::NoRoads => write!(
                f,
                "no road is left once roads shorter than the minimum are contracted"
            ),
            CityError::Roads(e) => write!(f, "the contracted road graph is refused: {e}"),
        }
    }
}

impl std::error::Error for CityError {}

/// What names the extract shipped in the `osm` crate (central Helsinki)
/// wherever a map's file is asked for.
pub const BUILTIN_HELSINKI: &str = "builtin:helsinki";

/// The window `bbox` of the map `source`: [`BUILTIN_HELSINKI`], or an
/// `.osm.pbf` file's path, relative to the folder `base` (a scenario's).
pub fn import(source: &str, base: &Path, bbox: &osm::Bbox) -> Result<osm::City, osm::ImportError> {
    let opts = osm::ImportOptions::default();
    match source {
        BUILTIN_HELSINKI => osm::import_bytes(osm::HELSINKI_PBF, bbox, &opts),
        path => osm::import_file(&base.join(path), bbox, &opts),
    }
}

/// The world's city from an import.
pub fn city_map(city: &osm::City, opts: &CityOptions) -> Result<CityMap, CityError> {
    if !(opts.min_road_m.is_finite() && opts.min_road_m > 0.0) {
        return Err(CityError::BadMinRoad(opts.min_road_m));
    }
    let mut report = CityReport {
        one_way_roads: city.roads.edges.iter().filter(|e| e.one_way).count(),
        ..CityReport::default()
    };
    let nodes: Vec<Vector2<f64>> = city
        .roads
        .nodes
        .iter()
        .map(|&[x, y]| Vector2::new(x, y))
        .collect();
    let edges: Vec<(usize, usize)> = city.roads.edges.iter().map(|e| (e.from, e.to)).collect();
    let (nodes, edges) = contract(nodes, edges, opts.min_road_m, &mut report);
    if edges.is_empty() {
        return Err(CityError::NoRoads);
    }
    let side = city.size_m[0].max(city.size_m[1]);
    // Validate now, so that a scenario written from this map loads.
    RoadGraph::new(
        nodes.clone(),
        edges.iter().map(|&(a, b)| Edge { a, b }).collect(),
        side,
    )
    .map_err(CityError::Roads)?;
    let mut prisms = Vec::with_capacity(city.buildings.len());
    for b in &city.buildings {
        match Prism::new(&b.outline, b.height_m) {
            Ok(p) => prisms.push(p),
            Err(e) => report.buildings_refused.push((b.osm_id, e)),
        }
    }
    Ok(CityMap {
        size_m: city.size_m,
        edges: edges.into_iter().map(|(a, b)| Edge { a, b }).collect(),
        nodes,
        prisms,
        report,
    })
}

/// Contract roads shorter than `min_m`, shortest first (see the module
/// docs), then renumber the nodes still in use in their first order.
///
/// Each contraction removes a node, so there are at most as many rounds as
/// nodes; a round scans the roads, which for the few thousand of a city
/// window is milliseconds.
fn contract(
    nodes: Vec<Vector2<f64>>,
    edges: Vec<(usize, usize)>,
    min_m: f64,
    report: &mut CityReport,
) -> (Vec<Vector2<f64>>, Vec<(usize, usize)>) {
    let mut edges = dedupe(edges, report);
    loop {
        let shortest = edges
            .iter()
            .enumerate()
            .map(|(i, &(a, b))| ((nodes[a] - nodes[b]).norm(), i))
            .filter(|&(len, _)| len < min_m)
            .min_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        let Some((_, i)) = shortest else {
            break;
        };
        let (a, b) = edges[i];
        let degree = |n: usize| edges.iter().filter(|&&(p, q)| p == n || q == n).count();
        let (keep, gone) = match degree(a).cmp(&degree(b)) {
            std::cmp::Ordering::Less => (b, a),
            std::cmp::Ordering::Greater => (a, b),
            std::cmp::Ordering::Equal => (a.min(b), a.max(b)),
        };
        report.roads_contracted += 1;
        for e in &mut edges {
            for end in [&mut e.0, &mut e.1] {
                if *end == gone {
                    *end = keep;
                }
            }
        }
        // `gone` is no road's end now; the renumbering leaves it out.
        edges = dedupe(edges, report);
    }
    let mut index = vec![usize::MAX; nodes.len()];
    let mut kept = Vec::new();
    for e in &mut edges {
        for end in [&mut e.0, &mut e.1] {
            if index[*end] == usize::MAX {
                index[*end] = kept.len();
                kept.push(nodes[*end]);
            }
            *end = index[*end];
        }
    }
    (kept, edges)
}

/// [`contract`] without its report: a window's roads, cut from a map that
/// was contracted once already.
pub(crate) fn contract_roads(
    nodes: Vec<Vector2<f64>>,
    edges: Vec<(usize, usize)>,
    min_m: f64,
) -> (Vec<Vector2<f64>>, Vec<(usize, usize)>) {
    contract(nodes, edges, min_m, &mut CityReport::default())
}

/// Drop loops and repeated roads (either way round), keeping first ones.
fn dedupe(edges: Vec<(usize, usize)>, report: &mut CityReport) -> Vec<(usize, usize)> {
    let mut seen = std::collections::HashSet::with_capacity(edges.len());
    let n = edges.len();
    let out: Vec<(usize, usize)> = edges
        .into_iter()
        .filter(|&(a, b)| a != b && seen.insert((a.min(b), a.max(b))))
        .collect();
    report.roads_merged += n - out.len();
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn graph(
        nodes: &[[f64; 2]],
        edges: &[(usize, usize)],
    ) -> (Vec<Vector2<f64>>, Vec<(usize, usize)>) {
        (
            nodes.iter().map(|&[x, y]| Vector2::new(x, y)).collect(),
            edges.to_vec(),
        )
    }

    #[test]
    fn a_bent_road_keeps_its_junctions_and_loses_close_bends() {
        // A junction at the origin with three roads; one of them bends
        // every metre for 10 m to a dead end at (10, 0).
        let mut pts = vec![[0.0, 0.0], [0.0, 20.0], [-20.0, 0.0]];
        let mut edges = vec![(0, 1), (0, 2)];
        for i in 1..=10 {
            pts.push([i as f64, 0.0]);
            edges.push((if i == 1 { 0 } else { pts.len() - 2 }, pts.len() - 1));
        }
        let (nodes, edges) = graph(&pts, &edges);
        let mut report = CityReport::default();
        let (nodes, edges) = contract(nodes, edges, 4.0, &mut report);
        for &(a, b) in &edges {
            assert!(
                (nodes[a] - nodes[b]).norm() >= 4.0,
                "{:?} {:?}",
                nodes[a],
                nodes[b]
            );
        }
        assert!(
            nodes.contains(&Vector2::new(0.0, 0.0)),
            "the junction stays put"
        );
        assert!(nodes.contains(&Vector2::new(0.0, 20.0)));
        let east = nodes.iter().map(|p| p.x).fold(f64::MIN, f64::max);
        assert!(east >= 6.0, "the bent road still reaches east ({east} m)");
        assert!(report.roads_contracted >= 6, "{report:?}");
    }

    #[test]
    fn close_junctions_merge_and_repeated_roads_go() {
        // Two junctions 1 m apart, both joined to the same far node: the
        // contraction makes the two long roads one.
        let (nodes, edges) = graph(
            &[[0.0, 0.0], [1.0, 0.0], [0.0, 30.0], [30.0, 0.0]],
            &[(0, 1), (0, 2), (1, 2), (1, 3)],
        );
        let mut report = CityReport::default();
        let (nodes, edges) = contract(nodes, edges, 4.0, &mut report);
        assert_eq!(nodes.len(), 3);
        assert_eq!(edges.len(), 2);
        assert_eq!((report.roads_contracted, report.roads_merged), (1, 2));
        // Node 1 had two roads beside the short one, node 0 one: node 1 stays.
        assert_eq!(nodes[0], Vector2::new(1.0, 0.0));
    }

    #[test]
    fn the_helsinki_extract_becomes_a_city_the_world_accepts() {
        let city = osm::import_bytes(
            osm::HELSINKI_PBF,
            &osm::HELSINKI_BBOX,
            &osm::ImportOptions::default(),
        )
        .unwrap();
        let map = city_map(&city, &CityOptions::default()).unwrap();
        assert!(map.edges.len() > 300, "{} roads", map.edges.len());
        for e in &map.edges {
            assert!((map.nodes[e.a] - map.nodes[e.b]).norm() >= 4.0);
        }
        let refused = map.report.buildings_refused.len();
        assert_eq!(map.prisms.len() + refused, city.buildings.len());
        assert!(refused * 50 < city.buildings.len(), "{refused} refused");
        assert_eq!(
            city_map(&city, &CityOptions { min_road_m: -1.0 }),
            Err(CityError::BadMinRoad(-1.0))
        );
    }
}
