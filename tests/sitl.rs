//! `tfdqn sitl run` over real loopback UDP against `tfdqn eval`: in lockstep
//! the metrics are exactly the same, field for field.

mod common;

use std::io::{BufRead, BufReader, Read};
use std::process::{Command, Stdio};

use common::{check_err, repo_path, scratch_dir, tfdqn_ok, TFDQN};
use serde_json::Value;

fn json(args: &[&str]) -> Value {
    serde_json::from_str(&tfdqn_ok(args)).expect("JSON on stdout")
}

fn policy() -> String {
    repo_path("policies/paper-n3.tfdqn")
        .to_str()
        .unwrap()
        .to_owned()
}

#[test]
fn lockstep_sitl_gives_exactly_eval_s_metrics() {
    let policy = policy();
    // The network alone too: the switch reaches the firmware's agent. The
    // belief-guided sweep: the road map flashed beside the blob. And the
    // multicopter: in wind with an estimate error and a late camera at
    // 10 Hz, and paper-n5-multicopter's own (4 Hz): the firmware's setpoint
    // and feed-forward are the ones `eval` flies.
    // A blob on observation contract v2 reads its own motion, which the
    // firmware measures from telemetry, and the belief on the road map it
    // flies with in flash.
    let v2 = repo_path("policies/experiments/paper-n5-multicopter-v2.tfdqn");
    let v2 = v2.to_str().unwrap();
    for (policy, scenario, seed, search, dynamics) in [
        (policy.as_str(), "paper-n3", "5", None, None),
        (&policy, "paper-n5", "9", None, None),
        (&policy, "paper-n3", "5", Some("--no-sweep"), None),
        (&policy, "paper-n5", "9", Some("--belief-sweep"), None),
        (&policy, "paper-n5", "9", None, Some("windy")),
        (&policy, "paper-n5-multicopter", "3", None, None),
        (v2, "paper-n5-multicopter", "3", None, None),
        (v2, "paper-n5", "9", None, Some("windy")),
    ] {
        let sweep = search != Some("--no-sweep");
        let mut common = vec![
            "--scenario",
            scenario,
            "--policy",
            policy,
            "--episodes",
            "4",
            "--seed",
            seed,
            "--json",
            "-",
        ];
        common.extend(search);
        if let Some(d) = dynamics {
            common.extend(["--dynamics", d]);
        }
        let eval = json(&[&["eval", "--quiet"][..], &common[..]].concat());
        let sitl = json(&[&["sitl", "run", "--lockstep"][..], &common[..]].concat());
        assert_eq!(eval["sweep"], sweep);
        if policy == v2 {
            assert_eq!(eval["search"], "belief", "a v2 blob searches its belief");
        }
        let want = if scenario.ends_with("multicopter") || dynamics.is_some() {
            "multicopter"
        } else {
            "discrete"
        };
        assert_eq!(eval["dynamics"], want, "{scenario}");
        let eval = eval.as_object().unwrap();
        for (key, want) in eval {
            assert_eq!(&sitl[key], want, "{scenario}, {search:?}: field `{key}`");
        }
        let link = &sitl["sitl"];
        let ticks = link["ticks"].as_u64().unwrap();
        assert!(
            ticks > 0 && link["firmware"]["decisions"].as_u64().unwrap() == ticks,
            "one decision per tick: {link}"
        );
        assert_eq!(link["crc_errors"], 0);
        assert_eq!(link["dropped"], 0);
        assert_eq!(link["failsafe_events"], 0);
        assert!(link["frames_sent"].as_u64().unwrap() > 4 * 500 * 2);
    }
}

/// With a camera on board the vehicle sends each tick's frame over
/// MAVLink's image transmission protocol and the firmware finds the
/// target in it: the detector, the association among look-alike cars and
/// the road map's belief on the firmware give exactly what `eval --sensor
/// camera` gives (which flies the same belief-guided sweep).
#[test]
fn lockstep_sitl_with_the_camera_on_board_gives_eval_s_metrics() {
    let policy = repo_path("policies/general.tfdqn");
    let detector = repo_path("policies/detector.tfdet");
    let common = [
        "--scenario",
        "paper-n3",
        "--policy",
        policy.to_str().unwrap(),
        "--detector",
        detector.to_str().unwrap(),
        "--episodes",
        "2",
        "--seed",
        "11",
        "--sensor",
        "camera",
        "--traffic",
        "4",
        "--json",
        "-",
    ];
    let eval = json(&[&["eval", "--quiet", "--belief-sweep"][..], &common[..]].concat());
    let sitl = json(&[&["sitl", "run", "--lockstep"][..], &common[..]].concat());
    assert_eq!(eval["sensor"], "camera");
    for (key, want) in eval.as_object().unwrap() {
        assert_eq!(&sitl[key], want, "field `{key}`");
    }
    let link = &sitl["sitl"];
    let ticks = link["ticks"].as_u64().unwrap();
    let images = &link["firmware"]["images"];
    // Every decided tick's frame came whole and was looked at.
    assert!(ticks > 0 && link["firmware"]["decisions"].as_u64().unwrap() == ticks);
    assert!(images["whole"].as_u64().unwrap() >= ticks, "{images}");
    assert_eq!(images["missing"], 0, "{images}");
    assert_eq!(images["refused"], 0, "{images}");
    assert!(link["vehicle"]["frames_to_firmware"].as_u64().unwrap() >= ticks);
    // A 96-pixel frame is 37 packets of 253 bytes a tick.
    assert!(link["bytes_to_firmware_per_tick"].as_f64().unwrap() > 37.0 * 253.0);
}

#[test]
fn bench_sitl_prints_a_figure() {
    let v = json(&["bench", "sitl", "--episodes", "1", "--json", "-"]);
    for (run, dynamics) in v["runs"]
        .as_array()
        .unwrap()
        .iter()
        .zip(["discrete", "multicopter"])
    {
        assert_eq!(run["dynamics"], dynamics);
        assert_eq!(run["ticks"], 500, "{run}");
        assert!(run["ticks_per_s"].as_f64().unwrap() > 0.0);
    }
    assert_eq!(v["multicopter_ticks_per_s"], v["runs"][1]["ticks_per_s"]);
}

#[test]
fn sitl_refuses_what_it_cannot_fly() {
    let policy = policy();
    check_err(
        &[
            "sitl",
            "run",
            "--scenario",
            "paper-n3",
            "--policy",
            "greedy",
            "--episodes",
            "1",
        ],
        &[".tfdqn"],
    );
    check_err(
        &[
            "sitl",
            "run",
            "--scenario",
            "paper-n3",
            "--policy",
            &policy,
            "--loss",
            "1.5",
        ],
        &["probability"],
    );
    // A camera on board: not behind a late camera; look-alike traffic only
    // in the camera's frames.
    let detector = repo_path("policies/detector.tfdet");
    let camera = [
        "sitl",
        "run",
        "--scenario",
        "paper-n5",
        "--policy",
        &policy,
        "--episodes",
        "1",
        "--detector",
        detector.to_str().unwrap(),
        "--sensor",
        "camera",
    ];
    check_err(
        &[&camera[..], &["--dynamics", "windy"]].concat(),
        &["--sensor camera", "ticks late"],
    );
    check_err(
        &[&camera[..10], &["--traffic", "3"]].concat(),
        &["--traffic", "--sensor camera"],
    );
    // A family drawing its roads per episode has no one map to flash.
    check_err(
        &[
            "sitl",
            "run",
            "--scenario",
            "city-family",
            "--policy",
            &policy,
            "--episodes",
            "3",
            "--belief-sweep",
        ],
        &["--belief-sweep", "episode", "roads per episode", "one area"],
    );
    check_err(
        &[
            "sitl",
            "firmware",
            "--policy",
            &policy,
            "--roads",
            "city-family",
            "--max-s",
            "1",
        ],
        &["--roads city-family", "roads per episode"],
    );
    // A scenario whose multicopter decides at 4 Hz, ticked at 10 Hz.
    check_err(
        &[
            "sitl",
            "vehicle",
            "--scenario",
            "paper-n5-multicopter",
            "--rate",
            "10",
        ],
        &["tick_ms", "250", "100"],
    );
    check_err(
        &[
            "eval",
            "--scenario",
            "paper-n3",
            "--policy",
            "greedy",
            "--dynamics",
            "rocket",
        ],
        &["rocket"],
    );
}

/// Under a multicopter the oracle flies the hop that bounds it, and on
/// each episode sees at least what every flight through the dynamics
/// sees: the baselines, the belief planner (flown through the dynamics
/// too) and the blob trained there.
#[test]
fn under_a_multicopter_the_oracle_is_the_hop_bound_above_every_flight() {
    let eval = |policy: &str| {
        json(&[
            "eval",
            "--scenario",
            "paper-n5-multicopter",
            "--policy",
            policy,
            "--episodes",
            "3",
            "--seed",
            "4",
            "--quiet",
            "--json",
            "-",
        ])
    };
    let bound = eval("oracle");
    assert_eq!(bound["dynamics"], "hop-bound");
    // sqrt(2) x 12 m/s x 0.25 s.
    let step = bound["hop_bound_step_m"].as_f64().unwrap();
    assert!((step - 4.2426).abs() < 1e-3, "{step}");
    let ceiling = bound["per_episode"]["visible_steps"]
        .as_array()
        .unwrap()
        .clone();
    let blob = repo_path("policies/experiments/paper-n5-multicopter.tfdqn");
    for policy in ["greedy", "lookahead", "belief", blob.to_str().unwrap()] {
        let flown = eval(policy);
        assert_eq!(flown["dynamics"], "multicopter", "{policy}");
        let seen = flown["per_episode"]["visible_steps"].as_array().unwrap();
        for (k, (s, c)) in seen.iter().zip(&ceiling).enumerate() {
            assert!(
                s.as_u64() <= c.as_u64(),
                "{policy}, episode {k}: {s} over {c}"
            );
        }
    }
}

/// `--firmware qemu` without the image, or without QEMU, says which is
/// missing and how to get it, instead of hanging or flying on the host.
#[test]
fn sitl_on_qemu_names_what_is_missing() {
    let policy = policy();
    let run = |extra: &[&str], expected: &[&str]| {
        let mut args = vec![
            "sitl",
            "run",
            "--scenario",
            "paper-n3",
            "--policy",
            &policy,
            "--episodes",
            "1",
            "--firmware",
            "qemu",
            "--max-s",
            "30",
        ];
        args.extend_from_slice(extra);
        check_err(&args, expected);
    };
    run(
        &["--qemu-image", "/nonexistent/tfdqn-mcu-firmware"],
        &["/nonexistent/tfdqn-mcu-firmware", "runtime/mcu/check.sh"],
    );
    // Any existing file passes the image check; the missing QEMU is named.
    run(
        &[
            "--qemu-image",
            &policy,
            "--qemu",
            "/nonexistent/qemu-system-arm",
        ],
        &[
            "/nonexistent/qemu-system-arm",
            "apt-get install qemu-system-arm",
        ],
    );
}

/// A signing key file that is not a key is refused, naming the file and
/// what a key is, before anything flies: by either half and by both.
#[test]
fn a_signing_key_file_that_is_not_a_key_is_refused() {
    let policy = policy();
    let bad = common::scratch_dir("sitl-signing").join("short.key");
    std::fs::write(&bad, "abcd").unwrap();
    let bad = bad.to_str().unwrap();
    for args in [
        &["sitl", "firmware", "--policy", &policy][..],
        &[
            "sitl",
            "vehicle",
            "--scenario",
            "paper-n3",
            "--listen",
            "127.0.0.1:0",
        ],
        &["sitl", "run", "--scenario", "paper-n3", "--policy", &policy],
    ] {
        check_err(
            &[args, &["--signing-key-file", bad]].concat(),
            &["short.key", "32 bytes, or 64 hex digits"],
        );
    }
}

/// `sitl run --signing-key-file` signs and verifies both halves: the
/// lockstep episodes are the unsigned run's, field for field, and neither
/// half refused a frame (each refuses every unsigned one).
#[test]
fn signed_lockstep_sitl_flies_exactly_the_unsigned_episodes() {
    let policy = policy();
    let key = scratch_dir("sitl-signed").join("signing.key");
    std::fs::write(&key, "3c".repeat(32)).unwrap();
    let run = [
        "sitl",
        "run",
        "--scenario",
        "paper-n3",
        "--policy",
        policy.as_str(),
        "--episodes",
        "2",
        "--seed",
        "5",
        "--json",
        "-",
    ];
    let plain = json(&run);
    let signed = json(&[&run[..], &["--signing-key-file", key.to_str().unwrap()]].concat());
    for (field, want) in plain.as_object().unwrap() {
        if field != "sitl" {
            assert_eq!(&signed[field], want, "field `{field}`");
        }
    }
    let (plain, link) = (&plain["sitl"], &signed["sitl"]);
    assert_eq!(
        (&plain["signed"], &link["signed"]),
        (&false.into(), &true.into())
    );
    assert_eq!(link["ticks"], plain["ticks"]);
    for side in ["vehicle", "firmware"] {
        let rx = &link[side]["received"];
        for refused in ["unsigned", "bad_signatures", "replayed", "dropped"] {
            assert_eq!(rx[refused], 0, "{side}: {refused}: {rx}");
        }
        assert!(rx["frames"].as_u64().unwrap() > 1000, "{side}: {rx}");
    }
}

/// SIGTERM and SIGHUP end `sitl vehicle` as Ctrl-C does: it stops, says
/// so, and writes its JSON ("however it ends"; issue 34: neither did).
#[test]
fn sitl_vehicle_writes_its_json_on_sigterm_and_sighup() {
    for signal in ["TERM", "HUP"] {
        let dir = scratch_dir(&format!("vehicle-sig{signal}"));
        let json = dir.join("vehicle.json");
        let mut child = Command::new(TFDQN)
            .args([
                "sitl",
                "vehicle",
                "--scenario",
                "paper-n3",
                "--listen",
                "127.0.0.1:0",
            ])
            .args(["--max-s", "300", "--json"])
            .arg(&json)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // The first line comes after the handler is installed.
        let mut out = BufReader::new(child.stdout.take().unwrap());
        let mut first = String::new();
        out.read_line(&mut first).unwrap();
        assert!(first.starts_with("tfdqn sitl vehicle"), "{first}");
        let kill = Command::new("kill")
            .arg(format!("-{signal}"))
            .arg(child.id().to_string())
            .status()
            .unwrap();
        assert!(kill.success());
        let mut rest = String::new();
        out.read_to_string(&mut rest).unwrap();
        let status = child.wait().unwrap();
        let mut err = String::new();
        child
            .stderr
            .take()
            .unwrap()
            .read_to_string(&mut err)
            .unwrap();
        assert!(status.success(), "SIG{signal}: {status}\n{rest}\n{err}");
        let v: Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
        assert_eq!(v["ended"], "interrupted", "SIG{signal}: {v}");
    }
}

/// The camera on board as two processes, as a PX4 and a companion
/// computer would run: `sitl vehicle --sensor camera` sends its frames,
/// `sitl firmware --detector` detects in them, and the episode is `eval
/// --sensor camera --belief-sweep`'s.
#[test]
fn sitl_vehicle_and_firmware_fly_the_camera_as_two_processes() {
    let dir = scratch_dir("sitl-camera-two");
    let json_file = dir.join("vehicle.json");
    let (policy, detector) = (
        repo_path("policies/general.tfdqn"),
        repo_path("policies/detector.tfdet"),
    );
    let mut vehicle = Command::new(TFDQN)
        .args([
            "sitl",
            "vehicle",
            "--scenario",
            "paper-n3",
            "--listen",
            "127.0.0.1:0",
        ])
        .args([
            "--episodes",
            "1",
            "--seed",
            "8",
            "--lockstep",
            "--max-s",
            "300",
        ])
        .args(["--sensor", "camera", "--traffic", "3", "--json"])
        .arg(&json_file)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let mut out = BufReader::new(vehicle.stdout.take().unwrap());
    let mut first = String::new();
    out.read_line(&mut first).unwrap();
    let addr = first
        .split("on udp ")
        .nth(1)
        .and_then(|rest| rest.split(' ').next())
        .unwrap_or_else(|| panic!("no address in {first:?}"))
        .to_owned();
    let firmware = Command::new(TFDQN)
        .args(["sitl", "firmware", "--policy"])
        .arg(&policy)
        .args(["--connect", &addr, "--roads", "paper-n3", "--traffic", "3"])
        .args(["--max-s", "300", "--detector"])
        .arg(&detector)
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&firmware.stdout);
    assert!(firmware.status.success(), "{said}");
    assert!(said.contains("camera on board"), "{said}");
    let mut rest = String::new();
    out.read_to_string(&mut rest).unwrap();
    assert!(vehicle.wait().unwrap().success(), "{rest}");
    let flown: Value = serde_json::from_slice(&std::fs::read(&json_file).unwrap()).unwrap();
    let eval = json(&[
        "eval",
        "--quiet",
        "--belief-sweep",
        "--scenario",
        "paper-n3",
        "--policy",
        policy.to_str().unwrap(),
        "--detector",
        detector.to_str().unwrap(),
        "--episodes",
        "1",
        "--seed",
        "8",
        "--sensor",
        "camera",
        "--traffic",
        "3",
        "--json",
        "-",
    ]);
    let episode = &flown["episodes"][0];
    assert_eq!(
        episode["visible_steps"],
        eval["per_episode"]["visible_steps"][0]
    );
    assert_eq!(
        episode["longest_loss"],
        eval["per_episode"]["longest_loss"][0]
    );
    assert!(flown["vehicle"]["frames_to_firmware"].as_u64().unwrap() >= 500);
}
