//! The trainer's commands end to end with tiny budgets: train, resume,
//! fine-tune, export, bad input, and `reproduce --budget quick`.

mod common;

use common::{check_err, scratch_dir, tfdqn_ok};

const TINY: [&str; 12] = [
    "--steps",
    "3000",
    "--n-envs",
    "2",
    "--hidden",
    "32,32",
    "--set",
    "learning_starts=500",
    "--set",
    "eval_episodes=2",
    "--set",
    "calibration_states=200",
];

fn train(dir: &std::path::Path, extra: &[&str]) -> String {
    let d = dir.display().to_string();
    let mut args = vec![
        "train",
        "--scenario",
        "paper-n3",
        "--out",
        &d,
        "--quiet",
        "--allow-low-agreement",
    ];
    args.extend_from_slice(&TINY);
    args.extend_from_slice(extra);
    tfdqn_ok(&args)
}

#[test]
fn train_writes_a_run_folder_and_a_flyable_blob() {
    let dir = scratch_dir("train-run").join("run");
    let out = train(&dir, &[]);
    assert!(out.contains("visible steps"), "{out}");
    for f in [
        "config.toml",
        "metrics.csv",
        "command.txt",
        "policy.tfdqn",
        "export.json",
        "eval.json",
        "checkpoints/latest",
    ] {
        assert!(dir.join(f).exists(), "{f} missing");
    }
    let metrics = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    let mut lines = metrics.lines();
    assert_eq!(
        lines.next(),
        Some("episode,steps,epsilon,avg_distance,visible_steps,reward,collisions,loss")
    );
    assert!(lines.count() >= 6, "one row per episode:\n{metrics}");
    let eval: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("eval.json")).unwrap()).unwrap();
    assert_eq!(eval["episodes"], 2);
    // Trained without the sweep (the default), it is evaluated as it flies: with it.
    assert_eq!(eval["sweep"], true);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("export.json")).unwrap()).unwrap();
    let agreement = report["report"]["agreement"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&agreement));
    assert!(report["report"]["blob_bytes"].as_u64().unwrap() <= 32 * 1024);

    // The blob flies through `eval`.
    let blob = dir.join("policy.tfdqn").display().to_string();
    let e = tfdqn_ok(&[
        "eval",
        "--scenario",
        "paper-n3",
        "--policy",
        &blob,
        "--episodes",
        "1",
        "--quiet",
        "--json",
        "-",
    ]);
    assert!(e.contains("avg_visible_steps"));

    // `export` again, to another file, with its report beside it.
    let again = dir.parent().unwrap().join("again.tfdqn");
    let a = again.display().to_string();
    let _ = tfdqn_ok(&[
        "export",
        &dir.display().to_string(),
        "--out",
        &a,
        "--allow-low-agreement",
    ]);
    assert!(again.exists());
    assert!(dir
        .parent()
        .unwrap()
        .join("again.tfdqn.export.json")
        .exists());

    // A second fresh run into the same folder is refused and changes nothing.
    let before = std::fs::read(dir.join("metrics.csv")).unwrap();
    check_err(
        &[
            "train",
            "--scenario",
            "paper-n3",
            "--out",
            &dir.display().to_string(),
            "--quiet",
        ],
        &["already holds a run"],
    );
    assert_eq!(std::fs::read(dir.join("metrics.csv")).unwrap(), before);

    // Fine-tuning from it on paper-n5 works; a different network shape is refused by name.
    let ft = dir.parent().unwrap().join("ft");
    let f = ft.display().to_string();
    let d = dir.display().to_string();
    tfdqn_ok(&[
        "train",
        "--scenario",
        "paper-n5",
        "--out",
        &f,
        "--init",
        &d,
        "--quiet",
        "--allow-low-agreement",
        "--steps",
        "1000",
        "--hidden",
        "32,32",
        "--set",
        "learning_starts=200",
        "--set",
        "eval_episodes=1",
        "--set",
        "calibration_states=100",
    ]);
    let bad = dir.parent().unwrap().join("bad");
    check_err(
        &[
            "train",
            "--scenario",
            "paper-n5",
            "--out",
            &bad.display().to_string(),
            "--init",
            &d,
            "--quiet",
            "--hidden",
            "16",
        ],
        &["widths"],
    );
    assert!(!bad.exists());
}

/// The shipped flying recipe trains a v2 network in its domain, and a run
/// repeats bit for bit: the episodes' dynamics are their seeds' draws.
#[test]
fn the_flying_recipe_trains_a_v2_blob_repeatably() {
    let root = scratch_dir("train-flying");
    let recipe = common::repo_path("policies/recipes/flying.config.toml");
    let recipe = recipe.to_str().unwrap();
    let mut blobs = Vec::new();
    for name in ["a", "b"] {
        let dir = root.join(name);
        train(&dir, &["--config", recipe]);
        let config = std::fs::read_to_string(dir.join("config.toml")).unwrap();
        assert!(
            config.contains("observation = \"v2\"") && config.contains("[domain]"),
            "{config}"
        );
        blobs.push(std::fs::read(dir.join("policy.tfdqn")).unwrap());
    }
    assert!(blobs[0] == blobs[1], "the same run twice, other bytes");
    let blob = root.join("a/policy.tfdqn").display().to_string();
    let report: serde_json::Value =
        serde_json::from_str(&tfdqn_ok(&["inspect", &blob, "--json", "-"])).unwrap();
    assert_eq!(report["contract"], "v2", "{report}");
    assert_eq!(report["obs_len"], 60);
    // A domain field that does not exist is refused by name.
    let bad = root.join("bad.toml");
    std::fs::write(&bad, "[domain]\nhop_fraction = 0.5\nwind = [0.0, 1.0]\n").unwrap();
    check_err(
        &[
            "train",
            "--scenario",
            "paper-n3",
            "--out",
            &root.join("bad").display().to_string(),
            "--config",
            &bad.display().to_string(),
        ],
        &["wind"],
    );
}

#[test]
fn resumed_run_ends_with_the_same_weights() {
    // With the default config: exact resume must not need a flag.
    let root = scratch_dir("train-resume");
    let straight = root.join("straight");
    let stopped = root.join("stopped");
    train(&straight, &["--no-export"]);
    let s = stopped.display().to_string();
    let mut args = vec![
        "train",
        "--scenario",
        "paper-n3",
        "--out",
        &s,
        "--quiet",
        "--stop-after-steps",
        "1000",
    ];
    args.extend_from_slice(&TINY);
    args.push("--no-export");
    tfdqn_ok(&args);
    tfdqn_ok(&["train", "--resume", &s, "--quiet", "--no-export"]);
    let weights = |d: &std::path::Path| {
        let latest = std::fs::read_to_string(d.join("checkpoints/latest")).unwrap();
        std::fs::read(
            d.join("checkpoints")
                .join(latest.trim())
                .join("weights.safetensors"),
        )
        .unwrap()
    };
    assert_eq!(
        weights(&straight),
        weights(&stopped),
        "stopped-and-resumed weights differ"
    );
    for file in ["metrics.csv", "validation.csv"] {
        assert_eq!(
            std::fs::read(straight.join(file)).unwrap(),
            std::fs::read(stopped.join(file)).unwrap(),
            "{file} differs"
        );
    }
}

#[test]
fn a_run_trains_and_is_judged_on_the_camera() {
    let dir = scratch_dir("train-camera").join("run");
    // The camera renders every tick: the smallest run that exports.
    let d = dir.display().to_string();
    tfdqn_ok(&[
        "train",
        "--scenario",
        "paper-n3",
        "--out",
        &d,
        "--quiet",
        "--allow-low-agreement",
        "--steps",
        "600",
        "--n-envs",
        "2",
        "--hidden",
        "16,16",
        "--set",
        "learning_starts=200",
        "--set",
        "eval_episodes=1",
        "--set",
        "calibration_states=50",
        "--set",
        "select_episodes=1",
        "--sensor",
        "camera",
        "--detector",
        &common::repo_path("policies/detector.tfdet")
            .display()
            .to_string(),
        "--traffic",
        "3",
    ]);
    let config = std::fs::read_to_string(dir.join("config.toml")).unwrap();
    assert!(
        config.contains("[camera]") && config.contains("traffic = 3"),
        "{config}"
    );
    let eval: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("eval.json")).unwrap()).unwrap();
    assert_eq!(eval["sensor"], "camera", "the blob is judged on its sensor");
    assert_eq!(eval["traffic"], 3);
    // A run on the truth writes no [camera] (older configs read the same).
    let truth = scratch_dir("train-camera-truth").join("run");
    train(&truth, &["--no-export"]);
    let config = std::fs::read_to_string(truth.join("config.toml")).unwrap();
    assert!(!config.contains("camera"), "{config}");
    let o = scratch_dir("train-camera-bad")
        .join("x")
        .display()
        .to_string();
    let base = ["train", "--scenario", "paper-n3", "--out", &o];
    let with = |extra: &[&str]| -> Vec<String> {
        base.iter().chain(extra).map(|s| s.to_string()).collect()
    };
    let check = |extra: &[&str], want: &[&str]| {
        let args = with(extra);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        check_err(&args, want);
    };
    check(&["--traffic", "3"], &["--traffic", "--sensor camera"]);
    check(
        &["--sensor", "sonar"],
        &["--sensor sonar", "truth", "camera"],
    );
    let detector = common::repo_path("policies/detector.tfdet")
        .display()
        .to_string();
    check(
        &[
            "--sensor",
            "camera",
            "--detector",
            &detector,
            "--traffic",
            "99",
        ],
        &["camera.traffic", "at most 32"],
    );
    check(
        &["--sensor", "camera", "--detector", "no-such.tfdet"],
        &["--detector no-such.tfdet"],
    );
    let policy = common::repo_path("policies/paper-n3.tfdqn");
    check(
        &[
            "--sensor",
            "camera",
            "--detector",
            &policy.display().to_string(),
        ],
        &["camera.detector", "not a tfdqn detector blob"],
    );
}

#[test]
fn bad_input_is_a_clear_error() {
    let root = scratch_dir("train-bad");
    let o = root.join("x").display().to_string();
    // Config flags cannot change a resumed run; each is named.
    check_err(
        &["train", "--resume", &o, "--lr", "0.1", "--hidden", "8,8"],
        &["--resume", "--hidden, --lr", "drop them"],
    );
    check_err(
        &[
            "train",
            "--scenario",
            "paper-n3",
            "--out",
            &o,
            "--preset",
            "atari",
        ],
        &["unknown preset `atari`"],
    );
    check_err(
        &[
            "train",
            "--scenario",
            "paper-n3",
            "--out",
            &o,
            "--gamma",
            "1.5",
        ],
        &["gamma"],
    );
    // A teacher that is not a run folder is named, whether given as a flag
    // or as the config field.
    let missing = root.join("no-such-run").display().to_string();
    check_err(
        &[
            "train",
            "--scenario",
            "paper-n3",
            "--out",
            &o,
            "--teacher",
            &missing,
        ],
        &["--teacher", "no-such-run"],
    );
    check_err(
        &[
            "train",
            "--scenario",
            "paper-n3",
            "--out",
            &o,
            "--set",
            &format!("teachers=[\"{missing}\"]"),
        ],
        &["config teachers", "no-such-run"],
    );
    check_err(
        &[
            "train",
            "--scenario",
            "paper-n3",
            "--out",
            &o,
            "--set",
            "no_such_field=1",
        ],
        &["unknown config field `no_such_field`"],
    );
    check_err(
        &[
            "train",
            "--scenario",
            "paper-n3",
            "--out",
            &o,
            "--loss",
            "cubic",
        ],
        &["loss"],
    );
    check_err(
        &["train", "--scenario", "no-such-scenario", "--out", &o],
        &["no-such-scenario"],
    );
    check_err(
        &[
            "train",
            "--resume",
            &root.join("nothing").display().to_string(),
        ],
        &["not a run folder"],
    );
    check_err(
        &[
            "export",
            &root.join("nothing").display().to_string(),
            "--out",
            &root.join("p.tfdqn").display().to_string(),
        ],
        &["does not exist"],
    );
    assert!(
        !root.join("x").exists(),
        "nothing written for refused input"
    );

    // A corrupt checkpoint names the file.
    let run = root.join("run");
    let r = run.display().to_string();
    let mut args = vec![
        "train",
        "--scenario",
        "paper-n3",
        "--out",
        &r,
        "--quiet",
        "--no-export",
    ];
    args.extend_from_slice(&TINY);
    tfdqn_ok(&args);
    let latest = std::fs::read_to_string(run.join("checkpoints/latest")).unwrap();
    let state = run
        .join("checkpoints")
        .join(latest.trim())
        .join("state.json");
    // A network of another observation contract is refused as such: its
    // blob would carry this build's contract id.
    let good = std::fs::read_to_string(&state).unwrap();
    let mut other: serde_json::Value = serde_json::from_str(&good).unwrap();
    other["obs_spec_id"] = serde_json::json!(runtime::Contract::V1.id() ^ 1);
    // So is a state that is not JSON; either way export writes no blob.
    let out = root.join("p.tfdqn");
    for (content, cause) in [
        (other.to_string(), "observation contract"),
        ("{ not json".to_string(), "corrupt"),
    ] {
        std::fs::write(&state, content).unwrap();
        check_err(
            &["export", &r, "--out", &out.display().to_string()],
            &[cause],
        );
        assert!(!out.exists(), "{cause}");
    }

    // A diverging run stops with a clear message and a checkpoint.
    let nan = root.join("nan");
    let n = nan.display().to_string();
    check_err(
        &[
            "train",
            "--scenario",
            "paper-n3",
            "--out",
            &n,
            "--quiet",
            "--steps",
            "3000",
            "--lr",
            "1e30",
            "--set",
            "lr_floor=1e30",
            "--set",
            "learning_starts=200",
            "--set",
            "max_grad_norm=0.0",
            "--loss",
            "squared",
        ],
        &["non-finite loss"],
    );
    assert!(
        nan.join("checkpoints/latest").exists(),
        "a checkpoint of the last good state"
    );
}

#[test]
fn reproduce_quick_writes_the_table() {
    let out = scratch_dir("reproduce-quick").join("table");
    let o = out.display().to_string();
    let text = tfdqn_ok(&[
        "reproduce",
        "--budget",
        "quick",
        "--out",
        &o,
        "--quiet",
        "--allow-low-agreement",
    ]);
    assert!(text.contains("paper-n3-to-n7"), "{text}");
    let md = std::fs::read_to_string(out.join("table.md")).unwrap();
    for row in [
        "paper-n3",
        "paper-n5",
        "paper-n7",
        "paper-n3-to-n5",
        "paper-n5-to-n7",
        "paper-n3-to-n7",
    ] {
        assert!(md.contains(&format!("| {row} |")), "{row} missing:\n{md}");
    }
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("table.json")).unwrap()).unwrap();
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 6);
    assert_eq!(rows[0]["paper"]["avg_visible_steps"], 205.4);
    assert!(rows[3]["fine_tune_ratio"].as_f64().is_some());
    for r in rows {
        assert!(r["ours"]["visible_steps"]["mean"].as_f64().is_some());
        let greedy = r["greedy"]["visible_steps"]["mean"].as_f64().unwrap();
        let oracle = r["oracle"]["visible_steps"]["mean"].as_f64().unwrap();
        let ours = r["ours"]["visible_steps"]["mean"].as_f64().unwrap();
        // The ceiling is one: nothing flies above it.
        assert!(oracle >= greedy && oracle >= ours, "{r}");
    }
    check_err(
        &["reproduce", "--budget", "quick", "--out", &o],
        &["not empty"],
    );

    // Rows trained one at a time give the same table and the same blobs as
    // rows trained in parallel (the run above used every core).
    let serial = scratch_dir("reproduce-quick-serial").join("table");
    let so = serial.display().to_string();
    tfdqn_ok(&[
        "reproduce",
        "--budget",
        "quick",
        "--out",
        &so,
        "--quiet",
        "--allow-low-agreement",
        "--jobs",
        "1",
    ]);
    let without_times = |dir: &std::path::Path| {
        let mut v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("table.json")).unwrap())
                .unwrap();
        v["seconds"] = serde_json::Value::Null;
        for r in v["rows"].as_array_mut().unwrap() {
            r["train_seconds"] = serde_json::Value::Null;
            r["blob"] = serde_json::Value::Null;
        }
        v
    };
    assert_eq!(without_times(&serial), without_times(&out));
    for row in ["paper-n3", "paper-n5-to-n7"] {
        let blob = |d: &std::path::Path| std::fs::read(d.join(row).join("policy.tfdqn")).unwrap();
        assert_eq!(blob(&serial), blob(&out), "{row}");
    }
}

#[test]
fn a_second_run_into_a_busy_folder_is_refused() {
    // The first run holds RUN/.lock from before it writes config.toml until
    // it exits; the second, started while config.toml exists and the first
    // is still going, must be refused by name and change nothing.
    let dir = scratch_dir("train_busy");
    let d = dir.display().to_string();
    let mut first = std::process::Command::new(common::TFDQN)
        .args(["train", "--scenario", "paper-n3", "--out", &d, "--quiet"])
        .args(["--steps", "2000000", "--n-envs", "2", "--hidden", "16,16"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    while !dir.join("config.toml").exists() {
        assert!(
            first.try_wait().unwrap().is_none(),
            "the first run ended early"
        );
        assert!(std::time::Instant::now() < deadline, "no config.toml");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let config = std::fs::read(dir.join("config.toml")).unwrap();
    check_err(
        &["train", "--resume", &d, "--quiet"],
        &["in use by another tfdqn run", ".lock"],
    );
    check_err(
        &["train", "--scenario", "paper-n3", "--out", &d, "--quiet"],
        &["in use by another tfdqn run"],
    );
    let still_running = first.try_wait().unwrap().is_none();
    first.kill().unwrap();
    first.wait().unwrap();
    assert!(
        still_running,
        "the first run must hold the lock while refused"
    );
    assert_eq!(std::fs::read(dir.join("config.toml")).unwrap(), config);
}
