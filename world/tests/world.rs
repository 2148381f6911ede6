//! Integration tests of the world model: determinism, scenarios, episodes.

use world::eval::{run_episode, TraceStep};
use world::policy::{Greedy, Lookahead, Oracle, Policy, RandomPolicy};
use world::reward::RewardBranch;
use world::scenario::{ScenarioError, BUILTIN};
use world::{Action, Scenario, World};

fn trace(scenario: &str, policy: &mut dyn Policy, seed: u64) -> Vec<TraceStep> {
    let mut w = World::new(Scenario::load(scenario).unwrap());
    let mut t = Vec::new();
    run_episode(&mut w, policy, seed, Some(&mut t));
    t
}

#[test]
fn every_shipped_scenario_loads_and_runs() {
    for (name, _) in BUILTIN {
        let s = Scenario::load(name).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(&s.name, name);
        let t = trace(name, &mut RandomPolicy::new(1), 3);
        assert!(!t.is_empty() && t.len() <= s.t_max as usize);
    }
}

#[test]
fn same_seed_same_episode_bit_for_bit() {
    for name in ["paper-n7", "random-n5", "urban-hard"] {
        let a = trace(name, &mut RandomPolicy::new(5), 11);
        let b = trace(name, &mut RandomPolicy::new(5), 11);
        assert_eq!(a, b, "{name}");
        let c = trace(name, &mut RandomPolicy::new(5), 12);
        assert_ne!(a, c, "{name}: different seeds give different episodes");
    }
}

#[test]
fn episodes_are_the_same_on_other_threads() {
    let here = trace("urban-hard", &mut Greedy::new(), 99);
    let there = std::thread::spawn(|| trace("urban-hard", &mut Greedy::new(), 99))
        .join()
        .unwrap();
    assert_eq!(here, there);
}

#[test]
fn world_is_independent_of_the_policys_randomness() {
    // The target's path depends only on the episode seed, not on the moves.
    let a = trace("paper-n3", &mut RandomPolicy::new(1), 4);
    let b = trace("paper-n3", &mut RandomPolicy::new(2), 4);
    let n = a.len().min(b.len());
    assert!(n > 10);
    for k in 0..n {
        assert_eq!(a[k].target, b[k].target);
    }
    assert_ne!(
        a.iter().map(|s| s.uav).collect::<Vec<_>>(),
        b.iter().map(|s| s.uav).collect::<Vec<_>>()
    );
}

#[test]
fn no_flight_sees_a_target_under_a_roof() {
    // authors-sim's roads run under five of its six buildings. The steps
    // with the target inside a footprint depend on the episode alone, every
    // one of them is lost to every policy, and so they bound even the
    // oracle's visible steps.
    let scenario = Scenario::load("authors-sim").unwrap();
    let mut world = World::new(scenario.clone());
    let mut oracle = Oracle::new(scenario.clone());
    let (mut hidden_total, mut greedy_occluded) = (0, 0);
    for seed in 0..3 {
        let policies: [&mut dyn Policy; 3] = [
            &mut RandomPolicy::new(seed),
            &mut Greedy::new(),
            &mut oracle,
        ];
        let runs: Vec<_> = policies
            .into_iter()
            .map(|p| run_episode(&mut world, p, seed, None))
            .collect();
        let oracle_hidden = runs[2].hidden_steps;
        assert_eq!(runs[2].steps, scenario.t_max, "the oracle never crashes");
        for m in &runs {
            // A crash ends the episode early, and with it the count.
            let full = m.steps == scenario.t_max;
            assert!(
                m.hidden_steps == oracle_hidden || (!full && m.hidden_steps <= oracle_hidden),
                "seed {seed}: {m:?}"
            );
            assert!(
                m.hidden_steps <= m.occluded_steps + m.collision_steps,
                "seed {seed}: {m:?}"
            );
            assert!(m.visible_steps + m.hidden_steps <= m.steps, "seed {seed}");
        }
        hidden_total += oracle_hidden;
        greedy_occluded += runs[1].occluded_steps;
    }
    assert!(hidden_total > 0, "the target drives under a roof");
    // A building between the UAV and a target in the open occludes it too:
    // greedy, flying low, loses more than the hidden steps (it avoids
    // buildings, so its episodes run to the end).
    assert!(
        greedy_occluded > hidden_total,
        "{greedy_occluded} {hidden_total}"
    );
}

#[test]
fn random_layouts_change_every_episode() {
    let mut w = World::new(Scenario::load("random-n5").unwrap());
    w.reset(1);
    let first = w.layout().to_vec();
    w.reset(2);
    assert_ne!(first, w.layout());
    w.reset(1);
    assert_eq!(first, w.layout());
    assert_eq!(first.len(), 5);
}

#[test]
fn detection_only_when_visible() {
    let mut w = World::new(Scenario::load("paper-n7").unwrap());
    let mut p = RandomPolicy::new(3);
    for seed in 0..20 {
        w.reset(seed);
        p.reset(seed);
        while !w.done() {
            let a = p.act(&w.sense());
            let out = w.step(a);
            let s = w.sense();
            assert_eq!(
                s.target_from_uav.is_some(),
                out.visible,
                "no noise or misses in paper-n7"
            );
            if let Some(rel) = s.target_from_uav {
                // Noise-free: the detection is the truth.
                assert!((w.uav_position() + rel - w.target_position()).norm() < 1e-9);
            }
        }
    }
}

#[test]
fn collision_ends_the_episode_or_continues_as_configured() {
    // Fly straight into the 45 m tower at (50, 50) from the junction at (50, 25).
    let text = Scenario::load("paper-n3").unwrap();
    let src = world::scenario::BUILTIN
        .iter()
        .find(|(n, _)| *n == "paper-n3")
        .unwrap()
        .1;
    let pinned = src.replace(
        "stop_probability = 0.05",
        "stop_probability = 0.05\nstart_node = 7",
    );
    for (mode, ends) in [("end", true), ("continue", false)] {
        let s = Scenario::from_toml(
            &pinned.replace(
                "on_collision = \"end\"",
                &format!("on_collision = \"{mode}\""),
            ),
            "t",
        )
        .unwrap();
        assert_eq!(s.obstacles, text.obstacles);
        let mut w = World::new(s);
        w.reset(0);
        assert_eq!(w.uav_position().xy(), nalgebra::Vector2::new(50.0, 25.0));
        let mut collided_at = None;
        for k in 0..20 {
            let out = w.step(Action::North);
            if out.branch == RewardBranch::Collision {
                assert_eq!(out.reward, -1500.0);
                collided_at = Some(k);
                assert_eq!(out.done, ends, "{mode}");
                break;
            }
        }
        // (50, 25) + 2 m per step reaches the 5 m radius at y = 45 after 10 steps.
        assert_eq!(collided_at, Some(9), "{mode}");
    }
}

#[test]
fn greedy_and_lookahead_beat_random_and_avoid_buildings() {
    let s = Scenario::load("paper-n5").unwrap();
    let mut w = World::new(s.clone());
    let mut score = |p: &mut dyn Policy| {
        let eps: Vec<_> = (0..6)
            .map(|k| run_episode(&mut w, p, 100 + k, None))
            .collect();
        let vis: u32 = eps.iter().map(|e| e.visible_steps).sum();
        let crashes = eps.iter().filter(|e| e.collision_steps > 0).count();
        (vis, crashes)
    };
    let (random, _) = score(&mut RandomPolicy::new(0));
    let (greedy, g_crash) = score(&mut Greedy::new());
    let mut la = Lookahead::new(s.roads.clone(), s.reward.clone(), 1.0, 3);
    let (lookahead, l_crash) = score(&mut la);
    assert!(greedy > 2 * random, "greedy {greedy} vs random {random}");
    assert!(
        lookahead > 2 * random,
        "lookahead {lookahead} vs random {random}"
    );
    assert_eq!((g_crash, l_crash), (0, 0));
}

fn refuse(text: &str) -> ScenarioError {
    Scenario::from_toml(text, "bad.toml").expect_err("the scenario should be refused")
}

fn paper() -> String {
    BUILTIN
        .iter()
        .find(|(n, _)| *n == "paper-n3")
        .unwrap()
        .1
        .to_string()
}

#[test]
fn bad_scenarios_name_the_file_field_and_reason() {
    let check = |text: String, field: &str, reason_has: &str| {
        let e = refuse(&text);
        assert_eq!(e.file, "bad.toml");
        let shown = e.to_string();
        assert!(shown.contains(field), "`{shown}` should name `{field}`");
        assert!(
            shown.contains(reason_has),
            "`{shown}` should say `{reason_has}`"
        );
    };
    check(
        paper().replace("side_m = 100.0", "side_m = 100.0\nwidth = 3"),
        "width",
        "unknown field",
    );
    check(
        paper().replace("t_max = 500\n", ""),
        "t_max",
        "missing field",
    );
    check(
        paper().replace("n_levels = 8", "n_levels = 1"),
        "uav.n_levels",
        "out of range",
    );
    // A name is printed in tables: a terminal escape in it is refused.
    check(
        paper().replace("name = \"paper-n3\"", "name = \"paper\\u001b[2J\""),
        "name",
        "control character",
    );
    check(
        paper().replace("collision = -1500.0", "collision = 10.0"),
        "reward.collision",
        "out of range",
    );
    check(
        paper().replace("center = [80.0, 25.0]", "center = [180.0, 25.0]"),
        "obstacles[2].center",
        "outside the arena",
    );
    check(
        paper().replace("footprint = \"square\"", "footprint = \"hexagon\""),
        "footprint",
        "unknown variant",
    );
    check(
        paper().replace("fov_half_angle_deg = 30.0", "fov_half_angle_deg = \"wide\""),
        "fov_half_angle_deg",
        "invalid type",
    );
    check(
        paper().replace(
            "lattice_spacing_m = 25.0",
            "nodes = [[0.0, 0.0], [10.0, 0.0], [50.0, 50.0], [60.0, 50.0]]\nedges = [[0, 1], [2, 3]]",
        ),
        "roads",
        "not connected",
    );
    check(
        paper().replace("speed_max = 1.5", "speed_max = 30.0"),
        "target.speed_max",
        "shortest road",
    );
    let camera = |table: &str| paper() + "\n[camera]\n" + table + "\n";
    check(camera("pixels = 4"), "camera.pixels", "out of range");
    check(camera("pixels = 100000"), "camera.pixels", "out of range");
    check(camera("traffic = 33"), "camera.traffic", "out of range");
    check(camera("traffic = -1"), "traffic", "invalid value");
    check(camera("lens = 3"), "lens", "unknown field");
    check("this is = not toml [".to_string(), "", "TOML");
    // Values that used to panic or allocate without bound stop validation
    // at the first error.
    for side in ["inf", "nan", "1e30", "1e6"] {
        check(
            paper().replace("side_m = 100.0", &format!("side_m = {side}")),
            "arena.side_m",
            "out of range",
        );
    }
    check(
        paper()
            .replace("side_m = 100.0", "side_m = 10000.0")
            .replace("lattice_spacing_m = 25.0", "lattice_spacing_m = 1.0"),
        "roads.lattice_spacing_m",
        "more than the 10000",
    );
}

fn random_n5() -> String {
    BUILTIN
        .iter()
        .find(|(n, _)| *n == "random-n5")
        .unwrap()
        .1
        .to_string()
}

#[test]
fn hostile_scenarios_are_refused_before_anything_is_built() {
    let check = |text: String, field: &str, reason_has: &str| {
        let shown = refuse(&text).to_string();
        assert!(shown.contains(field), "`{shown}` should name `{field}`");
        assert!(
            shown.contains(reason_has),
            "`{shown}` should say `{reason_has}`"
        );
    };
    // Arrays of the wrong length, which serde's [T; 2] would cut silently.
    check(
        paper().replace("hold_ticks = [3, 8]", "hold_ticks = [3, 8, 9]"),
        "hold_ticks",
        "exactly 2 elements",
    );
    check(
        paper().replace("hold_ticks = [3, 8]", "hold_ticks = [3]"),
        "hold_ticks",
        "exactly 2 elements",
    );
    check(
        paper().replace("center = [80.0, 25.0]", "center = [80.0, 25.0, 7.0]"),
        "center",
        "exactly 2 elements",
    );
    check(
        random_n5().replace("radius_m = [2.5, 10.0]", "radius_m = [2.5, 5.0, 10.0]"),
        "radius_m",
        "exactly 2 elements",
    );
    // Caps on what sizes memory or time.
    let many: String = (0..=world::scenario::MAX_BUILDINGS)
        .map(|i| {
            format!(
                "\n[[obstacles]]\ncenter = [{}.5, 99.0]\nradius_m = 0.2\nheight_m = 3.0\n",
                i
            )
        })
        .collect();
    check(
        paper() + &many,
        "obstacles",
        "more than a scenario can hold (64)",
    );
    check(
        paper().replace("t_max = 500", "t_max = 2000000"),
        "episode.t_max",
        "out of range",
    );
    check(
        paper().replace("n_levels = 8", "n_levels = 65"),
        "uav.n_levels",
        "out of range",
    );
    check(
        random_n5().replace("n = 5", "n = 65"),
        "layout.n",
        "out of range",
    );
    check(
        random_n5().replace("radius_m = [2.5, 10.0]", "radius_m = [2.5, inf]"),
        "layout.radius_m",
        "max <= 50",
    );
    check(
        random_n5().replace("height_m = [1.0, 50.0]", "height_m = [nan, 50.0]"),
        "layout.height_m",
        "0 < min",
    );
    // A layout that cannot be placed is refused, not flown as an empty arena:
    // at once where no draw could hold it (40 disks of radius 10 m need more
    // than a 102 m square holds, 30 at most)...
    check(
        random_n5()
            .replace("n = 5", "n = 40")
            .replace("radius_m = [2.5, 10.0]", "radius_m = [9.0, 10.0]"),
        "field `layout.n`",
        "at most 30 fit",
    );
    // ...and where the probes run out of their quarter of an episode's
    // attempts: 48 buildings of 2.5-10 m, which the probes used to accept
    // while 3 episodes in 3,000 placed fewer.
    check(
        random_n5().replace("n = 5", "n = 48"),
        "field `layout.n`",
        "48 buildings do not fit reliably",
    );
    check(
        paper().replace("[0.0, 0.0]", "[nan, 0.0]").replace(
            "lattice_spacing_m = 25.0",
            "nodes = [[nan, 0.0], [10.0, 0.0]]\nedges = [[0, 1]]",
        ),
        "roads",
        "outside the arena",
    );
}

#[test]
fn scenario_files_must_be_small_regular_files() {
    let dir = std::env::temp_dir().join(format!("tfdqn-world-files-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let fifo = dir.join("scenario.fifo");
    assert!(std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    // A FIFO used to hang the loader (opening it waits for a writer).
    for path in [&fifo, &dir, &std::path::PathBuf::from("/dev/zero")] {
        let e = Scenario::load(path.to_str().unwrap()).unwrap_err();
        assert!(e.to_string().contains("not a regular file"), "{e}");
    }
    let big = dir.join("big.toml");
    let padding = "#".repeat(world::scenario::MAX_SCENARIO_BYTES as usize);
    std::fs::write(&big, paper() + &padding).unwrap();
    let e = Scenario::load(big.to_str().unwrap()).unwrap_err();
    assert!(e.to_string().contains("at most"), "{e}");
    let good = dir.join("good.toml");
    std::fs::write(&good, paper()).unwrap();
    assert_eq!(
        Scenario::load(good.to_str().unwrap()).unwrap().name,
        "paper-n3"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_lattice_that_rounds_past_the_edge_ends_on_it() {
    // 243 / 5.4 = 45 exactly, but 45 * 5.4 rounds to 243.00000000000003.
    let text = paper()
        .replace("side_m = 100.0", "side_m = 243.0")
        .replace("lattice_spacing_m = 25.0", "lattice_spacing_m = 5.4");
    let s = Scenario::from_toml(&text, "edge.toml").unwrap();
    let far = s
        .roads
        .nodes()
        .iter()
        .map(|p| p.x.max(p.y))
        .fold(0.0, f64::max);
    assert_eq!(far, 243.0);
    assert_eq!(s.roads.nodes().len(), 46 * 46);
}

#[test]
fn missing_file_is_a_clear_error() {
    let e = Scenario::load("/nonexistent/x.toml").unwrap_err();
    assert!(e.to_string().contains("no such file"), "{e}");
    assert!(
        e.to_string().contains("paper-n3"),
        "lists the shipped names: {e}"
    );
}
