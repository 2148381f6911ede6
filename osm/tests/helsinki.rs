//! The shipped Helsinki extract, imported whole and through a 400 m window.
//! Every number asserted here was measured on the extract by these tests.

mod common;

use common::check_city;
use osm::{
    import_bytes, import_file, Bbox, City, HeightSource, ImportError, ImportOptions, HELSINKI_BBOX,
    HELSINKI_PBF,
};

fn import(bbox: &Bbox) -> City {
    let opts = ImportOptions::default();
    let city = import_bytes(HELSINKI_PBF, bbox, &opts).unwrap();
    check_city(&city, &opts);
    city
}

fn count(city: &City, source: HeightSource) -> usize {
    city.buildings
        .iter()
        .filter(|b| b.height_source == source)
        .count()
}

#[test]
fn the_extent_constant_is_the_measured_one() {
    let measured = osm::extent(HELSINKI_PBF, "helsinki").unwrap().unwrap();
    assert_eq!(measured, HELSINKI_BBOX);
    let [w, h] = HELSINKI_BBOX.size_m();
    assert_eq!([w.round(), h.round()], [1012.0, 1666.0]);
}

#[test]
fn the_whole_extract() {
    let city = import(&HELSINKI_BBOX);
    let r = &city.report;
    // Roads: 996 drivable ways, 63 of them naming nodes cut off by the
    // extract's edge; 8 components, the largest kept.
    assert_eq!(
        (city.roads.nodes.len(), city.roads.edges.len()),
        (2001, 2107)
    );
    assert_eq!(
        (
            r.road_ways_seen,
            r.road_ways_missing_nodes,
            r.road_ways_used
        ),
        (996, 63, 933)
    );
    assert_eq!(r.road_ways_one_way, 446);
    assert_eq!(
        (
            r.road_components,
            r.road_nodes_dropped,
            r.road_edges_dropped
        ),
        (8, 41, 34)
    );
    assert_eq!(
        r.road_segments_clipped + r.road_segments_outside,
        0,
        "every node is inside"
    );
    let one_way = city.roads.edges.iter().filter(|e| e.one_way).count();
    assert!(one_way > 0 && one_way < city.roads.edges.len());
    // Buildings: 433 tagged ways (144 with building:levels, 17 with height)
    // and 67 multipolygon relations (69 outer ways, 2 of them tagged
    // themselves); 54 outlines name nodes outside the extract.
    assert_eq!(r.building_relations_seen, 67);
    assert_eq!(
        (
            r.building_relation_outers,
            r.building_relation_outers_duplicate
        ),
        (69, 2)
    );
    assert_eq!(r.building_relation_inners_ignored, 77);
    assert_eq!(
        (r.building_ways_seen, r.building_ways_missing_nodes),
        (500, 54)
    );
    assert_eq!(city.buildings.len(), 446);
    let from_relations = city
        .buildings
        .iter()
        .filter(|b| b.relation.is_some())
        .count();
    assert_eq!(from_relations, 61);
    assert_eq!(
        (
            count(&city, HeightSource::Tag),
            count(&city, HeightSource::Levels),
            count(&city, HeightSource::Default)
        ),
        (16, 140, 290)
    );
    // Nothing else was wrong with this extract's outlines or heights.
    assert_eq!(
        r.buildings_too_few_vertices
            + r.buildings_zero_area
            + r.buildings_self_intersecting
            + r.buildings_too_many_vertices,
        0
    );
    assert_eq!(
        r.height_tags_unparsable
            + r.height_tags_out_of_range
            + r.levels_tags_unparsable
            + r.levels_tags_out_of_range,
        0
    );
}

#[test]
fn a_400_m_window_in_the_centre() {
    let bbox: Bbox = "60.1698,24.9407,60.1734,24.9479".parse().unwrap();
    let [w, h] = bbox.size_m();
    assert!(
        (395.0..405.0).contains(&w) && (395.0..405.0).contains(&h),
        "{w} x {h}"
    );
    let city = import(&bbox);
    let r = &city.report;
    assert_eq!((city.roads.nodes.len(), city.roads.edges.len()), (253, 265));
    assert_eq!((r.road_ways_used, r.road_ways_unused), (131, 802));
    // Clipping leaves fragments (a road across a corner): 4 components.
    assert_eq!(
        (
            r.road_components,
            r.road_nodes_dropped,
            r.road_edges_dropped
        ),
        (4, 64, 63)
    );
    assert_eq!((city.buildings.len(), r.building_ways_outside), (57, 389));
    assert_eq!(
        (
            count(&city, HeightSource::Tag),
            count(&city, HeightSource::Levels),
            count(&city, HeightSource::Default)
        ),
        (0, 15, 42)
    );
    // Roads leave the window: 16 segments cut, with nodes on its edges.
    assert_eq!(r.road_segments_clipped, 16);
    let on_edge = city
        .roads
        .nodes
        .iter()
        .filter(|p| {
            p[0] == 0.0 || p[1] == 0.0 || (p[0] - w).abs() < 1e-9 || (p[1] - h).abs() < 1e-9
        })
        .count();
    assert!(on_edge > 0);
    // Buildings straddling the edge are whole.
    assert!(city.buildings.iter().any(|b| b
        .outline
        .iter()
        .any(|p| p[0] < 0.0 || p[0] > w || p[1] < 0.0 || p[1] > h)));
}

#[test]
fn a_file_imports_as_its_bytes_do() {
    let dir = std::env::temp_dir().join(format!("tfdqn-osm-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("helsinki.osm.pbf");
    std::fs::write(&path, HELSINKI_PBF).unwrap();
    let bbox: Bbox = "60.1698,24.9407,60.1734,24.9479".parse().unwrap();
    let opts = ImportOptions::default();
    assert_eq!(
        import_file(&path, &bbox, &opts).unwrap(),
        import_bytes(HELSINKI_PBF, &bbox, &opts).unwrap()
    );
    // A missing file and a directory are refused, naming the path.
    let missing = dir.join("missing.osm.pbf");
    let err = import_file(&missing, &bbox, &opts).unwrap_err();
    assert!(
        matches!(err, ImportError::Input(_)) && err.to_string().contains("missing.osm.pbf"),
        "{err}"
    );
    let err = import_file(&dir, &bbox, &opts).unwrap_err();
    assert!(err.to_string().contains("not a regular file"), "{err}");
    // A bad window is refused before the file is read.
    let bad = Bbox { north: 0.0, ..bbox };
    assert!(matches!(
        import_file(&missing, &bad, &opts).unwrap_err(),
        ImportError::Window(_)
    ));
    // Parse errors name the file.
    std::fs::write(&path, b"not a pbf at all").unwrap();
    let err = import_file(&path, &bbox, &opts).unwrap_err();
    assert!(
        matches!(err, ImportError::Parse { .. }) && err.to_string().contains("helsinki.osm.pbf"),
        "{err}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}
