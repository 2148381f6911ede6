//! The checks every imported city must pass, shared by the integration tests.

use osm::{City, HeightSource, ImportOptions, MAX_HEIGHT_M, MIN_OUTLINE_AREA_M2};

fn cross(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

/// Whether closed segments `p1-p2` and `q1-q2` share a point (the textbook
/// orientation test, written here independently of `geo`).
fn segments_touch(p1: [f64; 2], p2: [f64; 2], q1: [f64; 2], q2: [f64; 2]) -> bool {
    let on = |a: [f64; 2], b: [f64; 2], p: [f64; 2]| {
        p[0] >= a[0].min(b[0])
            && p[0] <= a[0].max(b[0])
            && p[1] >= a[1].min(b[1])
            && p[1] <= a[1].max(b[1])
    };
    let (d1, d2) = (cross(q1, q2, p1), cross(q1, q2, p2));
    let (d3, d4) = (cross(p1, p2, q1), cross(p1, p2, q2));
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    (d1 == 0.0 && on(q1, q2, p1))
        || (d2 == 0.0 && on(q1, q2, p2))
        || (d3 == 0.0 && on(p1, p2, q1))
        || (d4 == 0.0 && on(p1, p2, q2))
}

/// The quadratic reference: no two non-adjacent edges of `ring` touch.
pub fn is_simple(ring: &[[f64; 2]]) -> bool {
    let n = ring.len();
    let edge = |i: usize| (ring[i], ring[(i + 1) % n]);
    for i in 0..n {
        for j in i + 2..n {
            if i == 0 && j == n - 1 {
                continue; // neighbours across the closing vertex
            }
            let ((a, b), (c, d)) = (edge(i), edge(j));
            if segments_touch(a, b, c, d) {
                return false;
            }
        }
    }
    true
}

pub fn signed_area(ring: &[[f64; 2]]) -> f64 {
    let n = ring.len();
    (0..n)
        .map(|i| cross([0.0, 0.0], ring[i], ring[(i + 1) % n]))
        .sum::<f64>()
        / 2.0
}

/// Asserts everything the crate promises about `city` made with `opts`.
pub fn check_city(city: &City, opts: &ImportOptions) {
    let [w, h] = city.size_m;
    let roads = &city.roads;
    assert!(!roads.edges.is_empty());
    for p in &roads.nodes {
        assert!(
            (0.0..=w).contains(&p[0]) && (0.0..=h).contains(&p[1]),
            "node {p:?} outside {w} x {h}"
        );
    }
    // Edges: valid, no loops, no duplicates; the graph connected.
    let n = roads.nodes.len();
    let mut pairs = std::collections::HashSet::new();
    let mut adjacent = vec![Vec::new(); n];
    for e in &roads.edges {
        assert!(e.from < n && e.to < n && e.from != e.to, "{e:?}");
        assert!(
            pairs.insert((e.from.min(e.to), e.from.max(e.to))),
            "duplicate {e:?}"
        );
        adjacent[e.from].push(e.to);
        adjacent[e.to].push(e.from);
    }
    let mut seen = vec![false; n];
    let mut stack = vec![0];
    seen[0] = true;
    while let Some(i) = stack.pop() {
        for &j in &adjacent[i] {
            if !seen[j] {
                seen[j] = true;
                stack.push(j);
            }
        }
    }
    assert!(seen.iter().all(|&s| s), "the road graph is not connected");
    // Buildings: simple, counter-clockwise, reaching into the window, sane heights.
    for b in &city.buildings {
        let o = &b.outline;
        assert!(o.len() >= 3, "{}", b.osm_id);
        assert_ne!(o.first(), o.last(), "{}", b.osm_id);
        assert!(o.windows(2).all(|p| p[0] != p[1]), "{}", b.osm_id);
        assert!(
            signed_area(o) > MIN_OUTLINE_AREA_M2,
            "{} not counter-clockwise",
            b.osm_id
        );
        assert!(is_simple(o), "{} not simple", b.osm_id);
        assert!(o
            .iter()
            .any(|p| (0.0..=w).contains(&p[0]) && (0.0..=h).contains(&p[1])));
        assert!(b.height_m.is_finite() && b.height_m > 0.0 && b.height_m <= MAX_HEIGHT_M);
        if b.height_source == HeightSource::Default {
            assert_eq!(b.height_m, opts.default_height_m);
        }
    }
    // The report adds up (see `Report`'s docs).
    let r = &city.report;
    assert_eq!(
        r.road_ways_seen,
        r.road_ways_missing_nodes + r.road_ways_too_short + r.road_ways_unused + r.road_ways_used
    );
    assert_eq!(
        r.building_ways_seen,
        r.building_ways_missing_nodes
            + r.building_ways_not_closed
            + r.building_ways_outside
            + r.buildings_too_few_vertices
            + r.buildings_too_many_vertices
            + r.buildings_zero_area
            + r.buildings_self_intersecting
            + r.buildings_imported
    );
    assert_eq!(r.buildings_imported, city.buildings.len());
    assert_eq!(
        r.buildings_imported,
        r.heights_from_tag + r.heights_from_levels + r.heights_default
    );
    assert!(
        r.building_relation_outers
            >= r.building_relation_outers_missing + r.building_relation_outers_duplicate
    );
    assert!(r.road_components >= 1);
    let from_relations = city
        .buildings
        .iter()
        .filter(|b| b.relation.is_some())
        .count();
    assert!(
        from_relations
            <= r.building_relation_outers
                - r.building_relation_outers_missing
                - r.building_relation_outers_duplicate
    );
}
