//! Real ground-station software against `tfdqn sitl vehicle`: MAVSDK (the
//! native `mavsdk` binding) flies it in real time, MAVProxy lists and sets
//! parameters, downloads the fence and arms, and a hostile pymavlink ground
//! station beside the firmware's lockstep flight changes nothing the
//! firmware flies. The Python scripts in `tests/gcs/` do the talking
//! (installed by `tests/pymavlink/setup.sh`); each of their steps is
//! checked here, and a missing peer fails the test.

mod common;

use std::io::{BufRead, BufReader};
use std::net::UdpSocket;
use std::path::Path;
use std::process::{Command, Stdio};

use common::{python, repo_path, scratch_dir, vehicle, vehicle_on, Killed, TFDQN};

/// Runs `script ARGS` and returns its JSON steps, each checked `ok`, by name.
fn steps(py: &Path, script: &str, args: &[&str], expected: &[&str]) -> Vec<serde_json::Value> {
    let out = Command::new(py)
        .arg(repo_path(script))
        .args(args)
        .output()
        .expect("python runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let steps: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("bad line {l:?}: {e}")))
        .collect();
    for s in &steps {
        assert_eq!(
            s["ok"], true,
            "{script}: step failed: {s}\nstderr: {stderr}"
        );
    }
    let names: Vec<&str> = steps.iter().filter_map(|s| s["step"].as_str()).collect();
    assert_eq!(names, expected, "{script}: stderr: {stderr}");
    assert!(out.status.success(), "{script}: stderr: {stderr}");
    steps
}

/// A free UDP port on loopback (for a peer that listens).
fn free_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

#[test]
fn mavsdk_reads_the_vehicle_flies_it_in_offboard_and_lands() {
    let py = python("mavsdk");
    // MAVSDK listens (udpin); the vehicle sends to it first (--remote).
    let port = free_port().to_string();
    let (_vehicle, _addr, _lines) = vehicle(&[
        "--rate",
        "10",
        "--remote",
        &format!("127.0.0.1:{port}"),
        // `sitl vehicle`'s default episodes: many landings, as a
        // ground-station session has. A bound on a hung session, far above
        // the flight's own length (about 80 s of real time, the climbs and
        // descents included).
        "--max-s",
        "300",
    ]);
    let limit = world::dynamics::MulticopterSpec::default().xy_vel_max_m_s;
    let s = steps(
        &py,
        "tests/gcs/mavsdk_flight.py",
        &[&port, &limit.to_string()],
        &[
            "connect",
            "version",
            "position",
            "home",
            "attitude",
            "landed_state",
            "health",
            "battery",
            "param_int",
            "arm",
            "takeoff",
            "offboard",
            "fly_20m",
            "velocity",
            "acceleration",
            "position_velocity_acceleration",
            "goto",
            "land",
            "disarm",
            "second_flight",
        ],
    );
    // Flown, not teleported: 20 m at no more than 12 m/s, with the
    // acceleration and jerk limits, takes seconds and many samples.
    let fly = &s[12]["detail"];
    let moved = fly["moved_m"].as_f64().unwrap();
    assert!((moved - 20.0).abs() < 0.05, "{fly}");
    assert!(fly["moving_samples"].as_u64().unwrap() > 10, "{fly}");
    assert!(fly["s"].as_f64().unwrap() > 20.0 / limit, "{fly}");
}

#[test]
fn mavproxy_lists_and_sets_parameters_downloads_the_fence_and_arms() {
    let py = python("MAVProxy, mavsdk");
    let (_vehicle, addr, _lines) = vehicle(&["--rate", "10", "--max-s", "60"]);
    let work = scratch_dir("mavproxy");
    let s = steps(
        &py,
        "tests/gcs/mavproxy_session.py",
        &[&addr, work.to_str().unwrap()],
        &[
            "connect",
            "param_fetch",
            "param_list",
            "param_set",
            "param_set_read_only_refused",
            "fence_list",
            "mission_upload",
            "fence_upload",
            "arm",
            "body_frame_offboard",
        ],
    );
    // MAVFTP is refused at once: the parameters arrive without its timeouts.
    let fetch_s = s[1]["detail"]["s"].as_f64().unwrap();
    assert!(fetch_s < 8.0, "parameters took {fetch_s} s");
}

/// helsinki-south's window, as import-osm was given it, and a little more
/// (the arena is 402 m square, the box 400 x 401 m): the vehicle's
/// `--origin` is its south-west corner, so that the fence lies over
/// Helsinki.
const HELSINKI_SOUTH_BBOX: &str = "60.1649,24.9429,60.1687,24.9503";
const HELSINKI_SOUTH_ORIGIN: &str = "60.1650,24.9430,10";

/// helsinki-south's buildings, each one exclusion polygon of its fence.
fn helsinki_south_buildings() -> usize {
    world::Scenario::load("helsinki-south")
        .unwrap()
        .prisms
        .len()
}

/// A real city's fence in a ground station: MAVProxy lists helsinki-south's
/// 91 buildings as exclusion polygons over Helsinki.
#[test]
fn mavproxy_lists_a_real_citys_buildings_as_exclusion_polygons() {
    let py = python("MAVProxy");
    let args = [
        "--origin",
        HELSINKI_SOUTH_ORIGIN,
        "--rate",
        "10",
        "--max-s",
        "120",
    ];
    let (_vehicle, addr, _lines) = vehicle_on("helsinki-south", &args);
    let work = scratch_dir("mavproxy-city");
    let buildings = helsinki_south_buildings();
    let s = steps(
        &py,
        "tests/gcs/mavproxy_fence.py",
        &[
            &addr,
            work.to_str().unwrap(),
            HELSINKI_SOUTH_BBOX,
            &buildings.to_string(),
        ],
        &["connect", "fence_polygons"],
    );
    assert_eq!(s[1]["detail"]["polygons"], buildings, "{}", s[1]);
}

/// The same fence through MAVSDK's geofence plugin: the arena's inclusion
/// polygon and the 91 exclusion polygons.
#[test]
fn mavsdk_downloads_a_real_citys_buildings_as_exclusion_polygons() {
    let py = python("mavsdk");
    let port = free_port().to_string();
    let remote = format!("127.0.0.1:{port}");
    let args = [
        "--origin",
        HELSINKI_SOUTH_ORIGIN,
        "--rate",
        "10",
        "--remote",
        &remote,
        "--max-s",
        "120",
    ];
    let (_vehicle, _addr, _lines) = vehicle_on("helsinki-south", &args);
    let buildings = helsinki_south_buildings();
    let s = steps(
        &py,
        "tests/gcs/mavsdk_fence.py",
        &[&port, HELSINKI_SOUTH_BBOX, &buildings.to_string()],
        &["connect", "geofence"],
    );
    assert_eq!(s[1]["detail"]["exclusion"], buildings, "{}", s[1]);
}

/// One lockstep flight of the firmware (3 episodes of paper-n3), with or
/// without the hostile ground station beside it: the vehicle's episodes as
/// JSON, and the hostile peer's summary.
fn lockstep_flight(hostile: bool) -> (serde_json::Value, Option<serde_json::Value>) {
    let dir = scratch_dir(if hostile { "hostile" } else { "calm" });
    let json = dir.join("vehicle.json");
    let (mut vehicle, addr, _lines) = vehicle(&[
        "--episodes",
        "3",
        "--seed",
        "3",
        "--max-s",
        "60",
        "--json",
        json.to_str().unwrap(),
    ]);
    let gcs = hostile.then(|| {
        let py = python("pymavlink");
        let mut g = Killed(
            Command::new(py)
                .arg(repo_path("tests/gcs/hostile.py"))
                .args([&addr, "60"])
                .stdout(Stdio::piped())
                .stderr(Stdio::inherit())
                .spawn()
                .expect("python runs"),
        );
        // The ground station speaks first (the vehicle's clock starts
        // with it) and says so before the firmware is started.
        let mut lines = BufReader::new(g.0.stdout.take().unwrap()).lines();
        let ready = lines.next().and_then(Result::ok);
        assert_eq!(
            ready.as_deref(),
            Some("ready"),
            "the hostile peer did not start"
        );
        (g, lines)
    });
    let _firmware = Killed(
        Command::new(TFDQN)
            .args(["sitl", "firmware", "--policy"])
            .arg(repo_path("policies/paper-n3.tfdqn"))
            .args(["--connect", &addr, "--max-s", "60"])
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("tfdqn sitl firmware starts"),
    );
    let status = vehicle.0.wait().expect("the vehicle ends");
    assert!(status.success(), "the vehicle failed");
    let summary = gcs.map(|(_g, lines)| {
        let line = lines
            .map_while(Result::ok)
            .last()
            .expect("the hostile peer's summary");
        serde_json::from_str(&line).unwrap()
    });
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    (v, summary)
}

#[test]
fn a_hostile_ground_station_does_not_disturb_the_lockstep_flight() {
    let (calm, _) = lockstep_flight(false);
    let (stormy, hostile) = lockstep_flight(true);
    let hostile = hostile.unwrap();
    assert_eq!(calm["ended"], "done");
    assert_eq!(stormy["ended"], "done");
    assert_eq!(
        stormy["episodes"], calm["episodes"],
        "the episodes (visible steps and all) differ with a hostile ground station: {hostile}"
    );
    let v = &stormy["vehicle"];
    assert!(v["setpoints_foreign"].as_u64().unwrap() > 0, "{v}");
    // The tracker is visible: the vehicle forwards its broadcasts (as a
    // PX4 forwards its companion's) and reports the setpoint it flies.
    let seen = &hostile["tracker"];
    for what in ["heartbeats", "shield_reports", "position_targets"] {
        assert!(seen[what].as_u64().unwrap() > 0, "{what}: {seen}");
    }
    assert!(v["frames_forwarded"].as_u64().unwrap() > 0, "{v}");
    assert!(v["replies_limited"].as_u64().unwrap() > 0, "{v}");
    let (sent, got) = (
        hostile["sent"]["bytes"].as_f64().unwrap(),
        hostile["received"]["bytes"].as_f64().unwrap(),
    );
    eprintln!(
        "hostile ground station: {sent} bytes sent, {got} received ({:.2}x); vehicle: {} foreign setpoints, {} replies limited, {} setpoints rejected",
        got / sent,
        v["setpoints_foreign"],
        v["replies_limited"],
        v["setpoints_rejected"]
    );
}
