//! The hostile-input suite: what a careless or malicious user can hand the
//! CLI (special files for inputs and outputs, huge counts, crafted blobs
//! with valid CRCs, impossible scenarios) is a clear error and a non-zero
//! exit, or works, and never a panic, a hang or a replaced special file.
//!
//! Scenario validation has its own cases in `world/tests/world.rs`, blob
//! loading one case per `LoadError` in `runtime/tests/load_errors.rs`, and
//! interrupted runs theirs in `trainer/src/run.rs` (`resume_is_exact`) and
//! `tests/train.rs`; this file drives the binary end to end.

mod common;

use std::os::unix::fs::{FileTypeExt as _, PermissionsExt as _};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::{check_err, repo_path, scratch_dir, tfdqn_ok, TFDQN};
use runtime::format::{Body, Layer};
use runtime::host::rewrite;
use runtime::RawBlob;

fn mkfifo(path: &Path) {
    let made = Command::new("mkfifo").arg(path).status().unwrap();
    assert!(made.success(), "mkfifo {}", path.display());
}

/// Runs `tfdqn args`, failing the test if it is still running after
/// `limit` (it is killed first): a hang is a failure, not a stuck suite.
fn run_with_deadline(args: &[&str], limit: Duration) -> std::process::Output {
    let mut child = Command::new(TFDQN)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!("tfdqn {args:?} still running after {limit:?}: it hangs");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

#[test]
fn special_files_as_inputs_are_refused_without_hanging() {
    let dir = scratch_dir("hostile-inputs");
    let fifo = dir.join("input.fifo");
    mkfifo(&fifo);
    // The same FIFO under each name an input can have; opening one for
    // reading would wait for a writer forever.
    let named = |name: &str| {
        let link = dir.join(name);
        std::os::unix::fs::symlink(&fifo, &link).unwrap();
        link.display().to_string()
    };
    let (toml, blob, config, log) = (
        named("scenario.toml"),
        named("policy.tfdqn"),
        named("config.toml"),
        named("episode.json"),
    );
    let out = dir.join("run").display().to_string();
    let html = dir.join("page.html").display().to_string();
    let cases: [Vec<&str>; 5] = [
        vec!["eval", "--scenario", &toml, "--policy", "greedy"],
        vec!["eval", "--scenario", "paper-n3", "--policy", &blob],
        vec!["inspect", &blob],
        vec![
            "train",
            "--scenario",
            "paper-n3",
            "--out",
            &out,
            "--config",
            &config,
        ],
        vec!["replay", "--log", &log, "--out", &html],
    ];
    for args in &cases {
        let result = run_with_deadline(args, Duration::from_secs(30));
        let err = String::from_utf8_lossy(&result.stderr);
        assert_eq!(result.status.code(), Some(1), "tfdqn {args:?}: {err}");
        assert!(err.contains("not a regular file"), "tfdqn {args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    assert!(!Path::new(&out).exists(), "a refused run leaves no folder");
}

#[test]
fn outputs_onto_special_files_write_through_and_leave_them_alone() {
    let dir = scratch_dir("hostile-outputs");
    // A symlink to /dev/null: the JSON goes to the device, and neither the
    // link nor the device is replaced by a regular file (a rename would
    // replace the link; following it and renaming would replace /dev/null).
    let null_link = dir.join("null.json");
    std::os::unix::fs::symlink("/dev/null", &null_link).unwrap();
    let target = null_link.display().to_string();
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
        &target,
    ]);
    let link = std::fs::symlink_metadata(&null_link).unwrap().file_type();
    assert!(link.is_symlink(), "the link was replaced: {link:?}");
    let null = std::fs::metadata("/dev/null").unwrap().file_type();
    assert!(null.is_char_device(), "/dev/null is no longer a device");
    // An output that is a folder, or a dangling symlink into a missing one,
    // is an error naming it.
    let folder = dir.join("folder.json");
    std::fs::create_dir_all(&folder).unwrap();
    let dangling = dir.join("dangling.json");
    std::os::unix::fs::symlink(dir.join("missing/x.json"), &dangling).unwrap();
    for (path, name) in [(&folder, "folder.json"), (&dangling, "dangling.json")] {
        let p = path.display().to_string();
        check_err(
            &[
                "eval",
                "--scenario",
                "paper-n3",
                "--policy",
                "greedy",
                "--episodes",
                "1",
                "--quiet",
                "--json",
                &p,
            ],
            &[name],
        );
    }
    assert!(std::fs::metadata(&folder).unwrap().is_dir());

    // As the shell's `>` would: a FIFO with no reader is an error at once
    // (it blocked forever after all the work), a file nobody may write is
    // refused and kept, and a hard-linked file is written in place, so its
    // other name sees the new JSON (a rename split the two apart).
    fn eval_into(json: &str) -> [&str; 10] {
        [
            "eval",
            "--scenario",
            "paper-n3",
            "--policy",
            "greedy",
            "--episodes",
            "1",
            "--quiet",
            "--json",
            json,
        ]
    }
    let fifo = dir.join("alone.fifo");
    mkfifo(&fifo);
    let out = run_with_deadline(&eval_into(fifo.to_str().unwrap()), Duration::from_secs(60));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("no reader"), "{err}");
    let locked = dir.join("locked.json");
    std::fs::write(&locked, b"keep").unwrap();
    std::fs::set_permissions(&locked, std::fs::Permissions::from_mode(0o444)).unwrap();
    check_err(
        &eval_into(locked.to_str().unwrap()),
        &["locked.json", "write-protected"],
    );
    assert_eq!(std::fs::read(&locked).unwrap(), b"keep");
    let linked = dir.join("linked.json");
    let other = dir.join("other-name.json");
    std::fs::write(&linked, b"old").unwrap();
    std::fs::hard_link(&linked, &other).unwrap();
    tfdqn_ok(&eval_into(linked.to_str().unwrap()));
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(&other).unwrap()).unwrap();
    assert_eq!(json["episodes"], 1);
}

#[test]
fn counts_past_their_limits_are_refused_before_any_work() {
    let dir = scratch_dir("hostile-counts");
    let out = dir.join("run").display().to_string();
    let train = |extra: &[&str], expected: &[&str]| {
        let mut args = vec!["train", "--scenario", "paper-n3", "--out", &out, "--quiet"];
        args.extend_from_slice(extra);
        check_err(&args, expected);
        assert!(!Path::new(&out).exists(), "{extra:?} left a run folder");
    };
    train(
        &["--set", "calibration_states=1000000000000"],
        &["calibration_states", "1..=100000"],
    );
    train(
        &["--set", "eval_episodes=0"],
        &["eval_episodes", "1..=1000000"],
    );
    train(
        &["--set", "total_steps=100000000000"],
        &["total_steps", "1..=10000000000"],
    );
    train(&["--steps", "0"], &["--steps", "not in 1..=10000000000"]);
    // The paper's objective with the default clip would hide its reward.
    train(
        &["--set", "objective=\"paper\""],
        &["objective", "reward_clip = 0"],
    );
    train(&["--set", "objective=\"closest\""], &["objective"]);
    let run = repo_path("policies").display().to_string();
    let blob = dir.join("x.tfdqn").display().to_string();
    check_err(
        &["export", &run, "--out", &blob, "--calibration-states", "0"],
        &["--calibration-states", "not in 1..=100000"],
    );
    check_err(
        &["bench", "world", "--steps", "99999999999999"],
        &["--steps", "not in 1..=10000000000"],
    );
}

/// The shipped paper-n3 blob rewritten by `mutate`, with a valid CRC.
fn crafted(dir: &Path, name: &str, mutate: impl FnOnce(&mut Body<'_, Vec<Layer<'_>>>)) -> PathBuf {
    let bytes = std::fs::read(repo_path("policies/paper-n3.tfdqn")).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, rewrite(&RawBlob::parse(&bytes).unwrap(), mutate)).unwrap();
    path
}

#[test]
fn a_blob_that_failed_its_export_gate_is_flown_with_a_loud_warning() {
    let dir = scratch_dir("hostile-gate");
    let low = crafted(&dir, "low.tfdqn", |b| {
        b.metadata.gate.agreeing = b.metadata.gate.states * 9 / 10;
    });
    let low = low.display().to_string();
    let out = Command::new(TFDQN)
        .args(["eval", "--scenario", "paper-n3", "--policy", &low])
        .args(["--episodes", "1", "--quiet", "--json", "-"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("low.tfdqn FAILED its export gate"), "{err}");
    assert!(err.contains("90.00 % of 2000"), "{err}");
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["export_gate"]["passed"], false);
    assert_eq!(json["export_gate"]["agreement"], 0.9);
    let text = tfdqn_ok(&["inspect", &low]);
    assert!(text.contains("export gate: FAILED"), "{text}");
    // The shipped blob passed, and says so.
    let shipped = repo_path("policies/paper-n3.tfdqn").display().to_string();
    let text = tfdqn_ok(&["inspect", &shipped]);
    assert!(text.contains("export gate: passed (99.65 %"), "{text}");
    assert!(
        text.contains("envelope: 2 m moves, 8 levels 5-40 m"),
        "{text}"
    );
}

#[test]
fn crafted_blobs_with_valid_crcs_are_refused_by_name() {
    let dir = scratch_dir("hostile-blobs");
    let tiny_scale = crafted(&dir, "tiny-scale.tfdqn", |b| {
        let mut scales = b.input.scales.to_vec();
        scales[..4].copy_from_slice(&1e-45f32.to_le_bytes());
        b.input.scales = Box::leak(scales.into_boxed_slice());
    });
    let zero_mults = crafted(&dir, "zero-mults.tfdqn", |b| {
        let zeros = vec![0u8; b.layers[0].multipliers.len()];
        b.layers[0].multipliers = Box::leak(zeros.into_boxed_slice());
    });
    let bad_envelope = crafted(&dir, "envelope.tfdqn", |b| {
        b.metadata.envelope.vehicles[0].step_m = f32::INFINITY;
    });
    for (path, words) in [
        (&tiny_scale, &["input feature 0 scale 1e-45"][..]),
        (
            &zero_mults,
            &["layer 0 channel 0 multiplier and shift encode 0e0"][..],
        ),
        (&bad_envelope, &["envelope field `step_m`"][..]),
    ] {
        let p = path.display().to_string();
        let name = path.file_name().unwrap().to_str().unwrap();
        let mut expected = vec![name];
        expected.extend_from_slice(words);
        check_err(
            &["eval", "--scenario", "paper-n3", "--policy", &p, "--quiet"],
            &expected,
        );
        check_err(&["inspect", &p], &expected);
    }
}

#[test]
fn a_blob_trained_on_several_vehicles_flies_each_and_a_fleet_needs_all() {
    use runtime::format::{Footprint, TrainedVehicle};
    let dir = scratch_dir("hostile-fleet");
    let tall = TrainedVehicle {
        h_max_m: 50.0,
        n_levels: 10,
        footprint: Footprint::Disk as u8,
        ..TrainedVehicle::PAPER
    };
    // paper-n3's network with the paper's and urban-hard's vehicles.
    let two = crafted(&dir, "two.tfdqn", |b| {
        b.metadata.envelope.n_vehicles = 2;
        b.metadata.envelope.vehicles[1] = tall;
    });
    let two = two.display().to_string();
    for scenario in ["paper-n3", "urban-hard"] {
        let out = Command::new(TFDQN)
            .args(["eval", "--scenario", scenario, "--policy", &two])
            .args(["--episodes", "1", "--quiet", "--json", "-"])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{scenario}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(json["envelope"]["forced"].as_array().unwrap().len(), 0);
    }
    // city-fleet also flies authors-sim's vehicle, which neither is: the
    // error names that vehicle and its differences from the closest
    // (urban-hard's: the move and the levels, not the footprint).
    check_err(
        &[
            "eval",
            "--scenario",
            "city-fleet",
            "--policy",
            &two,
            "--quiet",
        ],
        &[
            "trained for another vehicle",
            "step_m: trained for 2, scenario city-fleet's vehicle \"authors-sim\" has 1",
            "n_levels: trained for 10, scenario city-fleet's vehicle \"authors-sim\" has 11",
        ],
    );
    // A SITL session is one airframe.
    for sub in ["run", "vehicle"] {
        let mut args = vec!["sitl", sub, "--scenario", "city-fleet"];
        if sub == "run" {
            args.extend(["--policy", &two]);
        }
        check_err(
            &args,
            &[
                "flies 3 vehicles (paper, urban-hard, authors-sim)",
                "one vehicle a session",
            ],
        );
    }
    let out = Command::new(TFDQN)
        .args(["inspect", &two, "--json", "-"])
        .output()
        .unwrap();
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let vehicles = json["envelope"]["vehicles"].as_array().unwrap();
    assert_eq!(vehicles.len(), 2);
    assert_eq!(vehicles[1]["h_max_m"], 50.0);
    assert_eq!(vehicles[1]["footprint"], "disk");
    let out = Command::new(TFDQN)
        .args(["inspect", &two])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("2 m moves, 8 levels 5-40 m, square footprint at 30 deg | 2 m moves, 10 levels 5-50 m, disk footprint"),
        "{text}"
    );
}

#[test]
fn a_blob_refuses_a_vehicle_outside_its_envelope_unless_forced() {
    let blob = repo_path("policies/paper-n3.tfdqn").display().to_string();
    // urban-hard's vehicle climbs to 50 m over 10 levels with a disk
    // footprint; paper-n3's blob was trained for 8 levels to 40 m, square.
    check_err(
        &[
            "eval",
            "--scenario",
            "urban-hard",
            "--policy",
            &blob,
            "--quiet",
        ],
        &[
            "trained for another vehicle",
            "h_max_m: trained for 40, scenario urban-hard has 50",
            "n_levels: trained for 8, scenario urban-hard has 10",
            "footprint: trained for square",
            "--force",
        ],
    );
    let out = Command::new(TFDQN)
        .args(["eval", "--scenario", "urban-hard", "--policy", &blob])
        .args(["--episodes", "1", "--quiet", "--force", "--json", "-"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--force: flying paper-n3.tfdqn outside"),
        "{err}"
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["envelope"]["forced"].as_array().unwrap().len(), 3);
    // Same vehicle, another world: a warning and `out_of_envelope`.
    let out = Command::new(TFDQN)
        .args(["eval", "--scenario", "paper-n7", "--policy", &blob])
        .args(["--episodes", "1", "--quiet", "--json", "-"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let soft = json["envelope"]["out_of_envelope"].as_array().unwrap();
    assert_eq!(soft.len(), 1, "{soft:?}");
    assert!(
        soft[0].as_str().unwrap().contains("7 buildings"),
        "{soft:?}"
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("outside its training envelope"));
}

/// Settings that could only ever time out are refused at once, and a
/// firmware that never reached a vehicle fails instead of exiting 0
/// (issue 34's `--loss 1` and `sitl firmware` cases).
#[test]
fn links_that_cannot_fly_are_refused_and_a_lonely_firmware_fails() {
    let blob = repo_path("policies/paper-n3.tfdqn");
    let blob = blob.to_str().unwrap();
    for flag in ["--loss", "--corrupt"] {
        check_err(
            &[
                "sitl",
                "run",
                "--scenario",
                "paper-n3",
                "--policy",
                blob,
                flag,
                "1",
            ],
            &[flag, "must be below 1", "nothing can fly"],
        );
    }
    // A socket that never answers: the firmware's heartbeats go nowhere.
    let silent = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let at = silent.local_addr().unwrap().to_string();
    check_err(
        &[
            "sitl",
            "firmware",
            "--policy",
            blob,
            "--connect",
            &at,
            "--max-s",
            "0.5",
        ],
        &["no vehicle answered", &at, "--max-s 0.5"],
    );
}
