//! Building footprints: which ways, which of them touch the window, and
//! which outlines are valid. The rules are listed in the crate docs.
//!
//! Validity is `geo`'s: its `Validation` finds a ring's self-intersections
//! with a sweep line (so a 2000-vertex outline costs milliseconds, not the
//! quadratic pair test), its robust `orient2d` decides collinearity exactly,
//! and its `Area` gives the signed area that fixes the winding.

use geo::kernels::{Kernel, Orientation, RobustKernel};
use geo::validation::InvalidPolygon;
use geo::{Area, Coord, LineString, Polygon, Validation};

use rustc_hash::{FxHashMap, FxHashSet};

use crate::elements::{Relation, Way};
use crate::height::height_of;
use crate::{Building, HeightSource, ImportOptions, Report};

/// The most vertices an outline may have. OSM's largest building outlines
/// (stadiums, airport terminals) have a few hundred; more is a mapping error
/// or hostile data, and it bounds the validity check's cost.
pub const MAX_OUTLINE_VERTICES: usize = 2_000;

/// The smallest outline area kept, square metres: below it an outline is a
/// mapping slip (a collapsed sliver), not a building a camera could see.
pub const MIN_OUTLINE_AREA_M2: f64 = 0.5;

/// Whether `way` is tagged a building (`building=*`, any value but `no`).
pub fn is_building(way: &Way) -> bool {
    way.tag("building").is_some_and(|v| v != "no")
}

/// Why an outline is refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OutlineError {
    /// Fewer than three distinct vertices.
    TooFewVertices,
    /// More than [`MAX_OUTLINE_VERTICES`].
    TooManyVertices,
    /// All vertices on one line, or an area of at most [`MIN_OUTLINE_AREA_M2`].
    ZeroArea,
    /// Two edges cross or touch other than neighbours at their shared vertex.
    SelfIntersecting,
}

/// The outline of a closed ring `ring` (its last vertex equal to its first):
/// without repeated vertices, counter-clockwise, or why not.
pub fn outline(ring: &[[f64; 2]]) -> Result<Vec<[f64; 2]>, OutlineError> {
    let mut pts: Vec<[f64; 2]> = Vec::with_capacity(ring.len());
    for &p in ring {
        if pts.last() != Some(&p) {
            pts.push(p);
        }
    }
    // The closing vertex, and any copies of the first one before it.
    while pts.len() > 1 && pts.last() == pts.first() {
        pts.pop();
    }
    if pts.len() < 3 {
        return Err(OutlineError::TooFewVertices);
    }
    if pts.len() > MAX_OUTLINE_VERTICES {
        return Err(OutlineError::TooManyVertices);
    }
    let coord = |[x, y]: [f64; 2]| Coord { x, y };
    let (c0, c1) = (coord(pts[0]), coord(pts[1]));
    if pts[2..]
        .iter()
        .all(|&p| RobustKernel::orient2d(c0, c1, coord(p)) == Orientation::Collinear)
    {
        return Err(OutlineError::ZeroArea);
    }
    let polygon = Polygon::new(LineString::from(pts.clone()), vec![]);
    if polygon
        .validation_errors()
        .iter()
        .any(|e| matches!(e, InvalidPolygon::SelfIntersection(_)))
    {
        return Err(OutlineError::SelfIntersecting);
    }
    let area = polygon.signed_area();
    if area.abs() <= MIN_OUTLINE_AREA_M2 {
        return Err(OutlineError::ZeroArea);
    }
    if area < 0.0 {
        pts.reverse();
    }
    Ok(pts)
}

/// Whether `relation` is a building multipolygon (`type=multipolygon`,
/// `building=*` but `no`).
pub fn is_building_relation(relation: &Relation) -> bool {
    relation.tag("type") == Some("multipolygon")
        && relation.tag("building").is_some_and(|v| v != "no")
}

/// The buildings with a vertex in the window of `size` metres: the ways of
/// `ways` tagged `building`, then the outer rings of the building relations
/// of `relations`. `locate` gives a node's position (`None`: missing or
/// invalid).
pub(crate) fn build_buildings(
    ways: &[Way],
    relations: &[Relation],
    locate: impl Fn(i64) -> Option<[f64; 2]>,
    size: [f64; 2],
    opts: &ImportOptions,
    report: &mut Report,
) -> Vec<Building> {
    let mut buildings = Vec::new();
    let mut add = |way: &Way, relation: Option<&Relation>, report: &mut Report| {
        // A relation's ring takes the relation's tags: its outer way is
        // usually untagged.
        let tags = relation.map_or(&way.tags, |r| &r.tags);
        let ring = way
            .refs
            .iter()
            .map(|&r| locate(r))
            .collect::<Option<Vec<_>>>();
        if let Some(building) = consider(way, ring, size, report) {
            let (height_m, height_source) = height_of(tags, opts, report);
            match height_source {
                HeightSource::Tag => report.heights_from_tag += 1,
                HeightSource::Levels => report.heights_from_levels += 1,
                HeightSource::Default => report.heights_default += 1,
            }
            buildings.push(Building {
                osm_id: way.id,
                relation: relation.map(|r| r.id),
                outline: building,
                height_m,
                height_source,
            });
        }
    };
    for way in ways.iter().filter(|w| is_building(w)) {
        add(way, None, report);
    }
    let by_id: FxHashMap<i64, &Way> = ways.iter().map(|w| (w.id, w)).collect();
    let mut taken: FxHashSet<i64> = FxHashSet::default();
    for relation in relations.iter().filter(|r| is_building_relation(r)) {
        report.building_relations_seen += 1;
        report.building_relation_inners_ignored += relation.n_inner;
        report.building_relation_outers += relation.outer_ways.len() + relation.n_outer_not_ways;
        report.building_relation_outers_missing += relation.n_outer_not_ways;
        for id in &relation.outer_ways {
            match by_id.get(id) {
                None => report.building_relation_outers_missing += 1,
                Some(way) if is_building(way) || !taken.insert(*id) => {
                    report.building_relation_outers_duplicate += 1;
                }
                Some(way) => add(way, Some(relation), report),
            }
        }
    }
    buildings
}

/// The outline of building way `way` (its node positions `ring`, `None` if
/// one is missing) when it is closed, reaches into the window and is
/// valid; otherwise counts why not.
fn consider(
    way: &Way,
    ring: Option<Vec<[f64; 2]>>,
    size: [f64; 2],
    report: &mut Report,
) -> Option<Vec<[f64; 2]>> {
    report.building_ways_seen += 1;
    let inside = |[x, y]: [f64; 2]| (0.0..=size[0]).contains(&x) && (0.0..=size[1]).contains(&y);
    let Some(ring) = ring else {
        report.building_ways_missing_nodes += 1;
        return None;
    };
    if way.refs.len() < 2 || way.refs.first() != way.refs.last() {
        report.building_ways_not_closed += 1;
        return None;
    }
    if !ring.iter().copied().any(inside) {
        report.building_ways_outside += 1;
        return None;
    }
    match outline(&ring) {
        Ok(outline) => {
            report.buildings_imported += 1;
            return Some(outline);
        }
        Err(OutlineError::TooFewVertices) => report.buildings_too_few_vertices += 1,
        Err(OutlineError::TooManyVertices) => report.buildings_too_many_vertices += 1,
        Err(OutlineError::ZeroArea) => report.buildings_zero_area += 1,
        Err(OutlineError::SelfIntersecting) => report.buildings_self_intersecting += 1,
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixture::{square, Fixture, WINDOW};

    fn signed_area(pts: &[[f64; 2]]) -> f64 {
        let n = pts.len();
        (0..n)
            .map(|i| {
                let (a, b) = (pts[i], pts[(i + 1) % n]);
                a[0] * b[1] - b[0] * a[1]
            })
            .sum::<f64>()
            / 2.0
    }

    /// `outline` of the closed ring through `pts`.
    fn check(pts: &[[f64; 2]], expected: Result<usize, OutlineError>) {
        let mut ring = pts.to_vec();
        ring.extend(pts.first());
        let got = outline(&ring);
        assert_eq!(
            got.as_ref().map(Vec::len),
            expected.as_ref().copied(),
            "{pts:?}"
        );
        if let Ok(out) = got {
            assert!(signed_area(&out) > 0.0, "not counter-clockwise: {out:?}");
            assert_ne!(out.first(), out.last());
        }
    }

    #[test]
    fn outlines_are_cleaned_checked_and_made_counter_clockwise() {
        let sq = square([0.0, 0.0], 10.0);
        check(&sq, Ok(4));
        // Clockwise: reversed.
        let cw: Vec<_> = sq.iter().rev().copied().collect();
        check(&cw, Ok(4));
        // Repeated vertices, and the first repeated before the closing one.
        let dup = [sq[0], sq[0], sq[1], sq[2], sq[2], sq[2], sq[3], sq[0]];
        check(&dup, Ok(4));
        // Too few: two distinct vertices, or one.
        check(&[sq[0], sq[1], sq[1]], Err(OutlineError::TooFewVertices));
        check(&[sq[0]], Err(OutlineError::TooFewVertices));
        check(&[], Err(OutlineError::TooFewVertices));
        // Collinear, and a sliver of 0.25 m².
        check(
            &[[0.0, 0.0], [5.0, 5.0], [10.0, 10.0]],
            Err(OutlineError::ZeroArea),
        );
        check(
            &[[0.0, 0.0], [10.0, 0.0], [10.0, 0.05]],
            Err(OutlineError::ZeroArea),
        );
        // The bowtie, symmetric (zero signed area) and not.
        check(
            &[[0.0, 0.0], [10.0, 10.0], [10.0, 0.0], [0.0, 10.0]],
            Err(OutlineError::SelfIntersecting),
        );
        check(
            &[[0.0, 0.0], [10.0, 10.0], [10.0, 0.0], [0.0, 20.0]],
            Err(OutlineError::SelfIntersecting),
        );
        // A ring touching itself at a vertex (a figure eight) and a spike.
        check(
            &[
                [0.0, 0.0],
                [10.0, 0.0],
                [5.0, 5.0],
                [10.0, 10.0],
                [0.0, 10.0],
                [5.0, 5.0],
            ],
            Err(OutlineError::SelfIntersecting),
        );
        check(
            &[
                [0.0, 0.0],
                [10.0, 0.0],
                [20.0, 0.0],
                [10.0, 0.0],
                [10.0, 10.0],
            ],
            Err(OutlineError::SelfIntersecting),
        );
        // Non-convex but simple.
        check(
            &[
                [0.0, 0.0],
                [10.0, 0.0],
                [10.0, 10.0],
                [5.0, 2.0],
                [0.0, 10.0],
            ],
            Ok(5),
        );
    }

    #[test]
    fn vertex_count_is_capped() {
        let circle = |n: usize| -> Vec<[f64; 2]> {
            (0..n)
                .map(|i| {
                    let a = i as f64 * std::f64::consts::TAU / n as f64;
                    [100.0 * a.cos(), 100.0 * a.sin()]
                })
                .collect()
        };
        check(&circle(MAX_OUTLINE_VERTICES), Ok(MAX_OUTLINE_VERTICES));
        check(
            &circle(MAX_OUTLINE_VERTICES + 1),
            Err(OutlineError::TooManyVertices),
        );
        check(&circle(100_000), Err(OutlineError::TooManyVertices));
    }

    #[test]
    fn building_ways_are_kept_whole_or_counted_by_reason() {
        let mut f = Fixture::new().with_main_road();
        let [w, _] = WINDOW.size_m();
        let kept = f.building(&square([100.0, 100.0], 20.0), &[]);
        // Straddling the east edge: kept whole, reaching outside.
        let straddling = f.building(&square([w - 5.0, 100.0], 20.0), &[]);
        f.building(&square([w + 50.0, 100.0], 20.0), &[]);
        f.building(
            &[
                [300.0, 300.0],
                [310.0, 310.0],
                [310.0, 300.0],
                [300.0, 310.0],
            ],
            &[],
        );
        f.building(&[[400.0, 400.0], [405.0, 400.0], [410.0, 400.0]], &[]);
        f.ring(&square([500.0, 500.0], 10.0), &[("building", "no")]);
        let open: Vec<i64> = square([600.0, 600.0], 10.0)
            .into_iter()
            .map(|p| f.node(p))
            .collect();
        f.way(&open, &[("building", "house")]);
        let a = f.node([700.0, 700.0]);
        f.way(&[a, 424_242, a], &[("building", "yes")]);
        let city = f.build().unwrap();
        let r = &city.report;
        assert_eq!(r.building_ways_seen, 7);
        assert_eq!(
            (
                r.building_ways_missing_nodes,
                r.building_ways_not_closed,
                r.building_ways_outside,
                r.buildings_self_intersecting,
                r.buildings_zero_area,
                r.buildings_imported
            ),
            (1, 1, 1, 1, 1, 2)
        );
        let ids: Vec<i64> = city.buildings.iter().map(|b| b.osm_id).collect();
        assert_eq!(ids, [kept, straddling]);
        assert!(city.buildings[1].outline.iter().any(|p| p[0] > w));
        assert_eq!(r.ways_other, 1, "building=no is not a building");
    }

    #[test]
    fn relation_outer_rings_become_buildings_with_the_relation_tags() {
        let mut f = Fixture::new().with_main_road();
        let outer = f.ring(&square([100.0, 100.0], 40.0), &[]);
        let tagged = f.building(&square([200.0, 100.0], 40.0), &[]);
        f.relation(77, &[outer, tagged, 999_999], 2, &[("height", "31 m")]);
        // A second relation naming the same outer way.
        f.relation(78, &[outer], 0, &[]);
        let city = f.build().unwrap();
        let r = &city.report;
        assert_eq!(r.building_relations_seen, 2);
        assert_eq!(r.building_relation_outers, 4);
        assert_eq!(r.building_relation_outers_missing, 1);
        assert_eq!(r.building_relation_outers_duplicate, 2);
        assert_eq!(r.building_relation_inners_ignored, 2);
        assert_eq!(r.building_ways_seen, 2);
        assert_eq!(r.ways_other, 0, "an untagged outer way is a building's");
        let from_relation = city
            .buildings
            .iter()
            .find(|b| b.relation == Some(77))
            .unwrap();
        assert_eq!(from_relation.osm_id, outer);
        assert_eq!(from_relation.height_m, 31.0);
        assert_eq!(from_relation.height_source, HeightSource::Tag);
        let plain = city.buildings.iter().find(|b| b.osm_id == tagged).unwrap();
        assert_eq!(plain.relation, None);
        assert_eq!(plain.height_source, HeightSource::Default);
    }

    #[test]
    fn garbage_heights_fall_back_and_are_counted() {
        let mut f = Fixture::new().with_main_road();
        let tags: [&[(&str, &str)]; 5] = [
            &[("height", "NaN")],
            &[("height", "-12"), ("building:levels", "4")],
            &[("height", "1e9")],
            &[("height", "5000 m"), ("building:levels", "x")],
            &[("height", "12.5 m")],
        ];
        for (i, t) in tags.iter().enumerate() {
            f.building(&square([100.0 + 50.0 * i as f64, 100.0], 20.0), t);
        }
        let city = f.build().unwrap();
        let heights: Vec<(f64, HeightSource)> = city
            .buildings
            .iter()
            .map(|b| (b.height_m, b.height_source))
            .collect();
        assert_eq!(
            heights,
            [
                (9.0, HeightSource::Default),
                (12.0, HeightSource::Levels),
                (9.0, HeightSource::Default),
                (9.0, HeightSource::Default),
                (12.5, HeightSource::Tag),
            ]
        );
        let r = &city.report;
        assert_eq!(
            (r.height_tags_unparsable, r.height_tags_out_of_range),
            (3, 1)
        );
        assert_eq!(r.levels_tags_unparsable, 1);
        assert_eq!(
            (r.heights_from_tag, r.heights_from_levels, r.heights_default),
            (1, 1, 3)
        );
    }
}
