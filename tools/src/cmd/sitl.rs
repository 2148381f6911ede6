//! `tfdqn sitl`: the MAVLink software-in-the-loop harness.
//!
//! `sitl vehicle` and `sitl firmware` are the two halves as separate
//! processes (two terminals, a ground station alongside); `sitl run` starts
//! both over loopback UDP in one process and prints `eval`'s metrics plus the
//! link statistics.

use std::net::{SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::Context as _;
use firmware_sim::fault_proxy::FaultConfig;
use firmware_sim::firmware_udp::{fly, Flashed, FlashedCamera};
use firmware_sim::vehicle::{
    serve, Clock, GeoOrigin, ServeError, Vehicle, VehicleConfig, VehicleReport,
};
use firmware_sim::{session, Processor, Qemu, SitlCamera, SitlConfig, SitlReport};
use runtime::link::{FirmwareConfig, SigningKey};
use runtime::PolicyBlob;
use serde_json::json;
use world::eval::eval_episode_seed;
use world::metrics::EpisodeMetrics;
use world::Scenario;

use crate::cmd::eval::Evaluation;
use crate::cmd::sitl_report::{
    firmware_stats_line, link_table, sitl_json, vehicle_json, vehicle_stats_line,
};
use crate::output;

/// The two halves, and both together.
#[derive(clap::Subcommand, Debug)]
pub enum Command {
    /// The simulated autopilot (system 1) on a UDP socket: the world behind MAVLink 2.
    Vehicle(VehicleArgs),
    /// The runtime as the vehicle's tracking firmware, flying a policy over UDP.
    Firmware(FirmwareArgs),
    /// Both halves over loopback UDP: `eval`'s metrics plus link statistics.
    Run(RunArgs),
}

/// How the vehicle's ticks are driven.
#[derive(clap::Args, Debug, Clone)]
pub struct ClockArgs {
    /// Lockstep (the default): the world advances one tick each time the
    /// firmware has answered the last one; deterministic at any speed.
    #[arg(long, conflicts_with = "rate")]
    pub lockstep: bool,
    /// Real time instead: world ticks per second of vehicle time.
    #[arg(long, value_name = "HZ")]
    pub rate: Option<f64>,
    /// Real-time speed factor (like PX4_SIM_SPEED_FACTOR): 2 runs twice as fast.
    #[arg(long, default_value_t = 1.0, requires = "rate")]
    pub speed: f64,
    /// How the vehicle flies between decisions: `discrete` (the paper's
    /// hop), `multicopter` (PX4's limits at 250 Hz physics) or `windy` (the
    /// same in wind, with a position-estimate error and a late camera).
    /// Default: the scenario's own `[dynamics]`, and in real time a
    /// multicopter where that is discrete (lockstep keeps the discrete hop,
    /// for parity with `eval`).
    #[arg(long, value_name = "MODEL", value_parser = crate::cmd::dynamics_parser())]
    pub dynamics: Option<String>,
}

impl ClockArgs {
    /// `scenario` with the dynamics this run flies, deciding every `tick_ms`.
    fn flown(&self, scenario: Scenario, clock: Clock, tick_ms: u32) -> anyhow::Result<Scenario> {
        let real_time = matches!(clock, Clock::RealTime { .. });
        let preset = self.dynamics.as_deref().or_else(|| {
            (real_time && scenario.dynamics.multicopter().is_none()).then_some("multicopter")
        });
        crate::cmd::with_dynamics(scenario, preset, tick_ms)
    }

    /// The clock and the vehicle time per tick, milliseconds: in lockstep
    /// the decision period of `scenario`'s own multicopter, else 100 ms.
    fn clock(&self, scenario: &Scenario) -> anyhow::Result<(Clock, u32)> {
        match self.rate {
            None => Ok((
                Clock::Lockstep { retransmit_ms: 50 },
                crate::cmd::own_tick_ms(scenario),
            )),
            Some(hz) => {
                anyhow::ensure!(
                    hz.is_finite() && (0.1..=1000.0).contains(&hz),
                    "--rate must be between 0.1 and 1000 Hz"
                );
                anyhow::ensure!(
                    self.speed.is_finite() && self.speed > 0.0,
                    "--speed must be positive"
                );
                Ok((
                    Clock::RealTime { speed: self.speed },
                    (1000.0 / hz).round().max(1.0) as u32,
                ))
            }
        }
    }
}

/// `sitl vehicle`'s episodes by default: enough landings for any session
/// by hand (each landing ends one).
pub const VEHICLE_EPISODES: u64 = 1000;

/// Arguments of `tfdqn sitl vehicle`.
#[derive(clap::Args, Debug)]
pub struct VehicleArgs {
    /// A shipped scenario name or a path to a TOML file.
    #[arg(long)]
    pub scenario: String,
    /// UDP address to listen on; telemetry goes to every peer that sends to it.
    #[arg(long, default_value = "127.0.0.1:14580")]
    pub listen: SocketAddr,
    /// Episodes to fly before powering off. An episode ends when the
    /// world's does or when the vehicle lands, so a ground station's
    /// session of many arm, fly and land cycles needs many; the default
    /// outlasts any by hand.
    #[arg(long, default_value_t = VEHICLE_EPISODES, value_parser = crate::cmd::episodes_parser())]
    pub episodes: u64,
    /// Seed; episode seeds derive from it exactly as in `eval`.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[command(flatten)]
    pub clock: ClockArgs,
    /// Give up after this many wall seconds.
    #[arg(long, default_value_t = 3600.0)]
    pub max_s: f64,
    /// Also send telemetry to this address from the start, before it
    /// speaks (PX4's `-o` remote port), so a ground station that listens
    /// (QGroundControl, MAVSDK's `udpin://`) connects.
    #[arg(long, value_name = "ADDR")]
    pub remote: Option<SocketAddr>,
    /// Where the local frame's origin (the arena's south-west corner, on the
    /// ground) is: `LAT,LON,ALT` in degrees and metres above sea level
    /// (PX4 SITL's default home by default).
    #[arg(long, value_name = "LAT,LON,ALT", value_parser = parse_origin, default_value = "47.397742,8.545594,488")]
    pub origin: GeoOrigin,
    /// Write the episodes and the vehicle's counters as JSON to FILE (`-`
    /// for stdout, the progress lines then on stderr), on every exit: all
    /// episodes flown, Ctrl-C, or `--max-s`.
    #[arg(long, value_name = "FILE")]
    pub json: Option<String>,
    /// What the camera sends an onboard peer: `truth` (the world's
    /// detection in LANDING_TARGET) or `camera` (its frames over MAVLink's
    /// image transmission protocol, for a firmware that detects the target
    /// itself: `sitl firmware --detector`; docs/mavlink.md).
    #[arg(long, default_value = "truth", value_parser = ["truth", "camera"])]
    pub sensor: String,
    /// Look-alike cars on the roads in the camera's frames (`--sensor
    /// camera`; default: the scenario's `[camera] traffic`).
    #[arg(long, value_parser = clap::value_parser!(u32).range(0..=world::camera::MAX_TRAFFIC as i64))]
    pub traffic: Option<u32>,
    #[command(flatten)]
    pub signing: SigningArgs,
}

fn parse_origin(s: &str) -> Result<GeoOrigin, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>().map_err(|e| format!("{x:?}: {e}")))
        .collect::<Result<_, _>>()?;
    let [lat_deg, lon_deg, alt_m] = v[..] else {
        return Err("expected LAT,LON,ALT".into());
    };
    let o = GeoOrigin {
        lat_deg,
        lon_deg,
        alt_m,
    };
    if o.valid() {
        Ok(o)
    } else {
        Err("latitude must be within ±89°, longitude within ±180°".into())
    }
}

/// Arguments of `tfdqn sitl firmware`.
#[derive(clap::Args, Debug)]
pub struct FirmwareArgs {
    /// The `.tfdqn` policy blob to fly.
    #[arg(long)]
    pub policy: String,
    /// The vehicle's UDP address.
    #[arg(long, default_value = "127.0.0.1:14580")]
    pub connect: SocketAddr,
    /// Local address to bind (port 0: any free port).
    #[arg(long, default_value = "127.0.0.1:0")]
    pub bind: SocketAddr,
    /// Give up after this many wall seconds.
    #[arg(long, default_value_t = 3600.0)]
    pub max_s: f64,
    /// Fly without the runtime's lost-target sweep (as `eval --no-sweep`).
    #[arg(long)]
    pub no_sweep: bool,
    /// Flash the road map of SCENARIO's roads (a shipped name or a TOML
    /// path) beside the blob: the sweep then searches a belief of where the
    /// target is on it (as `eval --belief-sweep`). The firmware refuses to
    /// fly if the vehicle's fence is another area.
    #[arg(long, value_name = "SCENARIO", conflicts_with = "no_sweep")]
    pub roads: Option<String>,
    /// A camera on board: detect the target with this detector blob in
    /// the frames the vehicle sends (`sitl vehicle --sensor camera`),
    /// judged on `--roads`' map with its target speeds.
    #[arg(long, value_name = "FILE.tfdet", requires = "roads")]
    pub detector: Option<PathBuf>,
    /// The look-alike cars the camera's association expects (default:
    /// the `--roads` scenario's `[camera] traffic`).
    #[arg(long, requires = "detector", value_parser = clap::value_parser!(u32).range(0..=world::camera::MAX_TRAFFIC as i64))]
    pub traffic: Option<u32>,
    /// Fly even when the vehicle's `TRK_*` parameters are not the vehicle
    /// the blob was trained for (the firmware refuses to arm it otherwise).
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub signing: SigningArgs,
}

/// MAVLink 2 signing, the same options for `sitl vehicle`, `sitl firmware`
/// and `sitl run` (which signs both halves with the one key).
#[derive(clap::Args, Debug, Clone, Default)]
pub struct SigningArgs {
    /// MAVLink 2 signing with the 32-byte secret in FILE (raw, or 64 hex
    /// digits): frames sent are signed, frames received must be (none
    /// passes unsigned).
    #[arg(long, value_name = "FILE")]
    pub signing_key_file: Option<PathBuf>,
    /// The link id this end signs with (`sitl run`: both halves).
    #[arg(long, default_value_t = 0, requires = "signing_key_file")]
    pub signing_link_id: u8,
}

impl SigningArgs {
    /// The key in `--signing-key-file` with `--signing-link-id`; `None`
    /// without a file.
    fn key(&self) -> anyhow::Result<Option<SigningKey>> {
        self.signing_key_file
            .as_deref()
            .map(|path| {
                Ok(SigningKey {
                    secret: read_signing_key(path)?,
                    link_id: self.signing_link_id,
                })
            })
            .transpose()
    }
}

/// Largest signing key file read: the key is 32 bytes, or 64 hex digits
/// with a line end.
const MAX_SIGNING_KEY_FILE_BYTES: u64 = 1024;

/// The signing secret in `path`: 32 raw bytes, or 64 hex digits (blanks around them ignored).
fn read_signing_key(path: &std::path::Path) -> anyhow::Result<[u8; 32]> {
    let bytes = base::input_file::read(path, MAX_SIGNING_KEY_FILE_BYTES)?;
    if let Ok(raw) = <[u8; 32]>::try_from(bytes.as_slice()) {
        return Ok(raw);
    }
    let text = std::str::from_utf8(&bytes).unwrap_or("").trim();
    let mut key = [0u8; 32];
    let hex_ok = text.len() == 64
        && text.is_ascii()
        && key.iter_mut().enumerate().all(|(i, k)| {
            u8::from_str_radix(&text[2 * i..2 * i + 2], 16).is_ok_and(|v| {
                *k = v;
                true
            })
        });
    anyhow::ensure!(
        hex_ok,
        "{}: a signing key is 32 bytes, or 64 hex digits; this file has {} bytes",
        path.display(),
        bytes.len()
    );
    Ok(key)
}

/// Where `sitl run` runs the firmware.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum FirmwareOn {
    /// A thread of this process, on a UDP socket of its own.
    Host,
    /// The Cortex-M4F image (`runtime/mcu`) in QEMU's MPS2-AN386 board,
    /// over its UART (processor in the loop).
    Qemu,
}

/// Arguments of `tfdqn sitl run`.
#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// A shipped scenario name or a path to a TOML file.
    #[arg(long)]
    pub scenario: String,
    /// The `.tfdqn` policy blob to fly.
    #[arg(long)]
    pub policy: String,
    /// Number of episodes.
    #[arg(long, default_value_t = 10, value_parser = crate::cmd::episodes_parser())]
    pub episodes: u64,
    /// Seed; episode seeds derive from it exactly as in `eval`.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[command(flatten)]
    pub clock: ClockArgs,
    /// Fault proxy: probability a datagram is lost.
    #[arg(long, default_value_t = 0.0)]
    pub loss: f64,
    /// Fault proxy: probability a datagram has bytes flipped.
    #[arg(long, default_value_t = 0.0)]
    pub corrupt: f64,
    /// Fault proxy: probability a datagram is delivered twice.
    #[arg(long, default_value_t = 0.0)]
    pub duplicate: f64,
    /// Fault proxy: probability a datagram is delivered after the next one.
    #[arg(long, default_value_t = 0.0)]
    pub reorder: f64,
    /// Fault proxy: uniform extra delay of up to this many milliseconds.
    #[arg(long, default_value_t = 0)]
    pub delay_ms: u64,
    /// Fault proxy: cut the link this many wall seconds after the start...
    #[arg(long, requires = "cut_for")]
    pub cut_at: Option<f64>,
    /// ...for this many seconds.
    #[arg(long, requires = "cut_at")]
    pub cut_for: Option<f64>,
    /// Seed of the fault proxy's draws.
    #[arg(long, default_value_t = 1)]
    pub fault_seed: u64,
    /// Always put the fault proxy between the halves, even with no faults.
    #[arg(long)]
    pub proxy: bool,
    /// Also write the results as JSON to FILE, or to standard output with `-`.
    #[arg(long, value_name = "FILE|-")]
    pub json: Option<String>,
    /// Give up after this many wall seconds.
    #[arg(long, default_value_t = 600.0)]
    pub max_s: f64,
    /// No per-episode lines.
    #[arg(long)]
    pub quiet: bool,
    /// Fly without the runtime's lost-target sweep (as `eval --no-sweep`).
    #[arg(long)]
    pub no_sweep: bool,
    /// Flash the scenario's road map beside the blob, so that the
    /// firmware's sweep searches a belief of where the target is on the
    /// roads (as `eval --belief-sweep`, bit for bit in lockstep). Every
    /// episode must drive the same roads: a flight controller holds the map
    /// of one area. A blob on observation contract v2 reads the belief and
    /// always flies with the map.
    #[arg(long, conflicts_with = "no_sweep")]
    pub belief_sweep: bool,
    #[command(flatten)]
    pub sensor: crate::cmd::eval::SensorArgs,
    /// Fly the policy on a vehicle other than the one it was trained for,
    /// with a warning (as `eval --force`).
    #[arg(long)]
    pub force: bool,
    /// Where the firmware runs: `host` (a thread of this process) or `qemu`
    /// (the Cortex-M4F build in QEMU, over the board's UART).
    #[arg(long, value_enum, default_value = "host")]
    pub firmware: FirmwareOn,
    /// The firmware image `--firmware qemu` boots (default: where
    /// `bash runtime/mcu/check.sh` builds it).
    #[arg(long, value_name = "ELF")]
    pub qemu_image: Option<PathBuf>,
    /// The QEMU `--firmware qemu` runs.
    #[arg(long, value_name = "PATH", default_value = "qemu-system-arm")]
    pub qemu: PathBuf,
    /// Episodes flown at once, each share in its own session (vehicle and
    /// firmware over their own sockets) on its own threads (default: every
    /// core). Lockstep on the host without faults only; the episodes'
    /// metrics are the same, bit for bit, for every N, and the link
    /// counters are the sessions' sums (each pays its own set-up).
    #[arg(long, short = 'j', value_name = "N", value_parser = crate::cmd::jobs_parser())]
    pub jobs: Option<usize>,
    #[command(flatten)]
    pub signing: SigningArgs,
}

impl RunArgs {
    fn processor(&self) -> Processor {
        match self.firmware {
            FirmwareOn::Host => Processor::Host,
            FirmwareOn::Qemu => Processor::Qemu(Qemu {
                binary: self.qemu.clone(),
                image: self.qemu_image.clone().unwrap_or_else(Qemu::default_image),
            }),
        }
    }

    fn faults(&self) -> anyhow::Result<Option<FaultConfig>> {
        for (name, p) in [
            ("loss", self.loss),
            ("corrupt", self.corrupt),
            ("duplicate", self.duplicate),
            ("reorder", self.reorder),
        ] {
            anyhow::ensure!(
                (0.0..=1.0).contains(&p),
                "--{name} must be a probability between 0 and 1"
            );
        }
        // A link that loses (or breaks) every datagram carries no flight:
        // the session could only wait for --max-s.
        for (name, p) in [("loss", self.loss), ("corrupt", self.corrupt)] {
            anyhow::ensure!(
                p < 1.0,
                "--{name} must be below 1: at {p} no datagram gets through and nothing can fly"
            );
        }
        let cut = match (self.cut_at, self.cut_for) {
            (Some(a), Some(f)) => {
                anyhow::ensure!(
                    a >= 0.0 && f >= 0.0 && a.is_finite() && f.is_finite(),
                    "--cut-at and --cut-for must be non-negative seconds"
                );
                Some((Duration::from_secs_f64(a), Duration::from_secs_f64(f)))
            }
            _ => None,
        };
        let any = self.loss > 0.0
            || self.corrupt > 0.0
            || self.duplicate > 0.0
            || self.reorder > 0.0
            || self.delay_ms > 0
            || cut.is_some();
        Ok((any || self.proxy).then_some(FaultConfig {
            loss: self.loss,
            corrupt: self.corrupt,
            duplicate: self.duplicate,
            reorder: self.reorder,
            delay_ms: self.delay_ms,
            cut,
            seed: self.fault_seed,
        }))
    }
}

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
