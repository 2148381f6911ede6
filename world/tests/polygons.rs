//! Buildings over polygons in whole episodes: collision, occlusion, a
//! target under a roof, the baselines and the oracle, and the checks a
//! `[[polygons]]` list passes.

use world::eval::run_episode;
use world::policy::{Greedy, Lookahead, Oracle, Policy, RandomPolicy};
use world::reward::RewardBranch;
use world::scenario::{ScenarioError, BUILTIN};
use world::{Action, Scenario, World};

/// paper-n3's settings on a 100 m lattice with polygons instead of its
/// cylinders: an L over the junction at (50, 50), whose west wing covers
/// the road from (25, 50) to (50, 50), and a low slab beside the road at
/// y = 25.
fn city(polygons: &str) -> String {
    let paper = BUILTIN.iter().find(|(n, _)| *n == "paper-n3").unwrap().1;
    let cut = paper.find("[[obstacles]]").unwrap_or(paper.len());
    let mut text = paper[..cut].replace(
        "stop_probability = 0.05",
        "stop_probability = 0.05\nstart_node = 7",
    );
    text.push_str(polygons);
    text
}

const ELL: &str = r#"
[[polygons]]
outline = [[40.0, 45.0], [60.0, 45.0], [60.0, 48.0], [46.0, 48.0], [46.0, 60.0], [40.0, 60.0]]
height_m = 45.0

[[polygons]]
outline = [[60.0, 28.0], [90.0, 28.0], [90.0, 35.0], [60.0, 35.0]]
height_m = 12.0
"#;

#[test]
fn flying_into_a_polygon_is_a_collision() {
    // From the junction at (50, 25) north: the L's south wall is at y = 45,
    // reached after 10 moves of 2 m.
    let mut w = World::new(Scenario::from_toml(&city(ELL), "t").unwrap());
    w.reset(0);
    assert_eq!(w.uav_position().xy(), nalgebra::Vector2::new(50.0, 25.0));
    let mut collided_at = None;
    for k in 0..20 {
        let out = w.step(Action::North);
        if out.branch == RewardBranch::Collision {
            collided_at = Some(k);
            assert!(out.done);
            break;
        }
    }
    assert_eq!(collided_at, Some(9));
}

#[test]
fn polygons_hide_and_occlude_the_target_for_every_policy() {
    let s = Scenario::from_toml(&city(ELL).replace("start_node = 7", ""), "t").unwrap();
    assert_eq!(s.prisms.len(), 2);
    let mut world = World::new(s.clone());
    let mut oracle = Oracle::new(s.clone());
    let mut lookahead = Lookahead::new(s.roads.clone(), s.reward.clone(), 1.0, 3);
    let (mut hidden, mut occluded) = (0, 0);
    for seed in 0..4 {
        let policies: [&mut dyn Policy; 4] = [
            &mut RandomPolicy::new(seed),
            &mut Greedy::new(),
            &mut lookahead,
            &mut oracle,
        ];
        let runs: Vec<_> = policies
            .into_iter()
            .map(|p| run_episode(&mut world, p, seed, None))
            .collect();
        let oracle_run = &runs[3];
        assert_eq!(oracle_run.steps, s.t_max, "the oracle never crashes");
        for (name, m) in ["greedy", "lookahead"].iter().zip(&runs[1..3]) {
            assert_eq!(m.collision_steps, 0, "{name} avoids polygons, seed {seed}");
            assert!(
                m.visible_steps <= oracle_run.visible_steps,
                "{name} above the oracle, seed {seed}: {m:?}"
            );
        }
        for m in &runs {
            assert!(m.hidden_steps <= m.occluded_steps + m.collision_steps);
        }
        hidden += oracle_run.hidden_steps;
        occluded += runs[1].occluded_steps;
    }
    assert!(hidden > 0, "the target drives under the L");
    assert!(occluded > hidden, "{occluded} occluded, {hidden} hidden");
}

#[test]
fn the_sensed_map_holds_the_polygons() {
    let mut w = World::new(Scenario::from_toml(&city(ELL), "t").unwrap());
    w.reset(3);
    let s = w.sense();
    assert!(s.obstacles.is_empty());
    assert_eq!(s.prisms.len(), 2);
    assert_eq!(s.prisms.as_slice()[1].height_m(), 12.0);
}

fn refuse(text: &str) -> ScenarioError {
    Scenario::from_toml(text, "bad.toml").expect_err("the scenario should be refused")
}

#[test]
fn bad_polygons_name_the_building_and_the_reason() {
    let check = |polygons: &str, field: &str, reason_has: &str| {
        let shown = refuse(&city(polygons)).to_string();
        assert!(shown.contains(field), "`{shown}` should name `{field}`");
        assert!(
            shown.contains(reason_has),
            "`{shown}` should say `{reason_has}`"
        );
    };
    let one = |outline: &str, height: &str| {
        format!("\n[[polygons]]\noutline = {outline}\nheight_m = {height}\n")
    };
    check(
        &one(
            "[[0.0, 0.0], [10.0, 10.0], [10.0, 0.0], [0.0, 10.0]]",
            "5.0",
        ),
        "polygons[0].outline",
        "crosses itself",
    );
    check(
        &one("[[0.0, 0.0], [10.0, 10.0], [20.0, 20.0]]", "5.0"),
        "polygons[0].outline",
        "no area",
    );
    check(
        &one("[[0.0, 0.0], [10.0, 0.0]]", "5.0"),
        "polygons[0].outline",
        "3 distinct",
    );
    check(
        &one("[[0.0, 0.0], [10.0, 0.0], [5.0, 5.0]]", "-1.0"),
        "polygons[0].height_m",
        "out of range",
    );
    check(
        &one("[[0.0, 0.0], [1000.0, 0.0], [5.0, 5.0]]", "5.0"),
        "polygons[0].outline",
        "farther than one side",
    );
    check(
        &one("[[0.0, 0.0], [10.0, 0.0, 3.0], [5.0, 5.0]]", "5.0"),
        "outline = ",
        "exactly 2",
    );
    // A polygon over every junction at the start height leaves nowhere to start.
    check(
        &one(
            "[[-5.0, -5.0], [105.0, -5.0], [105.0, 105.0], [-5.0, 105.0]]",
            "50.0",
        ),
        "target.start_node",
        "clear of buildings",
    );
    let layout = city(&one("[[0.0, 0.0], [10.0, 0.0], [5.0, 5.0]]", "5.0")).replace(
        "[episode]",
        "[layout]\nn = 2\nradius_m = [2.5, 5.0]\nheight_m = [1.0, 30.0]\nkeep_out_m = 10.0\n\
         min_gap_m = 1.0\ndynamic_fraction = 0.0\ndynamic_speed = 0.0\ndynamic_track_m = 0.0\n\n[episode]",
    );
    let shown = refuse(&layout).to_string();
    assert!(
        shown.contains("polygons") && shown.contains("layout"),
        "{shown}"
    );
}

#[test]
fn city_windows_differ_by_episode_and_repeat_by_seed() {
    let s = Scenario::load("helsinki-windows").unwrap();
    let windows = s.windows.clone().expect("a [city] scenario");
    assert_eq!(s.side_range_m(), [300.0, 450.0]);
    let mut sides = Vec::new();
    for seed in 0..6 {
        let e = windows.episode(seed);
        assert!(
            (300.0..450.0).contains(&e.side_m),
            "seed {seed}: {}",
            e.side_m
        );
        assert!(e.roads.edges().len() >= world::scenario::MIN_WINDOW_ROADS);
        for p in e.roads.nodes() {
            assert!(p.x >= 0.0 && p.y >= 0.0 && p.x <= e.side_m && p.y <= e.side_m);
        }
        let again = windows.episode(seed);
        assert_eq!(
            (&e.roads, &e.prisms),
            (&again.roads, &again.prisms),
            "seed {seed}"
        );
        sides.push(e.side_m);
    }
    sides.dedup();
    assert_eq!(sides.len(), 6, "every episode its own window");
    // A world flies each episode's window; the same seed, the same episode.
    let mut world = World::new(s.clone());
    let a = run_episode(&mut world, &mut Greedy::new(), 4, None);
    assert_eq!(world.scenario().side_m, windows.episode(4).side_m);
    let b = run_episode(&mut world, &mut Greedy::new(), 4, None);
    assert_eq!(a, b);
    assert_eq!(a.collision_steps, 0);
}

#[test]
fn bad_city_tables_name_the_field_and_reason() {
    let good = BUILTIN
        .iter()
        .find(|(n, _)| *n == "helsinki-windows")
        .unwrap()
        .1;
    let check = |from: &str, to: &str, field: &str, reason_has: &str| {
        assert!(good.contains(from), "{from}");
        let shown = refuse(&good.replace(from, to)).to_string();
        assert!(shown.contains(field), "`{shown}` should name `{field}`");
        assert!(
            shown.contains(reason_has),
            "`{shown}` should say `{reason_has}`"
        );
    };
    check(
        "window_m = [300.0, 450.0]",
        "window_m = [300.0, 5000.0]",
        "city.window_m",
        "region",
    );
    check(
        "window_m = [300.0, 450.0]",
        "window_m = [450.0, 300.0]",
        "city.window_m",
        "min <= max",
    );
    check(
        "window_m = [300.0, 450.0]",
        "window_m = 300.0",
        "city.window_m",
        "[min, max]",
    );
    check(
        "bbox = \"60.1641551,",
        "bbox = \"61.1641551,",
        "city.bbox",
        "south",
    );
    check(
        "osm = \"builtin:helsinki\"",
        "osm = \"no-such.osm.pbf\"",
        "city.osm",
        "no-such.osm.pbf",
    );
    check(
        "osm = \"builtin:helsinki\"",
        "osm = 3",
        "city.osm",
        "string",
    );
    check(
        "min_road_m = 4.0",
        "min_road_m = 4.0\nzoom = 3",
        "city.zoom",
        "unknown key",
    );
    check(
        "min_road_m = 4.0",
        "min_road_m = -1.0",
        "city",
        "minimum road length",
    );
    check(
        "[arena]",
        "[roads]\nlattice_spacing_m = 25.0\n\n[arena]",
        "roads",
        "from the map",
    );
    // A target faster than the shortest road a window can have.
    check(
        "speed_max = 2.5",
        "speed_max = 6.0",
        "target.speed_max",
        "shortest road",
    );
}
