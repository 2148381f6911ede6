//! From [`Elements`] to a [`City`]: the pure half of an import.

use rustc_hash::FxHashSet;

use crate::buildings::{build_buildings, is_building};
use crate::elements::Elements;
use crate::projection::Projection;
use crate::roads::{build_roads, is_road};
#[cfg(test)]
use crate::BboxError;
use crate::{Bbox, City, ImportError, ImportOptions, Report};

/// The city in `bbox` made of `elements` by the crate's rules.
///
/// Pure and deterministic: the same elements (in the same way order) give
/// the same city, bit for bit. It never panics on any elements: every way or
/// outline the rules cannot use is counted in [`City::report`]. It fails only
/// on an invalid window or options, or when no drivable road passes through
/// the window.
pub fn build(elements: &Elements, bbox: &Bbox, opts: &ImportOptions) -> Result<City, ImportError> {
    bbox.validate()?;
    opts.validate()?;
    let projection = Projection::new(bbox);
    let size_m = bbox.size_m();
    let outer_ways: FxHashSet<i64> = elements
        .relations
        .iter()
        .flat_map(|r| r.outer_ways.iter().copied())
        .collect();
    let mut report = Report {
        nodes_read: elements.nodes.len(),
        nodes_invalid: elements
            .nodes
            .values()
            .filter(|at| !on_the_globe(at.lat, at.lon))
            .count(),
        ways_read: elements.ways.len(),
        ways_other: elements
            .ways
            .iter()
            .filter(|w| !is_road(w) && !is_building(w) && !outer_ways.contains(&w.id))
            .count(),
        ..Report::default()
    };
    let locate = |id: i64| {
        let at = elements.nodes.get(&id)?;
        on_the_globe(at.lat, at.lon).then(|| projection.to_local(at.lat, at.lon))
    };
    let roads = build_roads(
        elements.ways.iter().filter(|w| is_road(w)),
        locate,
        size_m,
        &mut report,
    );
    if roads.edges.is_empty() {
        return Err(ImportError::NoRoads { bbox: *bbox });
    }
    let buildings = build_buildings(
        &elements.ways,
        &elements.relations,
        locate,
        size_m,
        opts,
        &mut report,
    );
    Ok(City {
        bbox: *bbox,
        size_m,
        roads,
        buildings,
        report,
    })
}

/// Whether a position is a real one: finite, latitude within ±90°,
/// longitude within ±180°.
fn on_the_globe(lat: f64, lon: f64) -> bool {
    (-90.0..=90.0).contains(&lat) && (-180.0..=180.0).contains(&lon)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::elements::LatLon;
    use crate::fixture::{square, Fixture, WINDOW};

    #[test]
    fn nodes_off_the_globe_break_their_ways_not_the_build() {
        let mut f = Fixture::new().with_main_road();
        let good = f.node([100.0, 100.0]);
        for (id, lat, lon) in [
            (-1, f64::NAN, 0.0),
            (-2, 0.001, f64::INFINITY),
            (-3, 95.0, 0.0),
        ] {
            f.elements.nodes.insert(id, LatLon { lat, lon });
            f.way(&[good, id], &[("highway", "primary")]);
        }
        f.way(&[good, -1, -2, good], &[("building", "yes")]);
        let r = f.build().unwrap().report;
        assert_eq!(r.nodes_invalid, 3);
        assert_eq!(r.road_ways_missing_nodes, 3);
        assert_eq!(r.building_ways_missing_nodes, 1);
    }

    #[test]
    fn refuses_bad_windows_and_options_before_building() {
        let f = Fixture::new().with_main_road();
        let upside_down = Bbox {
            south: 1.0,
            ..WINDOW
        };
        let err = build(&f.elements, &upside_down, &ImportOptions::default()).unwrap_err();
        assert!(
            matches!(
                err,
                ImportError::Window(BboxError::SouthNotBelowNorth { .. })
            ),
            "{err:?}"
        );
        for (opts, field) in [
            (
                ImportOptions {
                    default_height_m: f64::NAN,
                    ..ImportOptions::default()
                },
                "default_height_m",
            ),
            (
                ImportOptions {
                    level_height_m: 0.0,
                    ..ImportOptions::default()
                },
                "level_height_m",
            ),
            (
                ImportOptions {
                    default_height_m: 1e6,
                    ..ImportOptions::default()
                },
                "default_height_m",
            ),
        ] {
            let err = build(&f.elements, &WINDOW, &opts).unwrap_err();
            assert!(
                matches!(err, ImportError::BadOption { field: got, .. } if got == field),
                "{err:?}"
            );
            assert!(err.to_string().contains(field), "{err}");
        }
    }

    #[test]
    fn the_same_elements_build_the_same_city() {
        let mut f = Fixture::new();
        f.road(
            &[[-10.0, 50.0], [500.0, 50.0], [500.0, 2000.0]],
            &[("oneway", "yes")],
        );
        f.road(&[[500.0, 50.0], [900.0, 400.0]], &[]);
        f.building(&square([100.0, 100.0], 30.0), &[("building:levels", "3")]);
        let a = f.build().unwrap();
        let b = f.build().unwrap();
        assert_eq!(a, b);
        assert_eq!(a.size_m, WINDOW.size_m());
        assert_eq!(a.buildings[0].height_m, 9.0);
    }
}
