//! CleanRL-style smoke runs: each CLI command end to end with a tiny budget.

mod common;

use std::path::Path;

use common::{check_err, repo_path, scratch_dir, tfdqn_ok};

#[test]
fn scenarios_lists_every_shipped_scenario() {
    let out = tfdqn_ok(&["scenarios"]);
    for name in [
        "paper-n3",
        "paper-n5",
        "paper-n7",
        "authors-sim",
        "random-n5",
        "urban-hard",
        "city-family",
        "city-fleet",
    ] {
        assert!(
            out.lines().any(|l| l.starts_with(name)),
            "{name} missing from:\n{out}"
        );
    }
}

#[test]
fn eval_json_has_the_promised_fields_and_repeats_exactly() {
    let args = [
        "eval",
        "--scenario",
        "paper-n3",
        "--policy",
        "greedy",
        "--episodes",
        "3",
        "--seed",
        "7",
        "--json",
        "-",
        "--quiet",
    ];
    let a = tfdqn_ok(&args);
    let b = tfdqn_ok(&args);
    assert_eq!(a, b, "same command, same figures");
    let v: serde_json::Value = serde_json::from_str(&a).unwrap();
    for key in [
        "scenario",
        "policy",
        "episodes",
        "seed",
        "t_max",
        "avg_distance",
        "avg_visible_steps",
        "avg_reward",
        "collision_episodes",
        "avg_occluded_steps",
        "avg_hidden_steps",
        "avg_longest_loss",
    ] {
        assert!(v.get(key).is_some(), "missing {key} in {v}");
    }
    assert_eq!(v["scenario"], "paper-n3");
    assert_eq!(v["episodes"], 3);
    assert_eq!(v["t_max"], 500);
    let visible = v["avg_visible_steps"].as_f64().unwrap();
    assert!(
        visible > 50.0 && visible <= 500.0,
        "greedy sees the target: {visible}"
    );
    // Both objectives: the reward per tick is the reward over t_max (no
    // crash here), the 3D distance at least the horizontal one, and the
    // altitude quarters share out every step.
    let per_tick = v["avg_reward_per_tick"].as_f64().unwrap();
    let reward = v["avg_reward"].as_f64().unwrap();
    assert!(
        (per_tick * 500.0 - reward).abs() < 1e-6 * reward.abs(),
        "{per_tick} {reward}"
    );
    assert!(v["avg_distance_3d"].as_f64().unwrap() > v["avg_distance"].as_f64().unwrap());
    let quarters: f64 = v["altitude_quarters"]
        .as_array()
        .unwrap()
        .iter()
        .map(|q| q.as_f64().unwrap())
        .sum();
    assert!((quarters - 1.0).abs() < 1e-9, "{quarters}");
    let altitude = v["avg_altitude"].as_f64().unwrap();
    assert!((5.0..=40.0).contains(&altitude), "{altitude}");
    // Every step without sight counts to how its loss began: the causes
    // share out the steps not visible (no crash: all 500 flown).
    let lost: f64 = ["roof", "collision", "blocked", "left_footprint"]
        .iter()
        .map(|k| v["avg_lost_steps"][k].as_f64().unwrap())
        .sum();
    assert!((lost - (500.0 - visible)).abs() < 1e-9, "{lost} {visible}");
    assert!(
        v["avg_lost_steps"]["roof"].as_f64().unwrap() > 0.0,
        "paper-n3 has roofs over roads"
    );
    assert_eq!(
        v["per_episode"]["reward_per_tick"]
            .as_array()
            .unwrap()
            .len(),
        3
    );
    let other = tfdqn_ok(&[
        "eval",
        "--scenario",
        "paper-n3",
        "--policy",
        "greedy",
        "--episodes",
        "3",
        "--seed",
        "8",
        "--json",
        "-",
        "--quiet",
    ]);
    assert_ne!(a, other, "another seed, other episodes");
}

/// A family of vehicles: the JSON says which vehicle each episode flew,
/// the one the family's draw for that episode's seed names.
#[test]
fn eval_json_names_each_episodes_vehicle_on_a_fleet() {
    let out = tfdqn_ok(&[
        "eval",
        "--scenario",
        "city-fleet",
        "--policy",
        "greedy",
        "--episodes",
        "12",
        "--seed",
        "5",
        "--quiet",
        "--json",
        "-",
    ]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let flown = v["per_episode"]["drawn"]["vehicle"].as_array().unwrap();
    let family = world::Scenario::load("city-fleet").unwrap().family.unwrap();
    let names = family.vehicle_names();
    assert_eq!(flown.len(), 12);
    for (k, name) in flown.iter().enumerate() {
        let seed = world::eval::eval_episode_seed(5, k as u64);
        let want = names[family.draw_vehicle(seed).unwrap()];
        assert_eq!(name.as_str(), Some(want), "episode {k}");
    }
    // The ranges are still there, one list per field.
    assert_eq!(
        v["per_episode"]["drawn"]["arena.side_m"]
            .as_array()
            .unwrap()
            .len(),
        12
    );
    // city-family has no vehicle list, so no such column.
    let out = tfdqn_ok(&[
        "eval",
        "--scenario",
        "city-family",
        "--policy",
        "greedy",
        "--episodes",
        "2",
        "--quiet",
        "--json",
        "-",
    ]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(v["per_episode"]["drawn"].get("vehicle").is_none());
}

#[test]
fn eval_writes_a_json_file_and_prints_the_table() {
    let dir = scratch_dir("eval_json_file");
    let path = dir.join("out.json");
    let out = tfdqn_ok(&[
        "eval",
        "--scenario",
        "paper-n5",
        "--policy",
        "random",
        "--episodes",
        "2",
        "--json",
        path.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(out.contains("visible steps"), "{out}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(v["policy"], "random");
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(leftovers.len(), 1, "no temporary files left: {leftovers:?}");
}

#[test]
fn demo_runs() {
    let out = tfdqn_ok(&["demo", "--episodes", "2", "--quiet"]);
    for policy in ["random", "greedy", "lookahead", "belief", "oracle"] {
        assert!(out.contains(policy), "{out}");
    }
    // From the repository, where the shipped blob is: it is also flown by
    // the multicopter.
    let out = std::process::Command::new(common::TFDQN)
        .args(["demo", "--episodes", "1", "--quiet"])
        .current_dir(repo_path(""))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        // At a decision rate the multicopter can fly the paper's 2 m move:
        // the scenario's blob, then the general blob.
        out.status.success()
            && text.matches("multicopter, 4 Hz").count() == 2
            && text.contains("policies/general.tfdqn"),
        "{text}"
    );
    // A multicopter scenario: the planner flown through the dynamics, and
    // the oracle's row the hop that bounds the multicopter.
    let out = tfdqn_ok(&[
        "demo",
        "--scenario",
        "paper-n5-multicopter",
        "--episodes",
        "1",
        "--quiet",
    ]);
    assert!(
        out.contains("lookahead") && out.contains("oracle (hop bound)") && out.contains("belief"),
        "{out}"
    );
}

/// The runtime's golden blob, a random-weights six-move policy.
const GOLDEN: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../runtime/tests/data/golden.tfdqn"
);

/// `tfdqn eval` of the golden blob on two paper-n3 episodes, as JSON.
fn eval_golden(extra: &[&str]) -> serde_json::Value {
    let mut args = vec![
        "eval",
        "--scenario",
        "paper-n3",
        "--policy",
        GOLDEN,
        "--episodes",
        "2",
        "--json",
        "-",
        "--quiet",
    ];
    args.extend_from_slice(extra);
    serde_json::from_str(&tfdqn_ok(&args)).unwrap()
}

#[test]
fn eval_flies_a_blob_through_the_runtime() {
    let v = eval_golden(&[]);
    assert_eq!(v["policy"], "golden.tfdqn");
    assert_eq!(v["episodes"], 2);
}

#[test]
fn eval_can_fly_a_blob_without_the_sweep_and_says_which() {
    let on = eval_golden(&[]);
    let off = eval_golden(&["--no-sweep"]);
    assert_eq!(on["sweep"], true);
    assert_eq!(off["sweep"], false);
    // Random weights lose the target; the sweep changes the flight.
    assert_ne!(
        on["per_episode"]["visible_steps"], off["per_episode"]["visible_steps"],
        "{on}\n{off}"
    );
}

/// `tfdqn eval` of one episode of `scenario` flown by `policy`, then `extra`.
fn eval_args<'a>(scenario: &'a str, policy: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut args = vec![
        "eval",
        "--scenario",
        scenario,
        "--policy",
        policy,
        "--episodes",
        "1",
    ];
    args.extend_from_slice(extra);
    args
}

/// `tfdqn eval --json -` of `episodes` episodes (seed 3) of `scenario`
/// flown by `policy`, then `extra`, parsed.
fn eval_json(scenario: &str, policy: &str, episodes: &str, extra: &[&str]) -> serde_json::Value {
    let mut args = eval_args(scenario, policy, &["--seed", "3", "--json", "-", "--quiet"]);
    let at = 1 + args.iter().position(|a| *a == "--episodes").unwrap();
    args[at] = episodes;
    args.extend_from_slice(extra);
    serde_json::from_str(&tfdqn_ok(&args)).unwrap()
}

/// `eval` (or `sitl run`, `bench sweep`, `bench generalise`) of the golden
/// blob on paper-n3 with `--episodes n`.
fn episodes_args(command: &'static str, n: &'static str) -> Vec<&'static str> {
    let mut args = match command {
        "sitl" => vec!["sitl", "run"],
        "sweep" | "generalise" => vec!["bench", command],
        _ => vec!["eval"],
    };
    args.extend_from_slice(&[
        "--scenario",
        "paper-n3",
        "--policy",
        GOLDEN,
        "--episodes",
        n,
    ]);
    args
}

/// A shipped scenario's TOML with `from` replaced by `to`, written to `path`.
fn changed_scenario(path: &Path, name: &str, from: &str, to: &str) {
    let text = std::fs::read_to_string(repo_path(&format!("scenarios/{name}.toml"))).unwrap();
    assert!(text.contains(from), "{name}.toml has no `{from}`");
    std::fs::write(path, text.replace(from, to)).unwrap();
}

/// Every bad input of `eval` is a clear error: a non-zero exit, no panic, and
/// standard error naming what was wrong (each row: arguments, what stderr
/// must name).
#[test]
fn bad_inputs_are_clear_errors() {
    let dir = scratch_dir("cli_bad_inputs");
    // A scenario with a value out of range.
    let bad_toml = dir.join("bad.toml");
    changed_scenario(&bad_toml, "paper-n3", "n_levels = 8", "n_levels = 0");
    // paper-n3 offering `hold` as a seventh move, which a six-move blob cannot fly.
    let hold_toml = dir.join("hold.toml");
    changed_scenario(
        &hold_toml,
        "paper-n3",
        "hold_action = false",
        "hold_action = true",
    );
    // The golden blob with one bit flipped in the middle.
    let corrupt = dir.join("corrupt.tfdqn");
    let mut bytes = std::fs::read(GOLDEN).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x10;
    std::fs::write(&corrupt, &bytes).unwrap();
    let dir_blob = dir.join("dir.tfdqn");
    std::fs::create_dir_all(&dir_blob).unwrap();
    let dir_blob = dir_blob.to_str().unwrap();
    let (bad_toml, hold_toml, corrupt) = (
        bad_toml.to_str().unwrap(),
        hold_toml.to_str().unwrap(),
        corrupt.to_str().unwrap(),
    );

    let cases: [(Vec<&str>, &[&str]); 14] = [
        (
            eval_args("no-such-scenario", "greedy", &[]),
            &["no-such-scenario", "paper-n3"],
        ),
        (
            eval_args("paper-n3", "smart", &[]),
            &["unknown policy `smart`"],
        ),
        (
            eval_args("paper-n3", "missing.tfdqn", &[]),
            &["missing.tfdqn"],
        ),
        (
            eval_args(bad_toml, "greedy", &[]),
            &["bad.toml", "uav.n_levels", "out of range"],
        ),
        (
            eval_args(
                "paper-n3",
                "greedy",
                &["--json", "/nonexistent-dir/x.json", "--quiet"],
            ),
            &["/nonexistent-dir/x.json"],
        ),
        (
            eval_args("paper-n3", corrupt, &[]),
            &["corrupt.tfdqn", "CRC"],
        ),
        (eval_args(hold_toml, GOLDEN, &[]), &["6 moves", "offers 7"]),
        (
            eval_args("paper-n3", "greedy", &["--no-sweep", "--quiet"]),
            &["needs a .tfdqn policy"],
        ),
        // Counts are checked before any work or allocation.
        (
            episodes_args("eval", "18446744073709551615"),
            &["--episodes", "not in 1..=1000000"],
        ),
        (
            episodes_args("eval", "0"),
            &["--episodes", "not in 1..=1000000"],
        ),
        (
            episodes_args("sitl", "1000001"),
            &["--episodes", "not in 1..=1000000"],
        ),
        (
            episodes_args("sweep", "0"),
            &["--episodes", "not in 1..=1000000"],
        ),
        (
            episodes_args("generalise", "18446744073709551615"),
            &["--episodes", "not in 1..=1000000"],
        ),
        // A directory where a blob should be is refused before reading.
        (
            eval_args("paper-n3", dir_blob, &[]),
            &["dir.tfdqn", "not a regular file"],
        ),
    ];
    for (args, expected) in &cases {
        check_err(args, expected);
    }
}

#[test]
fn a_full_standard_output_is_an_error_and_a_closed_pipe_is_not() {
    use std::process::{Command, Stdio};
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .expect("Linux has /dev/full");
    let out = Command::new(common::TFDQN)
        .arg("scenarios")
        .stdout(full)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("cannot write to standard output"), "{err}");
    assert!(!err.contains("panicked"), "{err}");

    // The reader goes away before the first line: the command ends quietly.
    let mut child = Command::new(common::TFDQN)
        .args(["eval", "--scenario", "paper-n3", "--policy", "greedy"])
        .args(["--episodes", "2", "--quiet"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{}: {err}", out.status);
    assert!(err.is_empty(), "{err}");
}

#[test]
fn json_onto_a_fifo_writes_through_and_leaves_the_fifo_alone() {
    // A rename over a special file (a FIFO here; `/dev/null` on a real
    // machine) would replace it with a regular file; written through, it
    // stays what it was and its reader gets the JSON.
    use std::os::unix::fs::FileTypeExt as _;
    let dir = scratch_dir("json-onto-fifo");
    let fifo = dir.join("results.fifo");
    let made = std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap();
    assert!(made.success());
    // The reader has the FIFO open before tfdqn writes (a FIFO with no
    // reader is an error): opened read and write, which Linux does without
    // waiting for a writer, it reads until the JSON is whole.
    let (ready, opened) = std::sync::mpsc::channel();
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || {
            use std::io::Read as _;
            let mut f = std::fs::OpenOptions::new()
                .read(true)
                .write(true)
                .open(fifo)
                .unwrap();
            ready.send(()).unwrap();
            let (mut got, mut chunk) = (Vec::new(), [0u8; 4096]);
            loop {
                let n = f.read(&mut chunk).unwrap();
                got.extend_from_slice(&chunk[..n]);
                if let Ok(json) = serde_json::from_slice::<serde_json::Value>(&got) {
                    return json;
                }
            }
        })
    };
    opened.recv().unwrap();
    tfdqn_ok(&[
        "eval",
        "--scenario",
        "paper-n3",
        "--policy",
        "greedy",
        "--episodes",
        "1",
        "--quiet",
        "--json",
        fifo.to_str().unwrap(),
    ]);
    let json = reader.join().unwrap();
    assert_eq!(json["policy"], "greedy");
    let kind = std::fs::symlink_metadata(&fifo).unwrap().file_type();
    assert!(kind.is_fifo(), "the FIFO was replaced: {kind:?}");
}

/// `--belief-sweep`: a blob's sweep steered by the road-map belief. It
/// repeats exactly, the JSON says which search flew, it changes flights
/// where the target is lost long (authors-sim), and it is refused where it
/// means nothing.
#[test]
fn eval_flies_the_belief_sweep_and_says_so() {
    let blob = common::repo_path("policies/city-fleet-gen2.tfdqn");
    let blob = blob.to_str().unwrap();
    let run = |extra: &[&str]| eval_json("authors-sim", blob, "4", extra);
    let belief = run(&["--belief-sweep"]);
    assert_eq!(
        belief,
        run(&["--belief-sweep"]),
        "same command, same flights"
    );
    assert_eq!(belief["search"], "belief");
    let grid = run(&[]);
    assert_eq!(grid["search"], "grid");
    assert_ne!(
        belief["per_episode"]["visible_steps"], grid["per_episode"]["visible_steps"],
        "the belief steers some search"
    );
    common::check_err(
        &[
            "eval",
            "--scenario",
            "paper-n3",
            "--policy",
            blob,
            "--belief-sweep",
            "--no-sweep",
        ],
        &["--belief-sweep", "--no-sweep"],
    );
    common::check_err(
        &[
            "eval",
            "--scenario",
            "paper-n3",
            "--policy",
            "greedy",
            "--belief-sweep",
        ],
        &["sweep", ".tfdqn"],
    );
}

/// `--policy belief`: the belief planner flies every episode the same way
/// twice, says its budget in the JSON, never hits a building on a dense
/// arena, and is refused where it plans nothing (a multicopter) or where
/// its flags mean nothing.
#[test]
fn eval_flies_the_belief_planner_and_reports_its_budget() {
    let run = |scenario: &str, extra: &[&str]| eval_json(scenario, "belief", "2", extra);
    let small = [
        "--planner-hypotheses",
        "8",
        "--planner-horizon",
        "12",
        "--planner-chases",
        "3",
    ];
    let v = run("paper-n7", &small);
    assert_eq!(v, run("paper-n7", &small), "same command, same flights");
    assert_eq!(v["policy"], "belief");
    assert_eq!(
        v["planner"],
        serde_json::json!({ "hypotheses": 8, "horizon": 12, "chases": 3 })
    );
    assert_eq!(v["collision_episodes"], 0, "{v}");
    // The default budget is reported as such.
    let default = run("paper-n3", &[]);
    assert_eq!(default["planner"]["horizon"], 24);
    for (policy, extra, expected) in [
        (
            "greedy",
            ["--planner-horizon", "9"],
            &["--planner-horizon", "--policy belief", "greedy"][..],
        ),
        (
            "belief",
            ["--planner-hypotheses", "65"],
            &["--planner-hypotheses", "65"],
        ),
    ] {
        check_err(&eval_args("paper-n3", policy, &extra), expected);
    }
    // A road map over the runtime's capacity would leave it blind: refused.
    let dense = scratch_dir("belief-dense-roads").join("dense.toml");
    let spacing = "lattice_spacing_m = 25.0";
    changed_scenario(&dense, "paper-n3", spacing, "lattice_spacing_m = 1.55");
    let dense = dense.to_str().unwrap();
    check_err(
        &eval_args(dense, "belief", &[]),
        &["belief planner", "road map", "MAX_MAP_NODES"],
    );
}

/// `tfdqn sweep` is the Python package's runner; without it on PATH the
/// error says what to install (the runner itself: python/tests/test_sweep.py).
#[test]
fn sweep_without_the_python_runner_says_what_to_install() {
    let empty = scratch_dir("sweep-no-runner");
    let out = std::process::Command::new(common::TFDQN)
        .args(["sweep", "sweeps/quick.toml", "--out", "runs/quick"])
        .env("PATH", &empty)
        .output()
        .expect("tfdqn runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        err.contains("none on PATH")
            && err.contains("tfdqn-sweep")
            && err.contains("`sweep` extra"),
        "{err}"
    );
}

#[test]
fn import_osm_writes_a_city_that_eval_flies_and_refuses_bad_maps() {
    let dir = scratch_dir("cli_import_osm");
    let out = dir.join("kaartinkaupunki.toml");
    let out_s = out.to_str().unwrap();
    let window = "60.1655,24.9440,60.1682,24.9494";
    let said = tfdqn_ok(&[
        "import-osm",
        "builtin:helsinki",
        "--bbox",
        window,
        "--out",
        out_s,
    ]);
    assert!(said.contains("buildings"), "{said}");
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(
        text.contains("OpenStreetMap contributors, ODbL"),
        "the file carries the attribution"
    );
    assert!(text.contains("[[polygons]]"));
    let v = eval_json(out_s, "greedy", "2", &[]);
    assert_eq!(v["collision_episodes"], 0);
    assert!(v["avg_visible_steps"].as_f64().unwrap() > 0.0, "{v}");

    // Bad windows, files and options: clear errors, and the file stays as it was.
    let not_pbf = dir.join("not.osm.pbf");
    std::fs::write(&not_pbf, b"<osm version=\"0.6\"></osm>").unwrap();
    let not_pbf = not_pbf.to_str().unwrap();
    let far = "10.0,10.0,10.003,10.004";
    let cases: [(Vec<&str>, &[&str]); 6] = [
        (
            vec!["--bbox", "60.17,24.94,60.16"],
            &["--bbox", "four numbers"],
        ),
        (
            vec!["--bbox", "60.18,24.94,60.17,24.95"],
            &["--bbox", "south"],
        ),
        (
            vec!["--bbox", "60.0,24.0,61.0,25.0"],
            &["--bbox", "10000 m at most"],
        ),
        (vec!["--bbox", far], &["no drivable road"]),
        (
            vec!["--bbox", window, "--min-road-m", "-2"],
            &["minimum road length"],
        ),
        (vec!["--bbox", window, "--like", "city-family"], &["family"]),
    ];
    for (extra, expected) in cases {
        let mut args = vec!["import-osm", "builtin:helsinki", "--out", out_s];
        args.extend(extra);
        check_err(&args, expected);
    }
    check_err(
        &["import-osm", not_pbf, "--bbox", window, "--out", out_s],
        &["cannot import", "not.osm.pbf"],
    );
    assert_eq!(
        std::fs::read_to_string(&out).unwrap(),
        text,
        "nothing overwritten"
    );
    // SITL flies the city (its buildings as fence polygons); the whole
    // extract has more buildings than the firmware's fence holds, and is
    // refused before a vehicle starts.
    let flown = tfdqn_ok(&[
        "sitl",
        "run",
        "--scenario",
        out_s,
        "--policy",
        GOLDEN,
        "--episodes",
        "1",
        "--force",
    ]);
    assert!(
        flown.contains("collision episodes              0 of 1"),
        "{flown}"
    );
    let whole = dir.join("whole.toml");
    let whole_s = whole.to_str().unwrap();
    let bbox = "60.1641551,24.9351766,60.1791074,24.9534132";
    tfdqn_ok(&[
        "import-osm",
        "builtin:helsinki",
        "--bbox",
        bbox,
        "--out",
        whole_s,
    ]);
    check_err(
        &[
            "sitl",
            "run",
            "--scenario",
            whole_s,
            "--policy",
            GOLDEN,
            "--episodes",
            "1",
        ],
        &["buildings", "the firmware holds 256"],
    );
}
