//! Hand-made elements for the rules' tests: nodes placed in the window's
//! metres, ways and relations tagged as OSM would, run through [`build`].

use crate::elements::{Elements, LatLon, Relation, Way};
use crate::projection::Projection;
use crate::{build, Bbox, City, ImportError, ImportOptions};

/// A window at the equator, about 1002 m x 995 m.
pub const WINDOW: Bbox = Bbox {
    south: 0.0,
    west: 0.0,
    north: 0.009,
    east: 0.009,
};

fn owned(tags: &[(&str, &str)]) -> Vec<(String, String)> {
    tags.iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect()
}

/// Elements under construction.
pub struct Fixture {
    pub elements: Elements,
    next_node: i64,
    next_way: i64,
}

impl Fixture {
    pub fn new() -> Fixture {
        Fixture {
            elements: Elements::default(),
            next_node: 1,
            next_way: 1,
        }
    }

    /// A node at `[x, y]` metres in [`WINDOW`]'s frame (to within 1e-9 m).
    pub fn node(&mut self, [x, y]: [f64; 2]) -> i64 {
        let (dlat, dlon) = Projection::new(&WINDOW).degrees_for(1.0);
        let id = self.next_node;
        self.next_node += 1;
        let at = LatLon {
            lat: WINDOW.south + y * dlat,
            lon: WINDOW.west + x * dlon,
        };
        self.elements.nodes.insert(id, at);
        id
    }

    /// A way over `refs` with `tags`.
    pub fn way(&mut self, refs: &[i64], tags: &[(&str, &str)]) -> i64 {
        let id = self.next_way;
        self.next_way += 1;
        self.elements.ways.push(Way {
            id,
            refs: refs.to_vec(),
            tags: owned(tags),
        });
        id
    }

    /// A road through new nodes at `pts`: `highway=residential` plus `tags`.
    pub fn road(&mut self, pts: &[[f64; 2]], tags: &[(&str, &str)]) -> i64 {
        let refs: Vec<i64> = pts.iter().map(|&p| self.node(p)).collect();
        let mut all = vec![("highway", "residential")];
        all.extend_from_slice(tags);
        self.way(&refs, &all)
    }

    /// A closed ring through new nodes at `pts` (the first node repeated at
    /// the end) with `tags`.
    pub fn ring(&mut self, pts: &[[f64; 2]], tags: &[(&str, &str)]) -> i64 {
        let mut refs: Vec<i64> = pts.iter().map(|&p| self.node(p)).collect();
        refs.push(refs[0]);
        self.way(&refs, tags)
    }

    /// A building: a closed ring tagged `building=yes` plus `tags`.
    pub fn building(&mut self, pts: &[[f64; 2]], tags: &[(&str, &str)]) -> i64 {
        let mut all = vec![("building", "yes")];
        all.extend_from_slice(tags);
        self.ring(pts, &all)
    }

    /// A building multipolygon with outer ways `outer`, `n_inner` holes and
    /// `tags` besides `type` and `building`.
    pub fn relation(&mut self, id: i64, outer: &[i64], n_inner: usize, tags: &[(&str, &str)]) {
        let mut all = vec![("type", "multipolygon"), ("building", "yes")];
        all.extend_from_slice(tags);
        self.elements.relations.push(Relation {
            id,
            outer_ways: outer.to_vec(),
            n_outer_not_ways: 0,
            n_inner,
            tags: owned(&all),
        });
    }

    /// A road across the window, so a building test has a city.
    pub fn with_main_road(mut self) -> Fixture {
        self.road(&[[1.0, 1.0], [999.0, 1.0]], &[]);
        self
    }

    pub fn build(&self) -> Result<City, ImportError> {
        build(&self.elements, &WINDOW, &ImportOptions::default())
    }
}

/// A square of side `side` with its south-west corner at `[x, y]`,
/// counter-clockwise.
pub fn square([x, y]: [f64; 2], side: f64) -> Vec<[f64; 2]> {
    vec![[x, y], [x + side, y], [x + side, y + side], [x, y + side]]
}
