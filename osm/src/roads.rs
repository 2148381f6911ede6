//! The drivable road graph: which ways, which direction, clipping, and the
//! largest connected component. The rules are listed in the crate docs.

use std::collections::hash_map::Entry;

use rustc_hash::FxHashMap;

use crate::clip::{clip_segment, point_at};
use crate::elements::Way;
use crate::{Report, RoadEdge, Roads};

/// `highway` values a car may use. Not `footway`, `cycleway`, `path`,
/// `steps`, `pedestrian`, `track`, `bridleway`, `construction`, `proposed`,
/// `platform`, `bus_guideway` or anything else.
pub const DRIVABLE_HIGHWAYS: [&str; 15] = [
    "motorway",
    "trunk",
    "primary",
    "secondary",
    "tertiary",
    "unclassified",
    "residential",
    "living_street",
    "service",
    "road",
    "motorway_link",
    "trunk_link",
    "primary_link",
    "secondary_link",
    "tertiary_link",
];

/// Whether `way` is a drivable road: a drivable `highway` that is not an
/// area (`area=yes` marks a square or a car park outline, not a lane).
pub fn is_road(way: &Way) -> bool {
    way.tag("highway")
        .is_some_and(|h| DRIVABLE_HIGHWAYS.contains(&h))
        && way.tag("area") != Some("yes")
}

/// Which way travel on a road way is legal, relative to its node order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    /// Both ways.
    Both,
    /// Along the node order only.
    Forward,
    /// Against the node order only (`oneway=-1`).
    Backward,
}

/// The legal direction of `way` (OSM `Key:oneway`): `oneway=yes|true|1` is
/// forward, `-1` backward, `no|false|0` both ways; `reversible` and
/// `alternating` (direction changes with time) count as both ways. Without
/// one of these, `junction=roundabout|circular` and `highway=motorway` imply
/// forward, as OSM defines; everything else is two-way.
pub fn direction(way: &Way) -> Direction {
    match way.tag("oneway") {
        Some("yes" | "true" | "1") => return Direction::Forward,
        Some("-1") => return Direction::Backward,
        Some("no" | "false" | "0" | "reversible" | "alternating") => return Direction::Both,
        _ => {}
    }
    let implied = matches!(way.tag("junction"), Some("roundabout" | "circular"))
        || way.tag("highway") == Some("motorway");
    if implied {
        Direction::Forward
    } else {
        Direction::Both
    }
}

/// A graph node before numbering: an OSM node, or the point where the
/// segment between OSM nodes `lo < hi` crosses the window's edge nearest `lo`
/// (`at_hi` false) or nearest `hi`. Clipping always runs `lo -> hi`, so two
/// ways sharing a segment make bit-identical cut points and one node.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum NodeKey {
    Osm(i64),
    Cut { lo: i64, hi: i64, at_hi: bool },
}

/// The graph as it grows: nodes by key, edges by unordered node pair.
#[derive(Default)]
struct Graph {
    node_idx: FxHashMap<NodeKey, usize>,
    nodes: Vec<[f64; 2]>,
    edge_idx: FxHashMap<(usize, usize), usize>,
    edges: Vec<RoadEdge>,
}

impl Graph {
    fn node(&mut self, key: NodeKey, at: [f64; 2]) -> usize {
        let next = self.nodes.len();
        *self.node_idx.entry(key).or_insert_with(|| {
            self.nodes.push(at);
            next
        })
    }

    /// Adds `edge`, or merges it into the edge already between its nodes:
    /// the merged edge is one-way only if both are, the same way round.
    /// Returns whether it was new.
    fn add_edge(&mut self, edge: RoadEdge) -> bool {
        let pair = (edge.from.min(edge.to), edge.from.max(edge.to));
        match self.edge_idx.entry(pair) {
            Entry::Occupied(e) => {
                let kept = &mut self.edges[*e.get()];
                if kept.one_way && !(edge.one_way && edge.from == kept.from) {
                    kept.one_way = false;
                }
                false
            }
            Entry::Vacant(e) => {
                e.insert(self.edges.len());
                self.edges.push(edge);
                true
            }
        }
    }
}

/// The road graph of `ways` in a window of `size` metres, `locate` giving
/// a node's position (`None`: missing or invalid).
pub(crate) fn build_roads<'a>(
    ways: impl Iterator<Item = &'a Way>,
    locate: impl Fn(i64) -> Option<[f64; 2]>,
    size: [f64; 2],
    report: &mut Report,
) -> Roads {
    let mut graph = Graph::default();
    for way in ways {
        report.road_ways_seen += 1;
        let Some(at) = way
            .refs
            .iter()
            .map(|&r| locate(r))
            .collect::<Option<Vec<_>>>()
        else {
            report.road_ways_missing_nodes += 1;
            continue;
        };
        if way.refs.len() < 2 {
            report.road_ways_too_short += 1;
            continue;
        }
        let dir = direction(way);
        let mut used = false;
        for (ids, at) in way.refs.windows(2).zip(at.windows(2)) {
            used |= add_segment(
                &mut graph,
                [ids[0], ids[1]],
                [at[0], at[1]],
                dir,
                size,
                report,
            );
        }
        if used {
            report.road_ways_used += 1;
            report.road_ways_one_way += usize::from(dir != Direction::Both);
        } else {
            report.road_ways_unused += 1;
        }
    }
    largest_component(graph, report)
}

/// Adds the part of segment `a -> b` inside the window; whether it did.
fn add_segment(
    graph: &mut Graph,
    [a, b]: [i64; 2],
    [pa, pb]: [[f64; 2]; 2],
    dir: Direction,
    size: [f64; 2],
    report: &mut Report,
) -> bool {
    if a == b || pa == pb {
        report.road_segments_zero_length += 1;
        return false;
    }
    let forward = a < b;
    let (lo, hi, plo, phi) = if forward {
        (a, b, pa, pb)
    } else {
        (b, a, pb, pa)
    };
    let Some((t0, t1)) = clip_segment(plo, phi, size) else {
        report.road_segments_outside += 1;
        return false;
    };
    let (lo_key, lo_at) = if t0 == 0.0 {
        (NodeKey::Osm(lo), plo)
    } else {
        let at_hi = false;
        (NodeKey::Cut { lo, hi, at_hi }, point_at(plo, phi, t0, size))
    };
    let (hi_key, hi_at) = if t1 == 1.0 {
        (NodeKey::Osm(hi), phi)
    } else {
        let at_hi = true;
        (NodeKey::Cut { lo, hi, at_hi }, point_at(plo, phi, t1, size))
    };
    if lo_at == hi_at {
        // Touches the window in one point (a corner, or an edge end-on).
        report.road_segments_outside += 1;
        return false;
    }
    let n_lo = graph.node(lo_key, lo_at);
    let n_hi = graph.node(hi_key, hi_at);
    let (n_a, n_b) = if forward { (n_lo, n_hi) } else { (n_hi, n_lo) };
    let edge = match dir {
        Direction::Both => RoadEdge {
            from: n_a,
            to: n_b,
            one_way: false,
        },
        Direction::Forward => RoadEdge {
            from: n_a,
            to: n_b,
            one_way: true,
        },
        Direction::Backward => RoadEdge {
            from: n_b,
            to: n_a,
            one_way: true,
        },
    };
    if !graph.add_edge(edge) {
        report.road_segments_duplicate += 1;
    } else if t0 > 0.0 || t1 < 1.0 {
        report.road_segments_clipped += 1;
    }
    true
}

/// The component with the most nodes (ties: the one holding the lowest
/// node index, so the choice is deterministic), renumbered in node order.
///
/// Union-find is written out (path halving, union by size): a graph crate
/// for these fifteen lines would be a dependency for nothing else.
fn largest_component(graph: Graph, report: &mut Report) -> Roads {
    let n = graph.nodes.len();
    let mut parent: Vec<usize> = (0..n).collect();
    let mut size = vec![1usize; n];
    let find = |parent: &mut Vec<usize>, mut i: usize| {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    };
    for e in &graph.edges {
        let (ra, rb) = (find(&mut parent, e.from), find(&mut parent, e.to));
        if ra != rb {
            let (big, small) = if size[ra] >= size[rb] {
                (ra, rb)
            } else {
                (rb, ra)
            };
            parent[small] = big;
            size[big] += size[small];
        }
    }
    let roots: Vec<usize> = (0..n).map(|i| find(&mut parent, i)).collect();
    report.road_components = (0..n).filter(|&i| roots[i] == i).count();
    let Some(max_size) = roots.iter().map(|&r| size[r]).max() else {
        return Roads::default();
    };
    // The first node (lowest index) in a largest component names it.
    let keep = roots
        .iter()
        .copied()
        .find(|&r| size[r] == max_size)
        .unwrap();
    let mut renumber = vec![usize::MAX; n];
    let mut nodes = Vec::with_capacity(size[keep]);
    for i in (0..n).filter(|&i| roots[i] == keep) {
        renumber[i] = nodes.len();
        nodes.push(graph.nodes[i]);
    }
    let edges: Vec<RoadEdge> = graph
        .edges
        .iter()
        .filter(|e| roots[e.from] == keep)
        .map(|e| RoadEdge {
            from: renumber[e.from],
            to: renumber[e.to],
            one_way: e.one_way,
        })
        .collect();
    report.road_nodes_dropped = n - nodes.len();
    report.road_edges_dropped = graph.edges.len() - edges.len();
    Roads { nodes, edges }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixture::{Fixture, WINDOW};
    use crate::ImportError;

    /// The node at `p` (within 1e-6 m: the fixture's degrees round), if any.
    fn node_near(roads: &Roads, p: [f64; 2]) -> Option<usize> {
        let near = |q: [f64; 2]| (p[0] - q[0]).abs() < 1e-6 && (p[1] - q[1]).abs() < 1e-6;
        roads.nodes.iter().position(|&n| near(n))
    }

    /// The edge between the nodes at `a` and `b`, if any.
    fn edge_between(roads: &Roads, a: [f64; 2], b: [f64; 2]) -> Option<RoadEdge> {
        let (ia, ib) = (node_near(roads, a)?, node_near(roads, b)?);
        roads
            .edges
            .iter()
            .copied()
            .find(|e| (e.from, e.to) == (ia, ib) || (e.from, e.to) == (ib, ia))
    }

    #[test]
    fn only_drivable_non_area_highways_are_roads() {
        let way = |tags: &[(&str, &str)]| Way {
            id: 1,
            refs: vec![],
            tags: tags
                .iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect(),
        };
        for h in DRIVABLE_HIGHWAYS {
            assert!(is_road(&way(&[("highway", h)])), "{h}");
        }
        for h in [
            "footway",
            "cycleway",
            "path",
            "steps",
            "pedestrian",
            "track",
            "construction",
            "proposed",
            "bridleway",
            "platform",
        ] {
            assert!(!is_road(&way(&[("highway", h)])), "{h}");
        }
        assert!(!is_road(&way(&[("highway", "service"), ("area", "yes")])));
        assert!(is_road(&way(&[("highway", "service"), ("area", "no")])));
        assert!(!is_road(&way(&[("building", "yes")])));
    }

    #[test]
    fn one_way_follows_the_tags_and_minus_one_reverses() {
        let mut f = Fixture::new();
        let spine = [
            [100.0, 100.0],
            [200.0, 100.0],
            [300.0, 100.0],
            [400.0, 100.0],
            [500.0, 100.0],
        ];
        let n: Vec<i64> = spine.iter().map(|&p| f.node(p)).collect();
        f.way(&[n[0], n[1]], &[("highway", "primary"), ("oneway", "yes")]);
        f.way(&[n[1], n[2]], &[("highway", "primary"), ("oneway", "-1")]);
        f.way(
            &[n[2], n[3]],
            &[("highway", "primary"), ("junction", "roundabout")],
        );
        f.way(&[n[3], n[4]], &[("highway", "motorway"), ("oneway", "no")]);
        let city = f.build().unwrap();
        let e = |i: usize| edge_between(&city.roads, spine[i], spine[i + 1]).unwrap();
        let idx = |i: usize| node_near(&city.roads, spine[i]).unwrap();
        // yes: along the way.
        assert!(e(0).one_way);
        assert_eq!((e(0).from, e(0).to), (idx(0), idx(1)));
        // -1: against it.
        assert!(e(1).one_way);
        assert_eq!((e(1).from, e(1).to), (idx(2), idx(1)));
        // A roundabout implies one-way; an explicit no overrides the motorway's.
        assert!(e(2).one_way);
        assert_eq!((e(2).from, e(2).to), (idx(2), idx(3)));
        assert!(!e(3).one_way);
        assert_eq!(city.report.road_ways_one_way, 3);
    }

    #[test]
    fn a_segment_crossing_the_edge_is_cut_on_it_and_outside_parts_dropped() {
        let mut f = Fixture::new();
        let [w, h] = WINDOW.size_m();
        // In at the west edge, out at the east, one node inside; then a
        // segment wholly outside to the north.
        f.road(
            &[
                [-200.0, 300.0],
                [500.0, 300.0],
                [w + 300.0, 300.0],
                [w + 300.0, h + 300.0],
            ],
            &[],
        );
        // A second way over the same crossing segment, reversed: the same cut node.
        let mut g = f;
        let shared = g.elements.ways[0].refs.clone();
        g.way(&[shared[2], shared[1]], &[("highway", "residential")]);
        let city = g.build().unwrap();
        let r = &city.report;
        assert_eq!(city.roads.nodes.len(), 3, "{:?}", city.roads.nodes);
        assert_eq!(city.roads.edges.len(), 2);
        assert_eq!((r.road_segments_clipped, r.road_segments_outside), (2, 1));
        assert_eq!(r.road_segments_duplicate, 1);
        let xs: Vec<f64> = city.roads.nodes.iter().map(|p| p[0]).collect();
        assert!(xs.contains(&0.0), "{xs:?}");
        assert!(xs.iter().any(|&x| (x - w).abs() < 1e-9 && x <= w), "{xs:?}");
        for p in &city.roads.nodes {
            assert!((p[1] - 300.0).abs() < 1e-6, "{p:?}");
        }
    }

    #[test]
    fn duplicates_merge_directions_and_zero_length_segments_go() {
        let mut f = Fixture::new();
        let a = f.node([100.0, 100.0]);
        let b = f.node([200.0, 100.0]);
        let c = f.node([200.0, 100.0]); // a second node at b's position
        let d = f.node([300.0, 100.0]);
        f.way(&[a, b], &[("highway", "residential"), ("oneway", "yes")]);
        f.way(&[b, a], &[("highway", "residential"), ("oneway", "yes")]);
        f.way(
            &[b, b, c, d],
            &[("highway", "residential"), ("oneway", "yes")],
        );
        f.way(&[c, d], &[("highway", "residential"), ("oneway", "yes")]);
        let city = f.build().unwrap();
        let r = &city.report;
        assert_eq!(r.road_segments_zero_length, 2);
        assert_eq!(r.road_segments_duplicate, 2);
        // a-b one-way both ways round is two-way; c-d one-way twice stays so.
        let ab = edge_between(&city.roads, [100.0, 100.0], [200.0, 100.0]);
        assert!(!ab.unwrap().one_way);
        // b and c sit at one position but are two OSM nodes: the graph keeps
        // both, and only c-d joins c; the component with a-b has 2 nodes,
        // c-d has 2: the first (lowest index) wins.
        assert_eq!(r.road_components, 2);
        assert_eq!(city.roads.nodes.len(), 2);
        assert_eq!((r.road_nodes_dropped, r.road_edges_dropped), (2, 1));
    }

    #[test]
    fn keeps_the_largest_component_and_counts_the_rest() {
        let mut f = Fixture::new();
        f.road(&[[100.0, 100.0], [200.0, 100.0]], &[]);
        f.road(
            &[
                [100.0, 500.0],
                [200.0, 500.0],
                [300.0, 500.0],
                [300.0, 600.0],
            ],
            &[],
        );
        let city = f.build().unwrap();
        assert_eq!(city.roads.nodes.len(), 4);
        assert_eq!(city.roads.edges.len(), 3);
        let r = &city.report;
        assert_eq!(
            (
                r.road_components,
                r.road_nodes_dropped,
                r.road_edges_dropped
            ),
            (2, 2, 1)
        );
        for e in &city.roads.edges {
            assert!(e.from < 4 && e.to < 4 && e.from != e.to);
        }
    }

    #[test]
    fn broken_short_and_outside_ways_are_counted_and_no_road_is_an_error() {
        let mut f = Fixture::new();
        let a = f.node([100.0, 100.0]);
        f.way(&[a, 999_999], &[("highway", "primary")]);
        f.way(&[a], &[("highway", "primary")]);
        f.road(&[[-500.0, -500.0], [-100.0, -100.0]], &[]);
        f.road(&[[100.0, 100.0], [200.0, 200.0]], &[("area", "yes")]);
        f.way(&[a, a], &[("highway", "footway")]);
        let err = f.build().unwrap_err();
        assert!(
            matches!(err, ImportError::NoRoads { bbox } if bbox == WINDOW),
            "{err:?}"
        );
        assert!(err.to_string().contains("0,0,0.009,0.009"), "{err}");
        f.road(&[[10.0, 10.0], [20.0, 10.0]], &[]);
        let r = f.build().unwrap().report;
        assert_eq!(r.road_ways_seen, 4);
        assert_eq!(
            (
                r.road_ways_missing_nodes,
                r.road_ways_too_short,
                r.road_ways_unused,
                r.road_ways_used
            ),
            (1, 1, 1, 1)
        );
        assert_eq!(r.ways_other, 2);
    }
}
