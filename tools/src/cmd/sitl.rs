//! `tfdqn sitl`: the MAVLink software-in-the-loop harness.
//!
//! `sitl vehicle` and `sitl firmware` are the two halves as separate
//! processes (two terminals, a ground station alongside); `sitl run` starts
//! both over loopback UDP in one process and prints `eval`'s metrics plus the
//! link statistics.

use std::net::UdpSocket;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::Context as _;
use firmware_sim::firmware_udp::{fly, Flashed, FlashedCamera};
use firmware_sim::vehicle::{serve, Clock, ServeError, Vehicle, VehicleConfig, VehicleReport};
use firmware_sim::{session, Processor, SitlCamera, SitlConfig, SitlReport};
use runtime::link::FirmwareConfig;
use runtime::PolicyBlob;
use serde_json::json;
use world::eval::eval_episode_seed;
use world::metrics::EpisodeMetrics;
use world::Scenario;

use crate::cmd::eval::Evaluation;
pub use crate::cmd::sitl_args::{
    ClockArgs, Command, FirmwareArgs, FirmwareOn, RunArgs, SigningArgs, VehicleArgs,
};
use crate::cmd::sitl_report::{
    firmware_stats_line, link_table, sitl_json, vehicle_json, vehicle_stats_line,
};
use crate::output;

fn wall_limit(s: f64) -> anyhow::Result<Duration> {
    anyhow::ensure!(s.is_finite() && s > 0.0, "--max-s must be positive");
    Ok(Duration::from_secs_f64(s))
}

fn read_policy(path: &str) -> anyhow::Result<PolicyBlob> {
    anyhow::ensure!(
        crate::policies::is_blob(path),
        "--policy must be a .tfdqn blob (SITL flies the runtime), got `{path}`"
    );
    crate::policies::read_blob(path)
}

fn episode_line(k: usize, m: &EpisodeMetrics) -> String {
    format!(
        "episode {:>3}: {:>3} steps, {:>3} visible, distance {:>6.1} m, reward {:>9.1}{}",
        k + 1,
        m.steps,
        m.visible_steps,
        m.avg_distance_m,
        m.reward,
        if m.collision_steps > 0 {
            ", collided"
        } else {
            ""
        }
    )
}

/// Run a `tfdqn sitl` subcommand.
pub fn run(cmd: &Command) -> anyhow::Result<()> {
    match cmd {
        Command::Vehicle(a) => vehicle(a),
        Command::Firmware(a) => firmware(a),
        Command::Run(a) => run_both(a),
    }
}

/// Set by Ctrl-C, SIGTERM or SIGHUP: `sitl vehicle` stops and prints what
/// it has.
static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// Refuses a family of vehicles (`[[family.vehicles]]`): a SITL session is
/// one airframe, whose parameters the firmware reads once at set-up, so
/// its episodes cannot each fly another vehicle.
///
/// Refuses a city whose fence the firmware cannot hold too
/// ([`fence_fits`]).
pub(crate) fn one_vehicle(scenario: &Scenario) -> anyhow::Result<()> {
    fence_fits(scenario)?;
    let names = scenario
        .family
        .as_ref()
        .map(|f| f.vehicle_names())
        .unwrap_or_default();
    anyhow::ensure!(
        names.len() <= 1,
        "scenario {} flies {} vehicles ({}); SITL flies one vehicle a session, whose \
         parameters the firmware reads once: give a scenario with one vehicle (its \
         `[uav]`, or one `[[family.vehicles]]` entry)",
        scenario.name,
        names.len(),
        names.join(", ")
    );
    Ok(())
}

/// Refuses buildings over polygons the firmware's fence cannot hold
/// (`runtime::limits`): a polygon of more vertices than it keeps, or more
/// buildings or items than it takes (counting the most cylinders a
/// scenario may have, `world::scenario::MAX_BUILDINGS`). It would refuse
/// the download; this names the scenario first. A `[city]` scenario's
/// windows differ by episode: its polygons are checked here, and a window
/// with more buildings than the firmware holds is refused by it, with
/// the reason.
fn fence_fits(scenario: &Scenario) -> anyhow::Result<()> {
    use runtime::limits::{MAX_FENCE_ITEMS, MAX_FENCE_OBSTACLES, MAX_FENCE_POLYGON_VERTICES};
    let city = scenario.windows.as_ref().map(|w| &w.map.prisms[..]);
    let prisms = || {
        scenario
            .prisms
            .as_slice()
            .iter()
            .chain(city.unwrap_or_default())
    };
    if let Some((i, p)) = prisms()
        .enumerate()
        .find(|(_, p)| p.outline().len() > MAX_FENCE_POLYGON_VERTICES)
    {
        anyhow::bail!(
            "scenario {}: building {i} has {} vertices, and the firmware's fence holds \
             polygons of at most {MAX_FENCE_POLYGON_VERTICES}",
            scenario.name,
            p.outline().len()
        );
    }
    if scenario.windows.is_none() {
        let cylinders = world::scenario::MAX_BUILDINGS;
        let buildings = cylinders + scenario.prisms.len();
        let items = 4 + cylinders + prisms().map(|p| p.outline().len()).sum::<usize>();
        anyhow::ensure!(
            buildings <= MAX_FENCE_OBSTACLES && items <= MAX_FENCE_ITEMS,
            "scenario {}: its fence may need {buildings} buildings in {items} items, and the \
             firmware holds {MAX_FENCE_OBSTACLES} buildings in {MAX_FENCE_ITEMS} items",
            scenario.name
        );
    }
    Ok(())
}

fn vehicle(a: &VehicleArgs) -> anyhow::Result<()> {
    anyhow::ensure!(a.episodes > 0, "--episodes must be at least 1");
    let signing = a.signing.key()?;
    let scenario = Scenario::load(&a.scenario)?;
    one_vehicle(&scenario)?;
    let (clock, tick_ms) = a.clock.clock(&scenario)?;
    let scenario = a.clock.flown(scenario, clock, tick_ms)?;
    let socket =
        UdpSocket::bind(a.listen).with_context(|| format!("cannot listen on {}", a.listen))?;
    let seeds = (0..a.episodes)
        .map(|k| eval_episode_seed(a.seed, k))
        .collect();
    let mut cfg = VehicleConfig::new(scenario.clone(), seeds);
    cfg.tick_ms = tick_ms;
    cfg.remote = a.remote;
    cfg.origin = a.origin;
    cfg.signing = signing;
    cfg.camera = match a.sensor.as_str() {
        "camera" => {
            let mut spec = scenario.camera;
            spec.traffic = a.traffic.unwrap_or(spec.traffic);
            Some(spec)
        }
        _ => {
            anyhow::ensure!(
                a.traffic.is_none(),
                "--traffic puts look-alike cars in the camera's frames: it needs --sensor camera"
            );
            None
        }
    };
    let lockstep = matches!(clock, Clock::Lockstep { .. });
    // With `--json -` standard output is the JSON: the progress goes to stderr.
    let json_out = a.json.as_deref() == Some("-");
    let say = |line: String| -> anyhow::Result<()> {
        if json_out {
            eprintln!("{line}");
            Ok(())
        } else {
            crate::outln!("{line}")
        }
    };
    // Ctrl-C, SIGTERM and SIGHUP (ctrlc's `termination` feature) all stop
    // the vehicle and write what it has, installed before the first line
    // so that whoever waits for that line may already signal. A second
    // handler cannot be installed (tests call this twice in one process):
    // then a signal simply ends the process, as before.
    let _ = ctrlc::set_handler(|| INTERRUPTED.store(true, Ordering::Relaxed));
    INTERRUPTED.store(false, Ordering::Relaxed);
    say(format!(
        "tfdqn sitl vehicle: {} on udp {} (system 1: autopilot 1, camera 100), {}, {} dynamics, {} episodes",
        scenario.name,
        socket.local_addr()?,
        clock_name(clock, tick_ms),
        scenario.dynamics.name(),
        a.episodes
    ))?;
    match a.remote {
        Some(r) => say(format!(
            "sending to {r} from the start; also waiting for peers (udpout:{})",
            socket.local_addr()?
        ))?,
        None => say(format!(
            "waiting for a peer (the firmware, or a ground station with udpout:{})",
            socket.local_addr()?
        ))?,
    }
    if let Some(key) = cfg.signing {
        say(format!(
            "MAVLink 2 signing as link {}: every frame sent is signed, every unsigned or badly signed one refused",
            key.link_id
        ))?;
    }
    let served = serve(
        &socket,
        Vehicle::new(cfg, lockstep),
        clock,
        &INTERRUPTED,
        wall_limit(a.max_s)?,
        |k, m| {
            // A failed write here shows again, as an error, at the summary.
            let _ = say(episode_line(k, m));
        },
    );
    let (report, ended, failure) = match served {
        Ok(r) if INTERRUPTED.load(Ordering::Relaxed) => (r, "interrupted", None),
        Ok(r) => (r, "done", None),
        Err(ServeError::TimedOut { report, .. }) => {
            let why = served_error_text(&report, a.max_s);
            (*report, "timed_out", Some(why))
        }
        Err(e) => return Err(e.into()),
    };
    vehicle_summary(a, scenario, &report, ended)?;
    match failure {
        Some(why) => Err(anyhow::anyhow!(why)),
        None => Ok(()),
    }
}

fn served_error_text(r: &VehicleReport, max_s: f64) -> String {
    format!(
        "the vehicle ran out of wall time (--max-s {max_s}) after {} episodes: is the firmware connected?",
        r.episodes.len()
    )
}

/// The episodes, the counters, and `--json`: printed however `sitl vehicle` ends.
fn vehicle_summary(
    a: &VehicleArgs,
    scenario: Scenario,
    report: &VehicleReport,
    ended: &str,
) -> anyhow::Result<()> {
    let e = Evaluation {
        scenario,
        policy: "sitl firmware".into(),
        episodes: report.episodes.clone(),
        seed: a.seed,
        // The firmware is another process: whether it sweeps, and what it
        // flies, are its own affair.
        sweep: None,
        search: None,
        export_gate: None,
        envelope: None,
        planner: None,
        sensor: eval::policies::Sensor::Truth,
    };
    let to_stdout = a.json.as_deref() == Some("-");
    if !to_stdout {
        if !report.episodes.is_empty() {
            crate::out!("{}", e.table())?;
        }
        crate::outln!("{}", vehicle_stats_line(&report.counters))?;
        crate::outln!(
            "vehicle: {} ({} of {} episodes, {} ticks, {:.1} s)",
            ended,
            report.episodes.len(),
            a.episodes,
            report.counters.ticks,
            report.wall_s
        )?;
    }
    if let Some(dest) = a.json.as_deref() {
        let value = json!({
            "ended": ended,
            "scenario": e.scenario.name,
            "seed": a.seed,
            "episodes_asked": a.episodes,
            "episodes": report.episodes,
            "wall_s": report.wall_s,
            "vehicle": vehicle_json(&report.counters),
        });
        output::write_json(dest, &value).with_context(|| format!("writing {dest}"))?;
    }
    Ok(())
}

/// Episodes of `sitl firmware --roads SCENARIO` checked to drive the same
/// roads, since the firmware does not know which the vehicle flies.
const ROADS_PROBE_EPISODES: u64 = 32;

fn firmware(a: &FirmwareArgs) -> anyhow::Result<()> {
    let policy = read_policy(&a.policy)?;
    crate::outln!(
        "tfdqn sitl firmware: {} as system 1 component 191, vehicle at udp {}",
        policy.name(),
        a.connect
    )?;
    if a.force {
        eprintln!(
            "!!! --force: {} flies whatever vehicle it is connected to, even one it was not trained for !!!",
            policy.name()
        );
    }
    let signing = a.signing.key()?;
    let mut camera = None;
    let road_map = match &a.roads {
        Some(name) => {
            // The vehicle's seeds are its own: a scenario whose roads vary
            // over these episodes varies over the vehicle's too.
            let scenario = Scenario::load(name)?;
            if let Some(path) = &a.detector {
                let bytes = eval::policies::read_detector_file(path)?;
                runtime::detector::Detector::load(&bytes)
                    .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
                let traffic = a.traffic.unwrap_or(scenario.camera.traffic);
                let (belief, clutter) = perception::camera_sensor::association(&scenario, traffic);
                crate::outln!(
                    "camera on board: {} finds the target in the vehicle's frames, {traffic} \
                     look-alike cars expected",
                    path.display()
                )?;
                camera = Some((bytes, belief, clutter));
            }
            let seeds: Vec<u64> = (0..ROADS_PROBE_EPISODES)
                .map(|k| eval_episode_seed(0, k))
                .collect();
            let map = perception::flashed_road_map(&scenario, &seeds)
                .with_context(|| format!("--roads {name}"))?;
            crate::outln!(
                "road map: {name}'s roads ({} bytes) beside the blob; the sweep searches the belief",
                map.len()
            )?;
            Some(map)
        }
        None => {
            if policy.blob().contract() == runtime::Contract::V2 {
                eprintln!(
                    "note: {} reads the road-map belief (observation contract v2); without \
                     --roads its belief features read zero and it flies off what it was trained on",
                    policy.name()
                );
            }
            None
        }
    };
    let stop = AtomicBool::new(false);
    let flashed = Flashed {
        blob: policy.blob().clone(),
        road_map: road_map.as_deref(),
        camera: camera
            .as_ref()
            .map(|(detector, belief, clutter)| FlashedCamera {
                detector,
                belief: *belief,
                clutter: *clutter,
            }),
        cfg: FirmwareConfig {
            sweep: !a.no_sweep,
            force_envelope: a.force,
            signing,
            ..FirmwareConfig::default()
        },
    };
    let r = fly(flashed, a.bind, a.connect, &stop, wall_limit(a.max_s)?)?;
    crate::outln!("stopped in phase {:?}", r.phase)?;
    crate::outln!("{}", firmware_stats_line(&r.counters))?;
    // A firmware that never heard its vehicle flew nothing: a failure, not
    // a finished session, whatever the clock says.
    anyhow::ensure!(
        r.phase != runtime::link::Phase::WaitVehicle,
        "no vehicle answered at udp {} within --max-s {} s: is `tfdqn sitl vehicle` (or an autopilot) \
         listening there?",
        a.connect,
        a.max_s
    );
    Ok(())
}

fn clock_name(clock: Clock, tick_ms: u32) -> String {
    match clock {
        Clock::Lockstep { .. } => format!("lockstep, {tick_ms} ms vehicle time per tick"),
        Clock::RealTime { speed } => format!(
            "real time, {:.1} Hz, speed x{speed}",
            1000.0 / f64::from(tick_ms)
        ),
    }
}

fn run_both(a: &RunArgs) -> anyhow::Result<()> {
    let blob = read_policy(&a.policy)?;
    run_policy(a, blob)
}

/// `tfdqn sitl run` with the policy already read: `a.policy` only names it.
pub fn run_policy(a: &RunArgs, blob: PolicyBlob) -> anyhow::Result<()> {
    anyhow::ensure!(a.episodes > 0, "--episodes must be at least 1");
    let scenario = Scenario::load(&a.scenario)?;
    one_vehicle(&scenario)?;
    let (clock, tick_ms) = a.clock.clock(&scenario)?;
    let scenario = a.clock.flown(scenario, clock, tick_ms)?;
    let envelope = crate::policies::check_envelope(&blob, &scenario, a.force)?;
    let name = blob.name().to_owned();
    let seeds: Vec<u64> = (0..a.episodes)
        .map(|k| eval_episode_seed(a.seed, k))
        .collect();
    let sensor = a.sensor.sensor()?;
    let camera = onboard_camera(&scenario, sensor)?;
    // A v2 blob reads the road-map belief, so its firmware flies with the
    // map in flash, as eval flies it with the belief; so does a camera on
    // board, whose association judges the cars on the roads.
    let v2 = blob.blob().contract() == runtime::Contract::V2;
    let road_map = if a.belief_sweep || v2 || camera.is_some() {
        let why = if a.belief_sweep {
            "--belief-sweep".to_string()
        } else if v2 {
            format!("{name} reads the road-map belief (observation contract v2), so its firmware flies with the scenario's road map in flash")
        } else {
            "--sensor camera: the firmware's association judges the cars on the road map, so it \
             flies with the scenario's road map in flash"
                .to_string()
        };
        Some(perception::flashed_road_map(&scenario, &seeds).context(why)?)
    } else {
        None
    };
    let mut cfg = SitlConfig::lockstep(scenario.clone(), blob, seeds);
    cfg.road_map = road_map;
    cfg.camera = camera;
    cfg.clock = clock;
    cfg.tick_ms = tick_ms;
    cfg.faults = a.faults()?;
    cfg.wall_limit = wall_limit(a.max_s)?;
    cfg.firmware.sweep = !a.no_sweep;
    cfg.firmware.force_envelope = a.force;
    // The session's vehicle signs with the firmware's key.
    cfg.firmware.signing = a.signing.key()?;
    cfg.processor = a.processor();
    let to_stdout = a.json.as_deref() == Some("-");
    let verbose = !a.quiet && !to_stdout;
    let parallel = matches!(cfg.clock, Clock::Lockstep { .. })
        && matches!(cfg.processor, Processor::Host)
        && cfg.faults.is_none();
    let jobs = match a.jobs {
        Some(n) if n > 1 => {
            anyhow::ensure!(
                parallel,
                "--jobs {n}: only lockstep runs on the host without faults fly in parallel (a \
                 real-time clock, QEMU or a fault schedule is one session's); give --jobs 1"
            );
            n
        }
        Some(n) => n,
        None if parallel => crate::cmd::default_jobs(),
        None => 1,
    };
    let report = run_sessions(&cfg, jobs, |k, m| {
        if verbose {
            eprintln!("{}", episode_line(k, m));
        }
    })?;
    let e = Evaluation {
        scenario,
        policy: name,
        episodes: report.episodes.clone(),
        seed: a.seed,
        sweep: Some(cfg.firmware.sweep),
        search: Some(match (cfg.firmware.sweep, cfg.road_map.is_some()) {
            (false, _) => perception::Search::Off,
            (true, true) => perception::Search::Belief,
            (true, false) => perception::Search::Grid,
        }),
        export_gate: Some(cfg.blob.blob().metadata().gate),
        envelope: Some(envelope),
        planner: None,
        sensor,
    };
    let mut value = e.to_json();
    value["sitl"] = sitl_json(&report, &cfg);
    if !to_stdout {
        crate::out!("{}", e.table())?;
        crate::out!("{}", link_table(&report))?;
    }
    if let Some(dest) = a.json.as_deref() {
        output::write_json(dest, &value).with_context(|| format!("writing {dest}"))?;
    }
    Ok(())
}

/// The camera on board for `sensor` over `scenario`: the vehicle's camera
/// with its traffic, the detector flashed beside the blob, and the
/// association `eval --sensor camera` judges with. Refused where the
/// firmware could not fly what `eval` flies: a camera whose reports come
/// late (the firmware would look at a frame ticks after `eval`'s sensor
/// did), or a firmware on QEMU (it does not take frames yet).
fn onboard_camera(
    scenario: &Scenario,
    sensor: eval::policies::Sensor,
) -> anyhow::Result<Option<SitlCamera>> {
    let eval::policies::Sensor::Camera { detector, traffic } = sensor else {
        return Ok(None);
    };
    let latency = scenario
        .dynamics
        .multicopter()
        .map_or(0, |m| m.camera_latency_ticks);
    anyhow::ensure!(
        latency == 0,
        "--sensor camera: {}'s camera reports {latency} ticks late, and the firmware looks at \
         each frame as it comes; fly it with a camera of no latency (eval --sensor camera \
         flies it)",
        scenario.name
    );
    let mut spec = scenario.camera;
    if let Some(n) = traffic {
        spec.traffic = n;
    }
    let (belief, clutter) = perception::camera_sensor::association(scenario, spec.traffic);
    Ok(Some(SitlCamera {
        spec,
        detector: detector.to_vec(),
        belief,
        clutter,
    }))
}

/// `cfg`'s episodes in `jobs` sessions at once, each a contiguous share of
/// the seeds, merged in episode order: the episodes are what one session
/// flies (each starts from its own seed, with a fresh offboard engagement),
/// the counters are summed and the wall time is the whole run's.
/// `on_episode` sees each episode once all are flown, in order, when there
/// is more than one session.
fn run_sessions(
    cfg: &SitlConfig,
    jobs: usize,
    mut on_episode: impl FnMut(usize, &EpisodeMetrics) + Send,
) -> anyhow::Result<SitlReport> {
    let jobs = jobs.clamp(1, cfg.seeds.len().max(1));
    if jobs == 1 {
        return session::run_with(cfg.clone(), on_episode);
    }
    let share = cfg.seeds.len().div_ceil(jobs);
    let started = std::time::Instant::now();
    let reports: Vec<anyhow::Result<SitlReport>> = std::thread::scope(|s| {
        let handles: Vec<_> = cfg
            .seeds
            .chunks(share)
            .map(|seeds| {
                let part = SitlConfig {
                    seeds: seeds.to_vec(),
                    ..cfg.clone()
                };
                s.spawn(move || session::run_with(part, |_, _| {}))
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(anyhow::anyhow!("a SITL session panicked")))
            })
            .collect()
    });
    let mut merged: Option<SitlReport> = None;
    for r in reports {
        let r = r?;
        match merged.as_mut() {
            None => merged = Some(r),
            Some(m) => {
                m.episodes.extend(r.episodes);
                m.vehicle += r.vehicle;
                m.firmware.counters += r.firmware.counters;
                m.firmware.phase = r.firmware.phase;
            }
        }
    }
    let mut merged = merged.context("no episodes to fly")?;
    merged.wall_s = started.elapsed().as_secs_f64();
    for (k, m) in merged.episodes.iter().enumerate() {
        on_episode(k, m);
    }
    Ok(merged)
}
