//! The reference MAVLink implementation, pymavlink, against `tfdqn sitl
//! vehicle`: heartbeat, telemetry, fence download, an unsupported command,
//! arming, takeoff, offboard (refused before setpoints stream, then
//! accepted) and a move by setpoints. `tests/pymavlink/peer.py` does the
//! talking; each of its steps is checked here. And the other way round,
//! `tfdqn sitl firmware` flying autopilots written in pymavlink
//! (`autopilot.py`: a foreign PX4 and ArduPilot; `pilot.py`: a PX4 whose
//! pilot takes over). MAVLink 2 signing against
//! pymavlink's own, for the firmware (`autopilot.py` with a key) and for
//! the vehicle (`signed_gcs.py`: a ground station with the key and a
//! stranger without it).

mod common;

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};

use common::{python, repo_path, vehicle, Killed, TFDQN};

#[test]
fn pymavlink_flies_the_sitl_vehicle() {
    let py = python("pymavlink");
    let (_vehicle, addr, _lines) = vehicle(&["--rate", "10", "--speed", "4", "--max-s", "60"]);

    let out = Command::new(py)
        .arg(repo_path("tests/pymavlink/peer.py"))
        .arg(&addr)
        .output()
        .expect("python runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let steps: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("bad line {l:?}: {e}")))
        .collect();
    let names: Vec<&str> = steps.iter().filter_map(|s| s["step"].as_str()).collect();
    for s in &steps {
        assert_eq!(
            s["ok"],
            true,
            "pymavlink step failed: {s}\nstderr: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    assert_eq!(
        names,
        [
            "heartbeat",
            "telemetry",
            "fence",
            "unsupported_command",
            "arm",
            "takeoff",
            "offboard",
            "move"
        ],
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success());
    let heartbeat = &steps[0]["detail"];
    assert_eq!(
        heartbeat["protocol"], 2,
        "pymavlink decoded MAVLink 2 frames"
    );
    // paper-n3's three buildings, as the vehicle's scenario file has them:
    // to a ground station (pymavlink says MAV_TYPE_GCS) in latitude and
    // longitude (MAV_FRAME_GLOBAL_RELATIVE_ALT, height above home in z),
    // placed about PX4 SITL's default origin.
    let origin = runtime::link::wire::geo::Origin {
        lat_e7: 473_977_420,
        lon_e7: 85_455_940,
    };
    let circles = steps[2]["detail"]["circles"].as_array().unwrap();
    let got: Vec<(f64, f64, f64, f64)> = circles
        .iter()
        .map(|c| {
            let f = |k: &str| c[k].as_f64().unwrap();
            assert_eq!(f("frame"), 3.0, "MAV_FRAME_GLOBAL_RELATIVE_ALT: {c}");
            let [north, east] = origin.offset_m(f("x") as i32, f("y") as i32);
            // To the centimetre: the wire's 10^-7 degree grid.
            let cm = |m: f64| (m * 100.0).round() / 100.0;
            (cm(east), cm(north), f("radius_m"), f("z"))
        })
        .collect();
    assert_eq!(
        got,
        [
            (50.0, 50.0, 5.0, 45.0),
            (20.0, 75.0, 6.0, 25.0),
            (80.0, 25.0, 8.0, 15.0)
        ]
    );
}

/// Runs `autopilot.py FLAVOUR` (a foreign autopilot in pymavlink) against
/// `tfdqn sitl firmware` and returns its summary of what the firmware did.
fn fly_foreign_autopilot(
    py: &std::path::Path,
    flavour: &str,
    signing_key: Option<&std::path::Path>,
) -> serde_json::Value {
    let key_hex = signing_key.map(|p| std::fs::read_to_string(p).unwrap());
    let mut script = vec![repo_path("tests/pymavlink/autopilot.py").into_os_string()];
    script.extend([flavour, "14"].map(Into::into));
    script.extend(key_hex.map(Into::into));
    let mut firmware = Vec::new();
    if let Some(key) = signing_key {
        firmware.extend(["--signing-key-file".into(), key.as_os_str().to_owned()]);
    }
    fly_firmware_against(py, &script, &firmware)
}

/// Starts the pymavlink peer `script` (its path and arguments), which
/// binds a UDP port and prints `listening PORT` first: the peer (killed
/// when dropped), the rest of its standard output, and the port.
fn listening_peer(
    py: &std::path::Path,
    script: &[std::ffi::OsString],
    stderr: Stdio,
) -> (
    Killed,
    std::io::Lines<BufReader<std::process::ChildStdout>>,
    String,
) {
    let mut child = Command::new(py)
        .args(script)
        .stdout(Stdio::piped())
        .stderr(stderr)
        .spawn()
        .expect("python runs");
    let stdout = child.stdout.take().expect("piped stdout");
    // Killed from here on, whatever the first line says.
    let peer = Killed(child);
    let mut lines = BufReader::new(stdout).lines();
    let first = lines.next().expect("a first line").expect("utf-8");
    let port = first
        .strip_prefix("listening ")
        .unwrap_or_else(|| panic!("no port in {first:?}"))
        .trim()
        .to_owned();
    (peer, lines, port)
}

/// Runs the pymavlink autopilot `script` (its path and arguments), then
/// `tfdqn sitl firmware` (flying paper-n3's blob, with `firmware_args`)
/// against the port it prints, and returns the JSON summary it prints last.
fn fly_firmware_against(
    py: &std::path::Path,
    script: &[std::ffi::OsString],
    firmware_args: &[std::ffi::OsString],
) -> serde_json::Value {
    let name = script[0].to_string_lossy().into_owned();
    let (_autopilot, lines, port) = listening_peer(py, script, Stdio::piped());
    let firmware = Command::new(TFDQN)
        .args(["sitl", "firmware", "--policy"])
        .arg(repo_path("policies/paper-n3.tfdqn"))
        .args(["--connect", &format!("127.0.0.1:{port}"), "--max-s", "60"])
        .args(firmware_args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("tfdqn sitl firmware starts");
    let _firmware = Killed(firmware);
    let last = lines
        .map_while(Result::ok)
        .last()
        .unwrap_or_else(|| panic!("{name}: the autopilot printed no summary"));
    serde_json::from_str(&last).unwrap_or_else(|e| panic!("{name}: bad summary {last:?}: {e}"))
}

/// A pilot takes over a PX4 (pymavlink, in real time) from the firmware:
/// LAND and RTL with no failsafe are obeyed (no offboard request while the
/// pilot is in command, though the firmware streams holds), a failsafe is
/// taken back, and the pilot's OFFBOARD hands the vehicle back. Before,
/// the firmware asked for offboard again and again while the pilot landed.
#[test]
fn a_pilots_land_and_rtl_are_obeyed_and_a_failsafe_is_taken_back() {
    let py = python("pymavlink");
    let script = [
        repo_path("tests/pymavlink/pilot.py").into_os_string(),
        "50".into(),
    ];
    let s = fly_firmware_against(&py, &script, &[]);
    assert_eq!(s["finished"], true, "every stage was flown: {s}");
    assert_eq!(s["requests_after_land"], 0, "{s}");
    assert_eq!(s["requests_after_rtl"], 0, "{s}");
    assert!(s["setpoints_while_landing"].as_u64().unwrap() > 0, "{s}");
    assert_eq!(s["retaken_after_failsafe"], true, "{s}");
}

/// A PX4 and an ArduPilot written apart from the project (no `TRK_*`
/// parameters, a global fence, 30 Hz telemetry, a skewed camera, a NaN
/// position, a reboot in flight): the firmware flies both, with the right
/// mode for each, never an invalid or out-of-fence setpoint, one decision a
/// tick, and sets up again after the reboot.
#[test]
fn the_firmware_flies_foreign_px4_and_ardupilot_autopilots() {
    let py = python("pymavlink");
    let flights: Vec<(&str, serde_json::Value)> = std::thread::scope(|s| {
        let runs: Vec<_> = ["px4", "ardupilot"]
            .into_iter()
            .map(|f| {
                let py = &py;
                s.spawn(move || (f, fly_foreign_autopilot(py, f, None)))
            })
            .collect();
        runs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for (flavour, s) in flights {
        let wanted = if flavour == "px4" { 6.0 } else { 4.0 };
        let n = |k: &str| {
            s[k].as_f64()
                .unwrap_or_else(|| panic!("{flavour}: no {k} in {s}"))
        };
        assert!(n("setpoints") > 100.0, "{flavour}: {s}");
        assert_eq!(
            n("bad_setpoints"),
            0.0,
            "{flavour}: a setpoint outside the fence or band: {s}"
        );
        assert!(
            n("home_requested") >= 1.0,
            "{flavour}: the global fence needs home: {s}"
        );
        assert!(
            n("fence_acks") >= 2.0,
            "{flavour}: a fence before and after the reboot: {s}"
        );
        assert!(
            n("arms_after_reboot") >= 1.0,
            "{flavour}: set up again after the reboot: {s}"
        );
        for mode in s["mode_requests"].as_array().unwrap() {
            assert_eq!(
                mode[1].as_f64(),
                Some(wanted),
                "{flavour}: mode {mode} asked for: {s}"
            );
        }
        // 30 Hz telemetry, one decision per 100 ms tick.
        let hz = n("decisions_before_reboot") / n("tracking_s_before_reboot");
        assert!(
            (7.0..=12.0).contains(&hz),
            "{flavour}: {hz:.1} decisions/s: {s}"
        );
        assert!(n("max_step_m") <= 12.0, "{flavour}: {s}");
    }
}

/// MAVLink 2 signing against pymavlink's own: the firmware signs every frame
/// with the key in its file and pymavlink verifies them; pymavlink signs
/// its frames and the firmware flies from them (it drops unsigned ones).
#[test]
fn signed_mavlink_verifies_both_ways_against_pymavlink() {
    let py = python("pymavlink");
    let key = common::scratch_dir("pymavlink-signing").join("signing.key");
    std::fs::write(&key, "3c".repeat(32)).unwrap();
    let s = fly_foreign_autopilot(&py, "px4", Some(&key));
    let n = |k: &str| {
        s["signing"][k]
            .as_f64()
            .unwrap_or_else(|| panic!("no signing.{k} in {s}"))
    };
    // The firmware's first heartbeat goes out before it has heard a signed
    // frame, stamped with its own clock's start: more than a minute older
    // than pymavlink's clock, which refuses it as a stale new stream. From
    // the vehicle's first frame on, the firmware's timestamps follow it.
    assert!(n("good") > 100.0, "{s}");
    assert!(n("bad") <= 1.0, "{s}");
    assert_eq!(n("unsigned"), 0.0, "{s}");
    // And the flight went on from signed frames only.
    assert!(s["fence_acks"].as_f64().unwrap() >= 1.0, "{s}");
    assert!(s["arms"].as_f64().unwrap() >= 1.0, "{s}");
}

/// A signed `sitl vehicle` against pymavlink (`tests/pymavlink/signed_gcs.py`):
/// a ground station with the key verifies the vehicle's greeting heartbeat
/// (stamped from its wall-clock epoch, which pymavlink holds to its own
/// clock) and arms it by a signed command; a stranger without the key, on
/// its own socket, sends a heartbeat, a command, a parameter, a setpoint
/// and a mode, and is neither answered nor obeyed.
#[test]
fn a_signed_vehicle_refuses_a_stranger_and_verifies_against_pymavlink() {
    let py = python("pymavlink");
    let dir = common::scratch_dir("pymavlink-signed-vehicle");
    let key_hex = "3c".repeat(32);
    let key = dir.join("signing.key");
    std::fs::write(&key, &key_hex).unwrap();
    let json = dir.join("vehicle.json");
    let script = [
        repo_path("tests/pymavlink/signed_gcs.py").into_os_string(),
        key_hex.clone().into(),
    ];
    let (_gcs, lines, port) = listening_peer(&py, &script, Stdio::inherit());
    let (mut vehicle, _addr, _vehicle_lines) = vehicle(&[
        "--remote",
        &format!("127.0.0.1:{port}"),
        "--signing-key-file",
        key.to_str().unwrap(),
        "--max-s",
        "60",
        "--json",
        json.to_str().unwrap(),
    ]);
    let last = lines
        .map_while(Result::ok)
        .last()
        .expect("the ground station's summary");
    let s: serde_json::Value =
        serde_json::from_str(&last).unwrap_or_else(|e| panic!("bad summary {last:?}: {e}"));
    assert_eq!(s["heartbeat_signed"], true, "{s}");
    assert_eq!(
        s["param_after_stranger"], 1.0,
        "COM_OF_LOSS_T unchanged: {s}"
    );
    assert_eq!(
        s["stranger_received"], 0,
        "not one frame to the stranger: {s}"
    );
    assert_eq!(s["signed_arm"], 0, "MAV_RESULT_ACCEPTED: {s}");
    assert_eq!(s["signed_arm_ack_signed"], true, "{s}");
    assert_eq!(s["signing"]["bad"], 0, "{s}");
    assert_eq!(s["signing"]["refused"], 0, "nothing unsigned: {s}");
    assert!(s["signing"]["good"].as_u64().unwrap() >= 3, "{s}");

    // SIGTERM: the vehicle stops and writes its counters.
    let kill = Command::new("kill")
        .arg("-TERM")
        .arg(vehicle.0.id().to_string())
        .status()
        .unwrap();
    assert!(kill.success());
    assert!(vehicle.0.wait().unwrap().success());
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    let v = &v["vehicle"];
    let rx = &v["received"];
    assert_eq!(rx["unsigned"], s["stranger_sent"], "{v}");
    assert_eq!(
        (&rx["bad_signatures"], &rx["replayed"]),
        (&0.into(), &0.into()),
        "{v}"
    );
    assert_eq!(v["commands_accepted"], 1, "the signed arm only: {v}");
    assert_eq!(
        (&v["params_set"], &v["setpoints"]),
        (&0.into(), &0.into()),
        "{v}"
    );
    assert_eq!(
        v["peers_registered"], 0,
        "the ground station was the remote: {v}"
    );
}
