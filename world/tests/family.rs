//! Scenario families (`[family]`): each episode draws its own city from its
//! seed, within the ranges, the same way every time; bad families are
//! refused at load, naming the field.

use world::scenario::{FamilyField, BUILTIN};
use world::{Scenario, World};

fn city() -> Scenario {
    Scenario::load("city-family").expect("city-family loads")
}

#[test]
fn the_shipped_family_varies_what_the_issue_asks_and_nothing_else_does() {
    let s = city();
    let f = s.family.as_ref().expect("city-family is a family");
    let range = |field| f.range(field).unwrap_or_else(|| panic!("{field:?} varies"));
    assert_eq!(range(FamilyField::SideM), [80.0, 160.0]);
    assert_eq!(range(FamilyField::LatticeSpacingM), [20.0, 35.0]);
    assert_eq!(range(FamilyField::LayoutN), [3.0, 12.0]);
    assert_eq!(range(FamilyField::DynamicFraction), [0.0, 0.5]);
    assert_eq!(range(FamilyField::TargetSpeedMax), [1.0, 2.5]);
    assert_eq!(range(FamilyField::NoiseStdM), [0.0, 1.0]);
    assert_eq!(range(FamilyField::MissProbability), [0.0, 0.2]);
    assert_eq!(s.layout.as_ref().map(|l| l.height_m.1), Some(60.0));
    assert_eq!(s.side_range_m(), [80.0, 160.0]);
    assert_eq!(s.buildings_range(), [3, 12]);
    assert_eq!(s.target_speed_range(), [0.5, 2.5]);
    // The paper's scenarios, and every other shipped one but city-fleet
    // (city-family's cities with the shipped vehicles), stay fixed.
    for (name, _) in BUILTIN
        .iter()
        .filter(|(n, _)| !["city-family", "city-fleet", "helsinki-windows"].contains(n))
    {
        let s = Scenario::load(name).unwrap();
        assert!(s.family.is_none() && s.drawn.is_empty(), "{name}");
        assert_eq!(s.side_range_m(), [s.side_m; 2], "{name}");
    }
}

#[test]
fn every_episode_flies_its_own_city_the_same_way_every_time() {
    let s = city();
    let f = s.family.clone().unwrap();
    let mut world = World::new(s.clone());
    let mut again = World::new(s.clone());
    let (mut sides, mut counts) = (Vec::new(), Vec::new());
    for seed in 0..300u64 {
        world.reset(seed);
        let e = world.scenario().clone();
        assert_eq!(e.drawn, f.draw(seed), "seed {seed}");
        for &(field, v) in &e.drawn {
            let [lo, hi] = f.range(field).unwrap();
            assert!(
                v >= lo && v <= hi,
                "seed {seed}: {field:?} = {v} not in [{lo}, {hi}]"
            );
            if field.is_integer() {
                assert_eq!(v.fract(), 0.0, "seed {seed}: {field:?} = {v}");
            }
        }
        let drawn = |field| e.drawn.iter().find(|(f, _)| *f == field).unwrap().1;
        assert_eq!(e.side_m, drawn(FamilyField::SideM));
        assert_eq!(e.target.speed_max, drawn(FamilyField::TargetSpeedMax));
        assert_eq!(
            e.sensor.miss_probability,
            drawn(FamilyField::MissProbability)
        );
        // Every building the draw asks for is placed, inside this arena.
        let n = drawn(FamilyField::LayoutN) as usize;
        assert_eq!(world.layout().len(), n, "seed {seed}");
        let p = world.uav_position();
        assert!((0.0..=e.side_m).contains(&p.x) && (0.0..=e.side_m).contains(&p.y));
        // The vehicle never varies.
        assert_eq!(e.uav, s.uav);
        assert_eq!(e.fov, s.fov);
        // Bit for bit again, in another world that flew other episodes first.
        again.reset(seed.wrapping_mul(7919));
        again.reset(seed);
        assert_eq!(again.scenario(), world.scenario(), "seed {seed}");
        assert_eq!(again.layout(), world.layout(), "seed {seed}");
        for _ in 0..50 {
            let a = world.step(world::Action::North);
            assert_eq!(again.step(world::Action::North), a, "seed {seed}");
        }
        sides.push(e.side_m);
        counts.push(n);
    }
    // The draws cover the ranges, not one corner.
    let lo = sides.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = sides.iter().cloned().fold(0.0, f64::max);
    assert!(lo < 90.0 && hi > 150.0, "sides drawn in [{lo}, {hi}]");
    assert!(counts.contains(&3) && counts.contains(&12), "{counts:?}");
}

/// city-family's text with `edit` applied.
fn edited(edit: impl Fn(&str) -> String) -> Result<Scenario, String> {
    let text = BUILTIN.iter().find(|(n, _)| *n == "city-family").unwrap().1;
    Scenario::from_toml(&edit(text), "edited.toml").map_err(|e| e.to_string())
}

#[test]
fn the_draw_order_is_fixed_whatever_the_file_order() {
    let moved = edited(|t| {
        let (head, family) = t.split_at(t.find("[family.arena]").unwrap());
        let (arena, rest) = family.split_at(family.find("[family.roads]").unwrap());
        format!("{head}{rest}\n{arena}")
    })
    .unwrap();
    let f = moved.family.unwrap();
    let g = city().family.unwrap();
    for seed in [0, 1, 99, u64::MAX] {
        assert_eq!(f.draw(seed), g.draw(seed));
    }
}

/// The field an error must name, the edit of city-family's text, and what
/// the error must say.
type Case = (&'static str, fn(&str) -> String, &'static str);

#[test]
fn bad_families_are_refused_naming_the_field() {
    let cases: [Case; 8] = [
        (
            "family.uav.step_m",
            |t| format!("{t}\n[family.uav]\nstep_m = [1.0, 3.0]\n"),
            "a family cannot vary `uav.step_m`",
        ),
        (
            "family.arena.side_m",
            |t| t.replace("side_m = [80.0, 160.0]", "side_m = [160.0, 80.0]"),
            "low <= high",
        ),
        (
            "family.arena.side_m",
            |t| t.replace("side_m = [80.0, 160.0]", "side_m = [80.0, 160.0, 200.0]"),
            "exactly 2 elements",
        ),
        (
            "family.layout.n",
            |t| t.replace("n = [3, 12]", "n = [3.5, 12]"),
            "whole numbers",
        ),
        (
            "target.speed_max",
            // 30 m blocks with a target up to 30 m a tick: the corner with
            // the shortest road is invalid.
            |t| t.replace("speed_max = [1.0, 2.5]", "speed_max = [1.0, 30.0]"),
            "corner",
        ),
        (
            "family.arena.side_m",
            |t| t.replace("[arena]\n", "[arena]\nside_m = 200.0\n"),
            "leaves out `arena.side_m = 200`",
        ),
        (
            "family.roads.lattice_spacing_m",
            |t| {
                t.replace(
                    "[roads]\n",
                    "[roads]\nnodes = [[0.0, 0.0], [50.0, 0.0]]\nedges = [[0, 1]]\n",
                )
            },
            "lattice roads",
        ),
        (
            "layout.n",
            // 12 buildings of up to 9 m in an 80 m arena are fine; 60 of
            // them of at least 8 m are not, at the small corner.
            |t| {
                t.replace("n = [3, 12]", "n = [3, 60]")
                    .replace("radius_m = [3.0, 9.0]", "radius_m = [8.0, 9.0]")
            },
            "",
        ),
    ];
    for (field, edit, says) in cases {
        let e = edited(edit).expect_err(field);
        assert!(e.contains(&format!("`{field}`")), "{field}: {e}");
        assert!(e.contains(says), "{field}: {e}");
    }
}

#[test]
fn the_lookahead_plans_on_each_episodes_own_roads() {
    use world::eval::run_episode;
    use world::policy::Lookahead;
    let s = city();
    let family = s.family.clone().unwrap();
    let mut planner = Lookahead::for_scenario(&s, 3);
    let mut world = World::new(s.clone());
    for seed in [3u64, 14, 15, 92] {
        let flown = run_episode(&mut world, &mut planner, seed, None);
        // The same episode flown by a planner built for that one city.
        let c = family.episode(seed);
        let speed = 0.5 * (c.target.speed_min + c.target.speed_max);
        let mut own = Lookahead::new(c.roads.clone(), c.reward.clone(), speed, 3);
        let mut fixed = World::new(s.clone());
        assert_eq!(
            run_episode(&mut fixed, &mut own, seed, None),
            flown,
            "seed {seed}"
        );
    }
}

#[test]
fn a_fleet_flies_each_vehicle_as_its_own_scenario_does_in_city_familys_cities() {
    let s = Scenario::load("city-fleet").expect("city-fleet loads");
    let f = s.family.clone().unwrap();
    let names = ["paper", "urban-hard", "authors-sim"];
    assert_eq!(f.vehicle_names(), names);
    // Each vehicle is the shipped scenario's: its moves, levels, start and
    // camera (the paper's is paper-n5's).
    let own = |name: &str| match name {
        "paper" => Scenario::load("paper-n5").unwrap(),
        other => Scenario::load(other).unwrap(),
    };
    let same_vehicle = |a: &Scenario, b: &Scenario| {
        (a.uav.step_m, a.uav.h_min_m, a.uav.h_max_m, a.uav.n_levels)
            == (b.uav.step_m, b.uav.h_min_m, b.uav.h_max_m, b.uav.n_levels)
            && a.uav.hold_enabled == b.uav.hold_enabled
            && a.start_level == b.start_level
            && a.fov == b.fov
    };
    let each = s.vehicle_scenarios();
    assert_eq!(each.len(), 3);
    for (v, name) in each.iter().zip(names) {
        assert_eq!(v.vehicle.as_deref(), Some(name));
        assert!(same_vehicle(v, &own(name)), "{name}");
    }
    // A plain scenario and a family without vehicles fly their one.
    assert_eq!(city().vehicle_scenarios().len(), 1);
    assert_eq!(
        Scenario::load("urban-hard")
            .unwrap()
            .vehicle_scenarios()
            .len(),
        1
    );

    // The cities are city-family's, draw for draw: the vehicle is drawn
    // after the ranges, so a family without vehicles draws as it did.
    let cities = city().family.unwrap();
    let mut world = World::new(s.clone());
    let mut flown = [0usize; 3];
    for seed in 0..90u64 {
        assert_eq!(f.draw(seed), cities.draw(seed), "seed {seed}");
        assert_eq!(cities.draw_vehicle(seed), None);
        let i = f.draw_vehicle(seed).unwrap();
        flown[i] += 1;
        world.reset(seed);
        let e = world.scenario();
        assert_eq!(e.vehicle.as_deref(), Some(names[i]), "seed {seed}");
        assert!(same_vehicle(e, &own(names[i])), "seed {seed}");
        // What the policies see is that vehicle's.
        let sensed = world.sense();
        assert_eq!(sensed.uav_spec.n_levels, own(names[i]).uav.n_levels);
        let z = world.uav_position().z;
        assert_eq!(z, own(names[i]).uav.altitude_m(own(names[i]).start_level));
    }
    assert!(flown.iter().all(|&n| n >= 15), "vehicles flown {flown:?}");
}

/// city-fleet's text with `edit` applied.
fn fleet_edited(edit: impl Fn(&str) -> String) -> Result<Scenario, String> {
    let text = BUILTIN.iter().find(|(n, _)| *n == "city-fleet").unwrap().1;
    Scenario::from_toml(&edit(text), "edited.toml").map_err(|e| e.to_string())
}

/// As [`Case`], with an edit that may capture.
type FleetCase = (&'static str, Box<dyn Fn(&str) -> String>, &'static str);

#[test]
fn bad_fleets_are_refused_naming_the_field() {
    let one = "[[family.vehicles]]\nname = \"x{}\"\nstep_m = 2.0\nh_min_m = 5.0\nh_max_m = 40.0\n\
               n_levels = 8\nstart_level = 3\nhold_action = false\nfov_half_angle_deg = 30.0\n\
               footprint = \"square\"\n";
    let cases: [FleetCase; 8] = [
        (
            "uav",
            Box::new(|t| {
                t.replace(
                    "[sensor]\n",
                    "[uav]\nstep_m = 2.0\nh_min_m = 5.0\nh_max_m = 40.0\nn_levels = 8\n\
                     start_level = 3\nhold_action = false\n\n[sensor]\n",
                )
            }),
            "leave `[uav]` out",
        ),
        (
            "sensor.footprint",
            Box::new(|t| t.replace("[sensor]\n", "[sensor]\nfootprint = \"disk\"\n")),
            "leave it out of `[sensor]`",
        ),
        (
            "family.vehicles[1].hold_action",
            Box::new(|t| {
                let (head, tail) = t.split_at(t.find("name = \"urban-hard\"").unwrap());
                format!(
                    "{head}{}",
                    tail.replacen("hold_action = false", "hold_action = true", 1)
                )
            }),
            "same moves",
        ),
        (
            "family.vehicles[2].name",
            Box::new(|t| t.replace("name = \"authors-sim\"", "name = \"paper\"")),
            "names two vehicles",
        ),
        (
            // A name is printed in tables: a terminal escape in it is refused.
            "family.vehicles[2].name",
            Box::new(|t| t.replace("name = \"authors-sim\"", "name = \"authors\\u001b[2J\"")),
            "control character",
        ),
        (
            "family.vehicles",
            Box::new(move |t| {
                format!(
                    "{t}\n{}\n{}",
                    one.replace("{}", "1"),
                    one.replace("{}", "2")
                )
            }),
            "lists 5 vehicles",
        ),
        (
            "family.vehicles[0]",
            Box::new(|t| t.replacen("footprint = \"square\"", "footprint = \"round\"", 1)),
            "",
        ),
        (
            // authors-sim's vehicle starting above its top level: checked
            // on every corner, and the error says which vehicle.
            "uav.start_level",
            Box::new(|t| {
                let (head, tail) = t.split_at(t.find("name = \"authors-sim\"").unwrap());
                format!(
                    "{head}{}",
                    tail.replace("start_level = 0", "start_level = 11")
                )
            }),
            "vehicle \"authors-sim\"",
        ),
    ];
    for (field, edit, says) in cases {
        let e = fleet_edited(edit).expect_err(field);
        assert!(e.contains(&format!("`{field}`")), "{field}: {e}");
        assert!(e.contains(says), "{field}: {e}");
    }
}

#[test]
fn the_fast_fleet_recipe_is_city_fleet_but_for_the_targets_top_speed() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../policies/recipes/city-fleet-fast.toml"
    );
    let fast = Scenario::load(path).expect("the recipe's scenario loads");
    let f = fast.family.as_ref().expect("a family");
    assert_eq!(f.range(FamilyField::TargetSpeedMax), Some([1.0, 4.0]));
    assert_eq!(f.vehicle_names(), ["paper", "urban-hard", "authors-sim"]);
    // Field for field, the file is city-fleet's but for its name and that
    // range: a change to city-fleet must be made here too.
    let table = |text: &str| {
        let mut t: toml::Table = toml::from_str(text).unwrap();
        t.remove("name");
        let target = t["family"]["target"].as_table_mut().unwrap();
        assert!(target.remove("speed_max").is_some());
        t
    };
    let fleet = BUILTIN.iter().find(|(n, _)| *n == "city-fleet").unwrap().1;
    assert_eq!(table(&std::fs::read_to_string(path).unwrap()), table(fleet));
}
