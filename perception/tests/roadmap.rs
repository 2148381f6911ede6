//! Every shipped scenario's roads as the vehicle's road map: the map loads
//! in the runtime, and its junctions, roads, lengths and the roads at each
//! junction are the world's, episode by episode (a family draws its city
//! at each reset).

use perception::road_map_of;
use runtime::limits::MAX_MAP_NODES;
use runtime::roadmap::{RoadMap, RoadMapError};
use runtime::Arena;
use world::scenario::BUILTIN;
use world::{Scenario, World};

/// The map of `s` agrees with its road graph.
fn check(s: &Scenario) {
    let bytes = road_map_of(&s.roads);
    let arena = Arena::square(s.side_m as f32);
    let map = RoadMap::load(&bytes, &arena).unwrap_or_else(|e| panic!("{}: {e}", s.name));
    let roads = &s.roads;
    assert_eq!(map.n_nodes(), roads.nodes().len(), "{}", s.name);
    assert_eq!(map.n_edges(), roads.edges().len(), "{}", s.name);
    for (i, p) in roads.nodes().iter().enumerate() {
        let q = map.node(i);
        assert!((f64::from(q[0]) - p.x).abs() < 1e-3 && (f64::from(q[1]) - p.y).abs() < 1e-3);
    }
    for (i, e) in roads.edges().iter().enumerate() {
        assert_eq!(map.edge(i), [e.a, e.b], "{}", s.name);
        // Junctions are put on the fence's 0.1 mm grid (half of it off, at
        // worst, in x and y at both ends: 0.14 mm) and stored as f32: a
        // real city's short roads off that grid are that far from the
        // world's, lattice roads on it as exact as f32 allows.
        let error = (f64::from(map.edge_length(i)) - roads.edge_length(i)).abs();
        assert!(
            error < 2e-4 || error / roads.edge_length(i) < 1e-6,
            "{}: road {i} is {error} m off",
            s.name
        );
    }
    for node in 0..roads.nodes().len() {
        let mut ours: Vec<(usize, usize)> = map.roads_at(node).collect();
        let mut theirs = roads.neighbours(node).to_vec();
        ours.sort_unstable();
        theirs.sort_unstable();
        assert_eq!(ours, theirs, "{}: junction {node}", s.name);
    }
}

#[test]
fn every_shipped_scenarios_roads_load_as_the_vehicles_map() {
    for (name, _) in BUILTIN {
        let scenario = Scenario::load(name).unwrap();
        let mut world = World::new(scenario);
        for seed in 0..3 {
            world.reset(seed);
            check(world.scenario());
        }
    }
}

#[test]
fn a_world_graph_over_the_runtimes_capacity_is_refused_by_name() {
    let mut s = Scenario::load("paper-n3").unwrap();
    // 65 x 65 junctions, more than the runtime holds; the world takes them.
    s.roads = world::roads::RoadGraph::lattice(640.0, 10.0).unwrap();
    assert!(s.roads.nodes().len() > MAX_MAP_NODES);
    s.side_m = 640.0;
    let bytes = road_map_of(&s.roads);
    assert_eq!(
        RoadMap::load(&bytes, &Arena::square(640.0)),
        Err(RoadMapError::TooManyNodes {
            count: s.roads.nodes().len(),
            max: MAX_MAP_NODES
        })
    );
}
