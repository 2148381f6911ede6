//! What validation derives at a cost from a few of a scenario's fields (the
//! road graph, and the junctions an episode may start at), kept by the
//! inputs it was derived from.
//!
//! A plain scenario validates once, so each is derived once whatever this
//! file does. A family's load validates up to `2^11` corners times 4
//! vehicles of one file, and nearly everything those instantiations differ
//! in is a scalar that neither depends on: the road graph is a function of
//! the arena's side and the roads (at most 4 distinct ones over a family's
//! corners), the start rule of the graph, the buildings, the start altitude
//! and `target.start_node` (one per graph and distinct vehicle altitude).
//! Deriving each once per distinct input keeps the load's cost
//! proportional to what is checked: thousands of scalar checks of a few
//! hundred comparisons, and a handful of graphs, instead of a 10,000
//! junction lattice built and checked per instantiation.
//!
//! Each entry is keyed by everything its derivation reads (floats by their
//! bits), so a [`Derived`] gives what a fresh derivation would, whichever
//! scenarios share it.

use std::sync::Arc;

use nalgebra::{Vector2, Vector3};

use super::raw::{Pair, RawPolygon};
use crate::obstacles::Obstacle;
use crate::prism::{Prism, PrismError, Prisms};
use crate::roads::{Edge, RoadError, RoadGraph};

/// A road graph as validation uses it: the graph and its shortest road.
#[derive(Clone, Debug)]
pub(super) struct Roads {
    /// The graph, shared with every instantiation that has the same roads.
    pub(super) graph: Arc<RoadGraph>,
    /// The length of its shortest road, metres (the target's top speed
    /// must stay below it).
    pub(super) shortest_m: f64,
}

/// What a road graph is a function of.
#[derive(Debug, PartialEq)]
enum RoadsInput {
    /// `RoadGraph::lattice(side, spacing)`, both as bits.
    Lattice { side: u64, spacing: u64 },
    /// `RoadGraph::new(nodes, edges, side)`, the side as bits.
    Explicit {
        side: u64,
        nodes: Vec<Pair<f64>>,
        edges: Vec<Pair<usize>>,
    },
}

/// What the start rule is a function of.
#[derive(Debug)]
struct StartInput {
    /// The graph, by identity: an entry of [`Derived::roads`].
    graph: Arc<RoadGraph>,
    obstacles: Vec<Obstacle>,
    /// The buildings over polygons, by identity: an entry of
    /// [`Derived::prisms`].
    prisms: Arc<Prisms>,
    /// The UAV's start altitude, as bits.
    start_alt: u64,
    start_node: Option<usize>,
}

/// Road graphs and start rules derived so far, by input (see the module
/// docs). Lists, not maps: a family's load holds a handful of each.
#[derive(Debug, Default)]
pub(super) struct Derived {
    roads: Vec<(RoadsInput, Result<Roads, RoadError>)>,
    starts: Vec<(StartInput, Arc<Vec<usize>>)>,
    prisms: Vec<(Vec<RawPolygon>, PrismsResult)>,
}

/// The checked buildings of a `[[polygons]]` list, or the first that fails
/// (its index and why).
pub(super) type PrismsResult = Result<Arc<Prisms>, (usize, PrismError)>;

impl Derived {
    /// How many road graphs were built: one per distinct input asked for.
    #[cfg(test)]
    pub(super) fn road_graphs_built(&self) -> usize {
        self.roads.len()
    }

    /// How many times the start rule checked every junction against every
    /// building: one per distinct input asked for.
    #[cfg(test)]
    pub(super) fn start_rules_run(&self) -> usize {
        self.starts.len()
    }

    /// The buildings of the file's `[[polygons]]`, checked ([`Prism::new`])
    /// and indexed once per distinct list.
    pub(super) fn prisms(&mut self, polygons: &[RawPolygon]) -> PrismsResult {
        if let Some((_, found)) = self.prisms.iter().find(|(p, _)| p.as_slice() == polygons) {
            return found.clone();
        }
        let built = polygons
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let outline: Vec<[f64; 2]> = p.outline.iter().map(|v| v.0).collect();
                Prism::new(&outline, p.height_m).map_err(|e| (i, e))
            })
            .collect::<Result<Vec<_>, _>>()
            .map(|all| Arc::new(Prisms::new(all)));
        self.prisms.push((polygons.to_vec(), built.clone()));
        built
    }

    /// `RoadGraph::lattice(side_m, spacing_m)` and its shortest road.
    pub(super) fn lattice(&mut self, side_m: f64, spacing_m: f64) -> Result<Roads, RoadError> {
        let input = RoadsInput::Lattice {
            side: side_m.to_bits(),
            spacing: spacing_m.to_bits(),
        };
        if let Some(found) = self.find_roads(|i| *i == input) {
            return found;
        }
        self.insert_roads(input, RoadGraph::lattice(side_m, spacing_m))
    }

    /// The graph of the file's `nodes` and `edges` in an arena of side
    /// `side_m` (`RoadGraph::new`), and its shortest road.
    pub(super) fn explicit(
        &mut self,
        side_m: f64,
        nodes: &[Pair<f64>],
        edges: &[Pair<usize>],
    ) -> Result<Roads, RoadError> {
        let side = side_m.to_bits();
        let same = |i: &RoadsInput| match i {
            RoadsInput::Explicit {
                side: s,
                nodes: n,
                edges: e,
            } => *s == side && n.as_slice() == nodes && e.as_slice() == edges,
            RoadsInput::Lattice { .. } => false,
        };
        if let Some(found) = self.find_roads(same) {
            return found;
        }
        let graph = RoadGraph::new(
            nodes.iter().map(|p| Vector2::new(p[0], p[1])).collect(),
            edges.iter().map(|e| Edge { a: e[0], b: e[1] }).collect(),
            side_m,
        );
        let input = RoadsInput::Explicit {
            side,
            nodes: nodes.to_vec(),
            edges: edges.to_vec(),
        };
        self.insert_roads(input, graph)
    }

    fn find_roads(&self, same: impl Fn(&RoadsInput) -> bool) -> Option<Result<Roads, RoadError>> {
        self.roads
            .iter()
            .find(|(input, _)| same(input))
            .map(|(_, roads)| roads.clone())
    }

    fn insert_roads(
        &mut self,
        input: RoadsInput,
        graph: Result<RoadGraph, RoadError>,
    ) -> Result<Roads, RoadError> {
        let roads = graph.map(|g| Roads {
            shortest_m: (0..g.edges().len())
                .map(|e| g.edge_length(e))
                .fold(f64::INFINITY, f64::min),
            graph: Arc::new(g),
        });
        self.roads.push((input, roads.clone()));
        roads
    }

    /// The junctions an episode may start at: an episode starts with the
    /// target at a junction and the UAV above it at `start_alt_m`, so keep
    /// only junctions where that is clear of every building over the whole
    /// track of moving ones (checked at tick 0), and only `start_node` if
    /// the file names one.
    pub(super) fn start_nodes(
        &mut self,
        graph: &Arc<RoadGraph>,
        obstacles: &[Obstacle],
        prisms: &Arc<Prisms>,
        start_alt_m: f64,
        start_node: Option<usize>,
    ) -> Arc<Vec<usize>> {
        let start_alt = start_alt_m.to_bits();
        let found = self.starts.iter().find(|(i, _)| {
            Arc::ptr_eq(&i.graph, graph)
                && i.start_alt == start_alt
                && i.start_node == start_node
                && i.obstacles == obstacles
                && Arc::ptr_eq(&i.prisms, prisms)
        });
        if let Some((_, nodes)) = found {
            return Arc::clone(nodes);
        }
        let nodes: Vec<usize> = (0..graph.nodes().len())
            .filter(|&n| {
                let p = graph.nodes()[n];
                let start = Vector3::new(p.x, p.y, start_alt_m);
                obstacles.iter().all(|o| !o.at(0).contains(&start)) && !prisms.contains(&start)
            })
            .filter(|&n| start_node.is_none_or(|s| s == n))
            .collect();
        let nodes = Arc::new(nodes);
        let input = StartInput {
            graph: Arc::clone(graph),
            obstacles: obstacles.to_vec(),
            prisms: Arc::clone(prisms),
            start_alt,
            start_node,
        };
        self.starts.push((input, Arc::clone(&nodes)));
        nodes
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Cylinder;

    #[test]
    fn each_input_gets_what_a_fresh_derivation_gives_and_is_derived_once() {
        let mut d = Derived::default();
        for (side, spacing) in [(100.0, 25.0), (100.0, 20.0), (120.0, 25.0), (100.0, 25.0)] {
            let roads = d.lattice(side, spacing).unwrap();
            assert_eq!(*roads.graph, RoadGraph::lattice(side, spacing).unwrap());
            assert_eq!(roads.shortest_m, spacing);
        }
        // A refusal is kept as well, and given again.
        for _ in 0..2 {
            assert_eq!(
                d.lattice(10_000.0, 1.0).unwrap_err(),
                RoadGraph::lattice(10_000.0, 1.0).unwrap_err()
            );
        }
        assert_eq!(d.road_graphs_built(), 4);

        // The file's own roads, keyed by their nodes and edges too: the
        // same nodes in a smaller arena lie outside it.
        let nodes = [Pair([0.0, 0.0]), Pair([50.0, 0.0])];
        let edges = [Pair([0, 1])];
        assert!(d.explicit(60.0, &nodes, &edges).is_ok());
        assert!(d.explicit(40.0, &nodes, &edges).is_err());
        let longer = [Pair([0.0, 0.0]), Pair([60.0, 0.0])];
        assert_eq!(d.explicit(60.0, &longer, &edges).unwrap().shortest_m, 60.0);
        assert!(d.explicit(60.0, &nodes, &edges).is_ok());
        assert_eq!(d.road_graphs_built(), 7);

        // A 10 m tall building over junction 0: clear from above it only.
        let graph = d.lattice(100.0, 25.0).unwrap().graph;
        let tower = [Obstacle {
            base: Cylinder::new(0.0, 0.0, 5.0, 10.0),
            moves_to: None,
            speed: 0.0,
        }];
        let none = Arc::new(Prisms::default());
        assert_eq!(d.start_nodes(&graph, &tower, &none, 5.0, Some(0)).len(), 0);
        assert_eq!(d.start_nodes(&graph, &tower, &none, 20.0, Some(0)).len(), 1);
        assert_eq!(d.start_nodes(&graph, &tower, &none, 5.0, None).len(), 24);
        assert_eq!(d.start_nodes(&graph, &[], &none, 5.0, Some(0)).len(), 1);
        assert_eq!(d.start_nodes(&graph, &tower, &none, 5.0, Some(0)).len(), 0);
        assert_eq!(d.start_rules_run(), 4);
    }
}
