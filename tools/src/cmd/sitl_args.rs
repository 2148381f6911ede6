//! `tfdqn sitl`'s command line: the two halves' flags, and `sitl run`'s,
//! with what they make of them (the clock, the signing key, the
//! processor, the fault proxy). `sitl.rs` runs them.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use firmware_sim::fault_proxy::FaultConfig;
use firmware_sim::vehicle::{Clock, GeoOrigin};
use firmware_sim::{Processor, Qemu};
use runtime::link::SigningKey;
use world::Scenario;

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
    pub(crate) fn flown(
        &self,
        scenario: Scenario,
        clock: Clock,
        tick_ms: u32,
    ) -> anyhow::Result<Scenario> {
        let real_time = matches!(clock, Clock::RealTime { .. });
        let preset = self.dynamics.as_deref().or_else(|| {
            (real_time && scenario.dynamics.multicopter().is_none()).then_some("multicopter")
        });
        crate::cmd::with_dynamics(scenario, preset, tick_ms)
    }

    /// The clock and the vehicle time per tick, milliseconds: in lockstep
    /// the decision period of `scenario`'s own multicopter, else 100 ms.
    pub(crate) fn clock(&self, scenario: &Scenario) -> anyhow::Result<(Clock, u32)> {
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
    pub(crate) fn key(&self) -> anyhow::Result<Option<SigningKey>> {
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
    pub(crate) fn processor(&self) -> Processor {
        match self.firmware {
            FirmwareOn::Host => Processor::Host,
            FirmwareOn::Qemu => Processor::Qemu(Qemu {
                binary: self.qemu.clone(),
                image: self.qemu_image.clone().unwrap_or_else(Qemu::default_image),
            }),
        }
    }

    pub(crate) fn faults(&self) -> anyhow::Result<Option<FaultConfig>> {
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
