//! `tfdqn train-detector` and `tfdqn bench detector` end to end: a small
//! training run writes a blob the runtime loads, the shipped detector
//! meets its floor on held-out frames, and bad input is a clear error.

mod common;

use std::path::Path;

use common::{check_err, repo_path, scratch_dir, tfdqn_ok};
use runtime::detector::Detector;

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn a_small_training_run_writes_a_detector_and_never_writes_over_one() {
    let dir = scratch_dir("train_detector");
    let out = dir.join("d.tfdet");
    let json = dir.join("d.json");
    let args = [
        "train-detector",
        "--scenario",
        "paper-n3",
        "--frames",
        "64",
        "--validation-frames",
        "32",
        "--steps",
        "4",
        "--batch",
        "4",
        "--out",
        s(&out),
        "--json",
        s(&json),
    ];
    let said = tfdqn_ok(&args);
    assert!(
        said.contains("trained a detector on 64 frames of paper-n3"),
        "{said}"
    );
    let bytes = std::fs::read(&out).unwrap();
    let det = Detector::load(&bytes).expect("the written detector loads");
    assert_eq!(det.max_side(), 96);
    assert_eq!(det.cell_px(), 8);
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["frames"], 64);
    assert_eq!(v["threshold"], i64::from(det.threshold()));
    for key in ["recall", "precision", "false_alarms_per_frame"] {
        let x = v["validation"][key].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&x), "{key} {x}");
    }
    // The same seed trains the same bytes.
    let again = dir.join("again.tfdet");
    let mut args2 = args.to_vec();
    args2[12] = s(&again);
    args2.truncate(13);
    tfdqn_ok(&args2);
    assert_eq!(std::fs::read(&again).unwrap(), bytes);
    // An existing blob is never replaced.
    check_err(&args, &["already exists"]);
    assert_eq!(std::fs::read(&out).unwrap(), bytes);
    check_err(
        &[
            "train-detector",
            "--lr",
            "NaN",
            "--out",
            s(&dir.join("x.tfdet")),
        ],
        &["--lr"],
    );
    check_err(
        &[
            "train-detector",
            "--gsd",
            "0",
            "--out",
            s(&dir.join("x.tfdet")),
        ],
        &["--gsd"],
    );
    check_err(
        &[
            "train-detector",
            "--scenario",
            "nowhere",
            "--out",
            s(&dir.join("x.tfdet")),
        ],
        &["nowhere"],
    );
}

/// The shipped detector's path (the tests run in `tools/`).
fn shipped() -> String {
    repo_path("policies/detector.tfdet")
        .to_str()
        .unwrap()
        .to_string()
}

#[test]
fn the_shipped_detector_finds_the_target_on_held_out_frames() {
    let v: serde_json::Value = serde_json::from_str(&tfdqn_ok(&[
        "bench",
        "detector",
        "--scenario",
        "urban-hard",
        "--frames",
        "400",
        "--seed",
        "77",
        "--detector",
        &shipped(),
        "--json",
        "-",
    ]))
    .unwrap();
    assert_eq!(v["frames"], 400);
    let (recall, precision, fa) = (
        v["recall"].as_f64().unwrap(),
        v["precision"].as_f64().unwrap(),
        v["false_alarms_per_frame"].as_f64().unwrap(),
    );
    assert!(v["frames_in_view"].as_u64().unwrap() > 50, "{v}");
    // Floors a little under what docs/results/detector measures on other
    // seeds: a detector that lost its training would fall far below.
    assert!(recall >= 0.85, "recall {recall}");
    assert!(precision >= 0.97, "precision {precision}");
    assert!(fa <= 0.03, "false alarms a frame {fa}");
}

#[test]
fn a_policy_blob_or_a_missing_file_is_not_a_detector() {
    let policy = repo_path("policies/paper-n3.tfdqn");
    check_err(
        &[
            "bench",
            "detector",
            "--scenario",
            "paper-n3",
            "--detector",
            s(&policy),
        ],
        &["not a tfdqn detector blob"],
    );
    check_err(
        &[
            "bench",
            "detector",
            "--scenario",
            "paper-n3",
            "--detector",
            "no/such.tfdet",
        ],
        &["no/such.tfdet"],
    );
    check_err(
        &[
            "bench",
            "detector",
            "--scenario",
            "paper-n3",
            "--frames",
            "0",
        ],
        &["--frames"],
    );
}

#[test]
fn eval_flies_on_the_camera_s_detections() {
    let eval = |sensor: &str, extra: &[&str]| -> serde_json::Value {
        let mut args = vec![
            "eval",
            "--scenario",
            "paper-n3",
            "--policy",
            "greedy",
            "--episodes",
            "6",
            "--seed",
            "41",
            "--sensor",
            sensor,
            "--json",
            "-",
        ];
        args.extend_from_slice(extra);
        let detector = shipped();
        if sensor == "camera" {
            args.extend_from_slice(&["--detector", &detector]);
        }
        serde_json::from_str(&tfdqn_ok(&args)).unwrap()
    };
    let truth = eval("truth", &[]);
    let camera = eval("camera", &[]);
    assert!(
        truth.get("sensor").is_none(),
        "a truth run's JSON is as before"
    );
    assert_eq!(camera["sensor"], "camera");
    let (t, c) = (
        truth["avg_visible_steps"].as_f64().unwrap(),
        camera["avg_visible_steps"].as_f64().unwrap(),
    );
    // The detector's misses cost a little; a broken camera path (no
    // detections, or detections in the wrong place) loses most of it.
    assert!(c >= 0.8 * t && c > 100.0, "camera {c} against truth {t}");
    // The same seed flies the same episodes on the camera too.
    assert_eq!(eval("camera", &[]), camera);
    // Look-alike traffic is the camera's; the truth has no frames.
    let busy = eval("camera", &["--traffic", "12"]);
    assert_eq!(busy["traffic"], 12);
    check_err(
        &[
            "eval",
            "--scenario",
            "paper-n3",
            "--policy",
            "greedy",
            "--traffic",
            "3",
        ],
        &["--traffic", "--sensor camera"],
    );
    let policy = repo_path("policies/paper-n3.tfdqn");
    check_err(
        &[
            "eval",
            "--scenario",
            "paper-n3",
            "--policy",
            "greedy",
            "--sensor",
            "camera",
            "--detector",
            s(&policy),
        ],
        &["not a tfdqn detector blob"],
    );
}
