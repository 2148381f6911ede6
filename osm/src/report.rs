//! What an import kept, and everything it skipped and why.

/// Counts of what the rules kept and skipped, by reason.
///
/// Every considered way ends in exactly one outcome, so:
///
/// - `road_ways_seen == road_ways_missing_nodes + road_ways_too_short +
///   road_ways_unused + road_ways_used`;
/// - `building_relation_outers == building_relation_outers_missing +
///   building_relation_outers_duplicate + (the outer ways considered)`, and
///   `building_ways_seen` counts the tagged building ways and those outer
///   ways;
/// - `building_ways_seen == building_ways_missing_nodes +
///   building_ways_not_closed + building_ways_outside +
///   buildings_too_few_vertices + buildings_too_many_vertices +
///   buildings_zero_area + buildings_self_intersecting + buildings_imported`;
/// - `buildings_imported == heights_from_tag + heights_from_levels +
///   heights_default`.
///
/// The tests check these on every import.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Report {
    /// Node positions the build was given.
    pub nodes_read: usize,
    /// Of those, positions that are not finite or not on the globe (±90°,
    /// ±180°); ways naming them count as naming missing nodes.
    pub nodes_invalid: usize,
    /// Ways the build was given.
    pub ways_read: usize,
    /// Of those, ways that are neither a drivable road nor a building.
    pub ways_other: usize,

    /// Drivable road ways considered.
    pub road_ways_seen: usize,
    /// Road ways skipped because a node they name is missing or invalid.
    pub road_ways_missing_nodes: usize,
    /// Road ways with fewer than two nodes.
    pub road_ways_too_short: usize,
    /// Road ways with no segment of positive length inside the window.
    pub road_ways_unused: usize,
    /// Road ways that gave at least one edge.
    pub road_ways_used: usize,
    /// Of the used road ways, those that are one-way.
    pub road_ways_one_way: usize,
    /// Segments dropped because both ends are one node or one position.
    pub road_segments_zero_length: usize,
    /// Segments dropped because they are outside the window or only touch it.
    pub road_segments_outside: usize,
    /// Segments added to the graph after being cut at the window's edge
    /// (a node inserted on the edge).
    pub road_segments_clipped: usize,
    /// Segments dropped because an edge between the same two nodes was
    /// already in the graph (their directions are merged, see the crate docs).
    pub road_segments_duplicate: usize,
    /// Connected components of the clipped graph, before keeping the largest.
    pub road_components: usize,
    /// Nodes dropped with the smaller components.
    pub road_nodes_dropped: usize,
    /// Edges dropped with the smaller components.
    pub road_edges_dropped: usize,

    /// Building multipolygon relations considered.
    pub building_relations_seen: usize,
    /// Their members with role `outer`.
    pub building_relation_outers: usize,
    /// Outer members that are not ways or not in the file.
    pub building_relation_outers_missing: usize,
    /// Outer ways already a building: tagged `building` themselves (imported
    /// as such) or the outer way of an earlier relation.
    pub building_relation_outers_duplicate: usize,
    /// Inner members (courtyards) not imported: their outer ring is filled.
    pub building_relation_inners_ignored: usize,
    /// Building outlines considered: ways tagged `building`, and the outer
    /// ways of building relations.
    pub building_ways_seen: usize,
    /// Building ways skipped because a node they name is missing or invalid.
    pub building_ways_missing_nodes: usize,
    /// Building ways that are not closed (first node is not the last).
    pub building_ways_not_closed: usize,
    /// Building ways with no vertex inside the window.
    pub building_ways_outside: usize,
    /// Outlines with fewer than three distinct vertices.
    pub buildings_too_few_vertices: usize,
    /// Outlines with more than [`crate::MAX_OUTLINE_VERTICES`] vertices.
    pub buildings_too_many_vertices: usize,
    /// Outlines whose vertices are all collinear or whose area is at most
    /// [`crate::MIN_OUTLINE_AREA_M2`].
    pub buildings_zero_area: usize,
    /// Outlines that cross or touch themselves.
    pub buildings_self_intersecting: usize,
    /// Buildings imported.
    pub buildings_imported: usize,

    /// Imported buildings whose height came from their `height` tag.
    pub heights_from_tag: usize,
    /// Imported buildings whose height came from `building:levels`.
    pub heights_from_levels: usize,
    /// Imported buildings given the default height.
    pub heights_default: usize,
    /// `height` tags that are not a number of metres.
    pub height_tags_unparsable: usize,
    /// `height` tags outside `(0, MAX_HEIGHT_M]` ([`crate::MAX_HEIGHT_M`]).
    pub height_tags_out_of_range: usize,
    /// `building:levels` tags that are not a number.
    pub levels_tags_unparsable: usize,
    /// `building:levels` tags whose height is outside `(0, MAX_HEIGHT_M]`.
    pub levels_tags_out_of_range: usize,
}
