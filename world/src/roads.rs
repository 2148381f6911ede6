//! The road network: junction nodes joined by straight road edges.

use nalgebra::Vector2;

/// One straight road between two junctions.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Edge {
    /// One end (a node index).
    pub a: usize,
    /// The other end (a node index).
    pub b: usize,
}

/// A road graph: junctions (nodes) and straight roads (edges), undirected.
#[derive(Clone, Debug, PartialEq)]
pub struct RoadGraph {
    nodes: Vec<Vector2<f64>>,
    edges: Vec<Edge>,
    /// For each node, the `(edge index, node at the other end)` pairs.
    adjacency: Vec<Vec<(usize, usize)>>,
    /// Each edge's length, metres: the target reads it every tick.
    lengths: Vec<f64>,
}

/// Most junctions a road graph may have.
///
/// It bounds the memory and the time a scenario costs before any episode
/// runs: a 100 x 100 lattice, far more than any city the shipped scenarios
/// describe (paper-n3's has 25). A 10 km arena with 1 m spacing would
/// otherwise ask for 10^8 junctions.
pub const MAX_ROAD_NODES: usize = 10_000;

/// Why a road graph was refused.
#[derive(Clone, Debug, PartialEq)]
pub enum RoadError {
    /// The graph has no edges.
    Empty,
    /// An edge names a node that does not exist.
    NodeOutOfRange {
        /// The edge's index.
        edge: usize,
        /// The node index it named.
        node: usize,
    },
    /// An edge joins a node to itself or has zero length.
    Degenerate {
        /// The edge's index.
        edge: usize,
    },
    /// Some node cannot be reached from node 0.
    NotConnected {
        /// A node that cannot be reached.
        node: usize,
    },
    /// A node lies outside the arena.
    OutsideArena {
        /// The node's index.
        node: usize,
    },
    /// More junctions than [`MAX_ROAD_NODES`].
    TooManyNodes {
        /// The junctions asked for.
        n: f64,
    },
}

impl std::fmt::Display for RoadError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RoadError::Empty => write!(f, "the road graph has no edges"),
            RoadError::NodeOutOfRange { edge, node } => {
                write!(f, "edge {edge} names node {node}, which does not exist")
            }
            RoadError::Degenerate { edge } => write!(f, "edge {edge} has zero length"),
            RoadError::NotConnected { node } => {
                write!(
                    f,
                    "the road graph is not connected: node {node} cannot be reached from node 0"
                )
            }
            RoadError::OutsideArena { node } => write!(f, "node {node} lies outside the arena"),
            RoadError::TooManyNodes { n } => write!(
                f,
                "{n} junctions, more than the {MAX_ROAD_NODES} a road graph may have"
            ),
        }
    }
}

impl std::error::Error for RoadError {}

impl RoadGraph {
    /// A graph from nodes and edges, checked: every edge valid, every node inside
    /// `[0, side]^2`, the whole graph connected.
    pub fn new(
        nodes: Vec<Vector2<f64>>,
        edges: Vec<Edge>,
        side_m: f64,
    ) -> Result<RoadGraph, RoadError> {
        if edges.is_empty() {
            return Err(RoadError::Empty);
        }
        for (idx, n) in nodes.iter().enumerate() {
            if !(n.x >= 0.0 && n.x <= side_m && n.y >= 0.0 && n.y <= side_m) {
                return Err(RoadError::OutsideArena { node: idx });
            }
        }
        let mut adjacency = vec![Vec::new(); nodes.len()];
        for (idx, e) in edges.iter().enumerate() {
            for node in [e.a, e.b] {
                if node >= nodes.len() {
                    return Err(RoadError::NodeOutOfRange { edge: idx, node });
                }
            }
            if e.a == e.b || (nodes[e.a] - nodes[e.b]).norm() < 1e-9 {
                return Err(RoadError::Degenerate { edge: idx });
            }
            adjacency[e.a].push((idx, e.b));
            adjacency[e.b].push((idx, e.a));
        }
        // Connectivity: a depth-first search from node 0.
        let mut seen = vec![false; nodes.len()];
        let mut stack = vec![0usize];
        seen[0] = true;
        while let Some(n) = stack.pop() {
            for &(_, m) in &adjacency[n] {
                if !seen[m] {
                    seen[m] = true;
                    stack.push(m);
                }
            }
        }
        if let Some(node) = seen.iter().position(|s| !s) {
            return Err(RoadError::NotConnected { node });
        }
        let lengths = edges
            .iter()
            .map(|e| (nodes[e.b] - nodes[e.a]).norm())
            .collect();
        Ok(RoadGraph {
            nodes,
            edges,
            adjacency,
            lengths,
        })
    }

    /// The authors' layout: roads on every line `x = k * spacing` and
    /// `y = k * spacing` inside `[0, side]` (for side 100 and spacing 25,
    /// a 5 x 5 lattice of 25 junctions and 40 roads).
    pub fn lattice(side_m: f64, spacing_m: f64) -> Result<RoadGraph, RoadError> {
        let per_side = (side_m / spacing_m).floor() + 1.0;
        let junctions = per_side * per_side;
        if junctions.is_nan() || junctions > MAX_ROAD_NODES as f64 {
            return Err(RoadError::TooManyNodes { n: junctions });
        }
        let n = per_side as usize;
        // `i * spacing` can round past the arena's edge (243 m with 5.4 m
        // spacing gives 243.00000000000003): the last junction is on the edge.
        let at = |i: usize| (i as f64 * spacing_m).min(side_m);
        let mut nodes = Vec::with_capacity(n * n);
        for j in 0..n {
            for i in 0..n {
                nodes.push(Vector2::new(at(i), at(j)));
            }
        }
        let mut edges = Vec::new();
        for j in 0..n {
            for i in 0..n {
                let here = j * n + i;
                if i + 1 < n {
                    edges.push(Edge {
                        a: here,
                        b: here + 1,
                    });
                }
                if j + 1 < n {
                    edges.push(Edge {
                        a: here,
                        b: here + n,
                    });
                }
            }
        }
        RoadGraph::new(nodes, edges, side_m)
    }

    /// Junction positions.
    pub fn nodes(&self) -> &[Vector2<f64>] {
        &self.nodes
    }

    /// Roads.
    pub fn edges(&self) -> &[Edge] {
        &self.edges
    }

    /// The `(edge, other node)` pairs leaving `node`.
    pub fn neighbours(&self, node: usize) -> &[(usize, usize)] {
        &self.adjacency[node]
    }

    /// Length of edge `edge`, metres.
    pub fn edge_length(&self, edge: usize) -> f64 {
        self.lengths[edge]
    }

    /// Distance from the point `p` to the nearest road, metres.
    pub fn distance_to_road(&self, p: &Vector2<f64>) -> f64 {
        self.edges
            .iter()
            .map(|e| {
                let a = self.nodes[e.a];
                let d = self.nodes[e.b] - a;
                let t = ((p - a).dot(&d) / d.norm_squared()).clamp(0.0, 1.0);
                (p - (a + d * t)).norm()
            })
            .fold(f64::INFINITY, f64::min)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lattice_matches_the_authors_layout() {
        let g = RoadGraph::lattice(100.0, 25.0).unwrap();
        assert_eq!(g.nodes().len(), 25);
        assert_eq!(g.edges().len(), 40);
        // A corner has two roads, an edge junction three, an inner one four.
        assert_eq!(g.neighbours(0).len(), 2);
        assert_eq!(g.neighbours(1).len(), 3);
        assert_eq!(g.neighbours(6).len(), 4);
    }

    #[test]
    fn disconnected_graph_is_refused() {
        let nodes = vec![
            Vector2::new(0.0, 0.0),
            Vector2::new(10.0, 0.0),
            Vector2::new(50.0, 50.0),
            Vector2::new(60.0, 50.0),
        ];
        let edges = vec![Edge { a: 0, b: 1 }, Edge { a: 2, b: 3 }];
        assert_eq!(
            RoadGraph::new(nodes, edges, 100.0),
            Err(RoadError::NotConnected { node: 2 })
        );
    }

    #[test]
    fn bad_edges_are_refused() {
        let nodes = vec![Vector2::new(0.0, 0.0), Vector2::new(10.0, 0.0)];
        assert_eq!(
            RoadGraph::new(nodes.clone(), vec![Edge { a: 0, b: 5 }], 100.0),
            Err(RoadError::NodeOutOfRange { edge: 0, node: 5 })
        );
        assert_eq!(
            RoadGraph::new(nodes.clone(), vec![Edge { a: 1, b: 1 }], 100.0),
            Err(RoadError::Degenerate { edge: 0 })
        );
        assert_eq!(
            RoadGraph::new(
                vec![Vector2::new(0.0, 0.0), Vector2::new(120.0, 0.0)],
                vec![Edge { a: 0, b: 1 }],
                100.0
            ),
            Err(RoadError::OutsideArena { node: 1 })
        );
    }
}
