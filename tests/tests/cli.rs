//! CleanRL-style smoke runs: each CLI command end to end with a tiny budget.

use tfdqn_tests::{scratch_dir, tfdqn_err, tfdqn_ok};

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
fn bad_inputs_are_clear_errors() {
    let err = tfdqn_err(&[
        "eval",
        "--scenario",
        "no-such-scenario",
        "--policy",
        "greedy",
        "--episodes",
        "1",
    ]);
    assert!(
        err.contains("no-such-scenario") && err.contains("paper-n3"),
        "{err}"
    );
    let err = tfdqn_err(&[
        "eval",
        "--scenario",
        "paper-n3",
        "--policy",
        "smart",
        "--episodes",
        "1",
    ]);
    assert!(err.contains("unknown policy `smart`"), "{err}");
    let err = tfdqn_err(&[
        "eval",
        "--scenario",
        "paper-n3",
        "--policy",
        "missing.tfdqn",
        "--episodes",
        "1",
    ]);
    assert!(err.contains("missing.tfdqn"), "{err}");

    let dir = scratch_dir("bad_scenario");
    let bad = dir.join("bad.toml");
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/paper-n3.toml"
    ))
    .unwrap();
    std::fs::write(&bad, text.replace("n_levels = 8", "n_levels = 0")).unwrap();
    let err = tfdqn_err(&[
        "eval",
        "--scenario",
        bad.to_str().unwrap(),
        "--policy",
        "greedy",
        "--episodes",
        "1",
    ]);
    assert!(
        err.contains("bad.toml") && err.contains("uav.n_levels") && err.contains("out of range"),
        "{err}"
    );

    let err = tfdqn_err(&[
        "eval",
        "--scenario",
        "paper-n3",
        "--policy",
        "greedy",
        "--episodes",
        "1",
        "--json",
        "/nonexistent-dir/x.json",
        "--quiet",
    ]);
    assert!(err.contains("/nonexistent-dir/x.json"), "{err}");
}

#[test]
fn bench_world_prints_figures() {
    let v: serde_json::Value = serde_json::from_str(&tfdqn_ok(&[
        "bench",
        "world",
        "--scenario",
        "paper-n7",
        "--steps",
        "200000",
        "--json",
        "-",
    ]))
    .unwrap();
    assert_eq!(v["steps"], 200_000);
    assert!(v["steps_per_second"].as_f64().unwrap() > 0.0);
    assert!(v["episodes"].as_u64().unwrap() >= 200_000 / 500);
}

#[test]
fn demo_runs() {
    let out = tfdqn_ok(&["demo", "--episodes", "2", "--quiet"]);
    for policy in ["random", "greedy", "lookahead", "oracle"] {
        assert!(out.contains(policy), "{out}");
    }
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
fn eval_flies_a_blob_through_the_runtime_and_refuses_a_corrupt_one() {
    let v = eval_golden(&[]);
    assert_eq!(v["policy"], "golden.tfdqn");
    assert_eq!(v["episodes"], 2);

    let dir = scratch_dir("corrupt_blob");
    let bad = dir.join("corrupt.tfdqn");
    let mut bytes = std::fs::read(GOLDEN).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x10;
    std::fs::write(&bad, &bytes).unwrap();
    let err = tfdqn_err(&[
        "eval",
        "--scenario",
        "paper-n3",
        "--policy",
        bad.to_str().unwrap(),
        "--episodes",
        "1",
    ]);
    assert!(
        err.contains("corrupt.tfdqn") && err.contains("CRC"),
        "{err}"
    );

    // A six-move blob cannot fly a scenario that offers `hold` as a seventh.
    let hold = dir.join("hold.toml");
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/paper-n3.toml"
    ))
    .unwrap();
    std::fs::write(
        &hold,
        text.replace("hold_action = false", "hold_action = true"),
    )
    .unwrap();
    let err = tfdqn_err(&[
        "eval",
        "--scenario",
        hold.to_str().unwrap(),
        "--policy",
        GOLDEN,
        "--episodes",
        "1",
    ]);
    assert!(err.contains("6 moves") && err.contains("offers 7"), "{err}");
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
    let err = tfdqn_err(&[
        "eval",
        "--scenario",
        "paper-n3",
        "--policy",
        "greedy",
        "--no-sweep",
        "--quiet",
    ]);
    assert!(err.contains("needs a .tfdqn policy"), "{err}");
}
