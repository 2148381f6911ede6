//! Processor in the loop: the firmware built for the Cortex-M4F, run in
//! QEMU's MPS2-AN386 and flying the vehicle over the board's UART, gives
//! exactly the episodes of the in-process evaluator, and refuses bad input
//! on the target as the host does.
//!
//! Needs `qemu-system-arm` and rustup's `thumbv7em-none-eabihf` target
//! (`.ci/run` installs both); the firmware image is built here, into the
//! same folder `runtime/mcu/check.sh` uses.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use std::time::Duration;

use firmware_sim::qemu::{self, Qemu};
use firmware_sim::{session, FaultConfig, Processor, SitlConfig};
use perception::{BlobPolicy, Search};
use runtime::link::{FirmwareConfig, Partition};
use runtime::PolicyBlob;
use world::eval::{eval_episode_seed, evaluate};
use world::{Scenario, World};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Builds the firmware image once per test run (a no-op when it is fresh).
fn machine() -> Qemu {
    static BUILT: OnceLock<Result<(), String>> = OnceLock::new();
    let built = BUILT.get_or_init(|| {
        let image = Qemu::default_image();
        let target_dir = image
            .ancestors()
            .nth(3)
            .expect("…/mcu/<triple>/release/<image>")
            .to_owned();
        let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
        let out = Command::new(cargo)
            .args([
                "build",
                "--release",
                "--quiet",
                "--bin",
                "tfdqn-mcu-firmware",
            ])
            .arg("--target-dir")
            .arg(&target_dir)
            .current_dir(repo().join("runtime/mcu"))
            .output()
            .map_err(|e| format!("cannot run cargo: {e}"))?;
        if out.status.success() {
            Ok(())
        } else {
            Err(format!(
                "building the Cortex-M4F firmware failed (is rustup's thumbv7em-none-eabihf target \
                 installed? `rustup target add thumbv7em-none-eabihf`):\n{}",
                String::from_utf8_lossy(&out.stderr)
            ))
        }
    });
    if let Err(e) = built {
        panic!("{e}");
    }
    Qemu::default()
}

fn shipped(name: &str) -> PolicyBlob {
    PolicyBlob::read(&repo().join("policies").join(name)).unwrap()
}

/// A shipped scenario cut to `t_max` ticks, so the test stays short.
fn short(name: &str, t_max: u32) -> Scenario {
    let mut s = Scenario::load(name).unwrap();
    s.t_max = t_max;
    s
}

fn pil_config(scenario: Scenario, blob: PolicyBlob, episodes: u64, seed: u64) -> SitlConfig {
    let seeds = (0..episodes).map(|k| eval_episode_seed(seed, k)).collect();
    let mut cfg = SitlConfig::lockstep(scenario, blob, seeds);
    cfg.processor = Processor::Qemu(machine());
    cfg.wall_limit = Duration::from_secs(240);
    cfg
}

fn check_parity(scenario: Scenario, blob: PolicyBlob, episodes: u64, seed: u64, force: bool) {
    let mut policy = BlobPolicy::new(&blob);
    let mut world = World::new(scenario.clone());
    let expected = evaluate(&mut world, &mut policy, episodes, seed, |_| {});
    let mut cfg = pil_config(scenario, blob, episodes, seed);
    cfg.firmware.force_envelope = force;
    let report = session::run(cfg).unwrap();
    assert_eq!(report.episodes.len(), expected.len());
    for (k, (got, want)) in report.episodes.iter().zip(&expected).enumerate() {
        assert_eq!(got, want, "episode {k}");
    }
    // Every tick was decided once, on the target, with nothing lost on the line.
    let fw = &report.firmware;
    assert_eq!(fw.counters.decisions, report.vehicle.ticks);
    assert_eq!(report.vehicle.failsafe_events, 0);
    let serial = fw.serial.expect("the target reports its UART's counters");
    assert_eq!(serial.dropped(), 0);
    assert_eq!(serial.garbage_bytes, 0);
    assert_eq!(serial.frames, fw.counters.rx.frames);
    let pil = report.pil.expect("the bridge's counters");
    // Every frame the firmware sent crossed the bridge, and every frame the
    // vehicle heard came over the line. The firmware may send more after
    // the vehicle's last read, while the power-off is still on its way: a
    // heartbeat, an answer to the power-off, and, once the telemetry has
    // stopped for `stale_ms`, its last setpoint again every
    // `hold_resend_ms`. How many depends on the host's load (18 of them,
    // with 45 holds in the whole session, with two trainings running
    // beside the test), so the holds the firmware counted are allowed on
    // top of a few.
    let (bridged, heard) = (pil.from_firmware.frames, report.vehicle.rx.frames);
    assert_eq!(bridged, fw.counters.frames_sent);
    let holds = fw.counters.hold_setpoints;
    assert!(
        heard <= bridged && bridged - heard <= 8 + holds,
        "bridged {bridged}, heard {heard}, holds {holds}"
    );
    assert_eq!(pil.from_firmware.dropped(), 0);
    // Measured by painting 64 KiB: a figure inside it, not the whole of it.
    let stack = pil.stack_peak_bytes.expect("the target's peak stack");
    assert!((1024..64 * 1024).contains(&stack), "{stack}");
}

#[test]
fn lockstep_on_the_cortex_m4f_matches_eval_on_a_paper_arena() {
    check_parity(
        short("paper-n3", 200),
        shipped("paper-n3.tfdqn"),
        2,
        3,
        false,
    );
}

/// Moving buildings: the fence is downloaded again over the UART before
/// every decision. `city-fleet.tfdqn` lists urban-hard's vehicle among the
/// three it was trained for, so the target accepts its parameters with no
/// override.
#[test]
fn lockstep_on_the_cortex_m4f_matches_eval_with_moving_buildings() {
    check_parity(
        short("urban-hard", 120),
        shipped("city-fleet.tfdqn"),
        1,
        2,
        false,
    );
}

/// A real city: Helsinki's buildings cross the UART as exclusion polygons
/// (about 1,200 fence items), and the target flies the nearest 16 of their
/// enclosing cylinders each tick, as `eval` does.
#[test]
fn lockstep_on_the_cortex_m4f_matches_eval_over_a_real_city() {
    check_parity(
        short("helsinki-south", 150),
        shipped("experiments/helsinki-windows.tfdqn"),
        1,
        5,
        false,
    );
}

/// With the road map in the partition, the target runs the belief every
/// tick (512 particles on the Cortex-M4F) and its sweep searches it: the
/// episodes are `eval --belief-sweep`'s, bit for bit.
#[test]
fn lockstep_on_the_cortex_m4f_with_a_road_map_matches_eval_belief_sweep() {
    let scenario = short("authors-sim", 300);
    let (_, _, bytes) = runtime::host::default_blob(runtime::ActionSet::Paper, 1);
    let blob = PolicyBlob::from_vec("random.tfdqn", bytes).unwrap();
    let mut world = World::new(scenario.clone());
    let mut fly = |search| {
        let mut policy = BlobPolicy::new(&blob).with_search(search);
        evaluate(&mut world, &mut policy, 1, 9, |_| {})
    };
    let expected = fly(Search::Belief);
    assert_ne!(
        expected,
        fly(Search::Grid),
        "the belief must change the flight"
    );
    let mut cfg = pil_config(scenario.clone(), blob, 1, 9);
    cfg.road_map = Some(perception::flashed_road_map(&scenario, &cfg.seeds).unwrap());
    cfg.firmware.force_envelope = true;
    let report = session::run(cfg).unwrap();
    assert_eq!(report.episodes, expected);
    assert_eq!(report.firmware.counters.decisions, report.vehicle.ticks);
}

/// A blob on observation contract v2 under a multicopter: the target
/// measures the vehicle's own motion from the telemetry it is sent and
/// reads the belief on the road map in its partition; the episode is
/// eval's, bit for bit.
#[test]
fn lockstep_on_the_cortex_m4f_flies_a_v2_blob_under_a_multicopter_as_eval() {
    let scenario = short("paper-n5-multicopter", 120);
    let blob = shipped("experiments/paper-n5-multicopter-v2.tfdqn");
    assert_eq!(blob.blob().contract(), runtime::Contract::V2);
    let mut world = World::new(scenario.clone());
    let expected = evaluate(&mut world, &mut BlobPolicy::new(&blob), 1, 4, |_| {});
    let mut cfg = pil_config(scenario.clone(), blob, 1, 4);
    cfg.road_map = Some(perception::flashed_road_map(&scenario, &cfg.seeds).unwrap());
    let report = session::run(cfg).unwrap();
    assert_eq!(report.episodes, expected);
    assert_eq!(report.firmware.counters.decisions, report.vehicle.ticks);
}

/// A camera on board: the vehicle's frames cross the UART over MAVLink's
/// image transmission protocol, and the target detects the cars in each
/// (the int8 detector) and picks the target among look-alikes with its own
/// road-map belief: the episode is `eval --sensor camera
/// --belief-sweep`'s, bit for bit.
#[test]
fn lockstep_on_the_cortex_m4f_with_the_camera_on_board_matches_eval() {
    let scenario = short("paper-n3", 60);
    let blob = shipped("general.tfdqn");
    let detector: &'static [u8] = Box::leak(
        std::fs::read(repo().join("policies/detector.tfdet"))
            .unwrap()
            .into_boxed_slice(),
    );
    let traffic = 4;
    let mut world = World::new(scenario.clone());
    let sensor = perception::CameraSensor::new(
        runtime::detector::Detector::load(detector).unwrap(),
        Some(traffic),
    );
    world.set_sensor(Some(Box::new(sensor)));
    let mut policy = BlobPolicy::new(&blob).with_search(Search::Belief);
    let expected = evaluate(&mut world, &mut policy, 1, 6, |_| {});
    let mut cfg = pil_config(scenario.clone(), blob, 1, 6);
    cfg.road_map = Some(perception::flashed_road_map(&scenario, &cfg.seeds).unwrap());
    let mut spec = scenario.camera;
    spec.traffic = traffic;
    let (belief, clutter) = perception::camera_sensor::association(&scenario, traffic);
    cfg.camera = Some(firmware_sim::SitlCamera {
        spec,
        detector: detector.to_vec(),
        belief,
        clutter,
    });
    let report = session::run(cfg).unwrap();
    assert_eq!(report.episodes, expected);
    let fw = &report.firmware.counters;
    assert_eq!(fw.decisions, report.vehicle.ticks);
    assert!(fw.images.whole >= report.vehicle.ticks, "{:?}", fw.images);
    assert_eq!(fw.images.missing, 0, "{:?}", fw.images);
    assert_eq!(report.firmware.serial.unwrap().dropped(), 0);
}

/// What the target prints when it refuses `partition`'s contents at boot.
fn refusal(partition: &Partition<'_>) -> String {
    let vehicle = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let stop = std::sync::atomic::AtomicBool::new(false);
    let e = qemu::fly(
        &machine(),
        partition,
        vehicle.local_addr().unwrap(),
        &stop,
        Duration::from_secs(60),
    )
    .unwrap_err();
    format!("{e:#}")
}

/// A road map in the partition that fails its checks (here a junction
/// index past the map, under a good CRC: `roadmap.rs` writes what it is
/// given) is refused on the target with the loader's error, naming the
/// field, before anything flies.
#[test]
fn a_broken_road_map_in_flash_is_refused_by_the_target() {
    let bytes = shipped("paper-n3.tfdqn").bytes().to_vec();
    let map = runtime::roadmap::write_road_map(&[[0.0, 0.0], [10.0, 0.0]], &[[0, 5]]);
    let text = refusal(&Partition {
        config: FirmwareConfig::default(),
        blob: &bytes,
        road_map: Some(&map),
        camera: None,
    });
    assert!(
        text.contains("the road map is refused:") && text.contains("`edges[0]`"),
        "{text}"
    );
}

/// The target checks its flash as the host checks a file: a blob with a
/// flipped byte is refused with the loader's error, over semihosting.
#[test]
fn a_corrupt_blob_in_flash_is_refused_by_the_target() {
    let mut bytes = shipped("paper-n3.tfdqn").bytes().to_vec();
    let k = bytes.len() / 2;
    bytes[k] ^= 0x10;
    let text = refusal(&Partition {
        config: FirmwareConfig::default(),
        blob: &bytes,
        road_map: None,
        camera: None,
    });
    assert!(
        text.contains("the firmware refused to fly: the blob is refused:") && text.contains("CRC"),
        "{text}"
    );
}

/// Corrupted datagrams reach the UART as corrupted bytes: the target's
/// framer counts and drops them, and the flight goes on to the end.
#[test]
fn garbage_on_the_uart_is_counted_and_dropped() {
    let mut cfg = pil_config(short("paper-n3", 100), shipped("paper-n3.tfdqn"), 1, 4);
    cfg.faults = Some(FaultConfig {
        corrupt: 0.05,
        ..FaultConfig::clean(5)
    });
    let report = session::run(cfg).unwrap();
    assert_eq!(report.episodes.len(), 1);
    assert_eq!(report.episodes[0].steps, 100);
    let serial = report.firmware.serial.unwrap();
    assert!(serial.dropped() > 0, "{serial:?}");
    assert!(serial.garbage_bytes > 0, "{serial:?}");
    assert!(report.firmware.counters.decisions >= 100);
}
