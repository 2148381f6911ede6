//! Both halves over real loopback UDP sockets, in one process: the vehicle,
//! the firmware, and optionally the fault proxy between them, each on its own
//! thread. This is what `tfdqn sitl run`, `tfdqn bench sitl` and the tests use.
//! The firmware runs on a thread of this process, or on an emulated
//! Cortex-M4F ([`Processor::Qemu`]) behind a serial-to-UDP bridge.

use std::net::SocketAddr;
use std::net::UdpSocket;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context as _;
use runtime::link::{FirmwareConfig, Partition, PartitionCamera};
use runtime::PolicyBlob;
use world::metrics::EpisodeMetrics;
use world::Scenario;

use crate::fault_proxy::{FaultConfig, FaultProxy, ProxyCounters};
use crate::firmware_udp::{fly, FirmwareReport, Flashed, FlashedCamera};
use crate::qemu::{self, PilCounters, Qemu};
use crate::vehicle::{serve, Clock, FenceFrames, Vehicle, VehicleConfig, VehicleCounters};

/// The lockstep vehicle's wait before it sends a tick again to a firmware
/// on QEMU with a camera on board, milliseconds (see `run_with`).
pub const QEMU_CAMERA_RETRANSMIT_MS: u64 = 15_000;

/// Where the firmware runs.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum Processor {
    /// On a thread of this process, on a UDP socket of its own.
    #[default]
    Host,
    /// On QEMU's Cortex-M4F, over its UART.
    Qemu(Qemu),
}

/// One SITL run.
#[derive(Clone, Debug)]
pub struct SitlConfig {
    /// The world.
    pub scenario: Scenario,
    /// The validated policy.
    pub blob: PolicyBlob,
    /// Episode seeds (`world::eval::eval_episode_seed(seed, k)` for parity with `eval`).
    pub seeds: Vec<u64>,
    /// Lockstep or real time.
    pub clock: Clock,
    /// Vehicle time per tick, milliseconds.
    pub tick_ms: u32,
    /// Faults between the halves, if any.
    pub faults: Option<FaultConfig>,
    /// The firmware's timing and settings. Its signing key
    /// (`firmware.signing`) is the vehicle's too: both halves sign and
    /// verify with the one secret.
    pub firmware: FirmwareConfig,
    /// Where the firmware runs.
    pub processor: Processor,
    /// Give up after this much wall time.
    pub wall_limit: Duration,
    /// The fence's frame as the vehicle serves it (the firmware's peer
    /// gets the local frame unless this is [`FenceFrames::Global`]).
    pub fence_frames: FenceFrames,
    /// The road map flashed beside the blob (`perception::flashed_road_map`
    /// of the scenario), if the firmware flies with one: its sweep then
    /// searches the belief (`eval --belief-sweep`).
    pub road_map: Option<Vec<u8>>,
    /// A camera on board (`sitl run --sensor camera`): the vehicle sends
    /// its frames and the firmware detects the target in them. Needs
    /// `road_map`.
    pub camera: Option<SitlCamera>,
}

/// The camera of a SITL run with the firmware detecting.
#[derive(Clone, Debug)]
pub struct SitlCamera {
    /// The camera the vehicle draws with, its look-alike traffic included.
    pub spec: world::camera::CameraSpec,
    /// The detector blob flashed beside the policy.
    pub detector: Vec<u8>,
    /// The association's belief settings and clutter
    /// (`perception::camera_sensor::association`).
    pub belief: runtime::belief::BeliefConfig,
    /// The other cars the association expects.
    pub clutter: runtime::belief::Clutter,
}

impl SitlConfig {
    /// Lockstep at the scenario's own decision rate (a multicopter's
    /// `tick_ms`, else 10 Hz vehicle time), no faults, a generous wall
    /// limit. The firmware's velocity feed-forward covers the move in one
    /// tick of this period, so a multicopter flown at another one flies
    /// other episodes than `eval`.
    pub fn lockstep(scenario: Scenario, blob: PolicyBlob, seeds: Vec<u64>) -> SitlConfig {
        let tick_ms = scenario.dynamics.multicopter().map_or(100, |m| m.tick_ms);
        SitlConfig {
            scenario,
            blob,
            seeds,
            clock: Clock::Lockstep { retransmit_ms: 50 },
            tick_ms,
            faults: None,
            firmware: FirmwareConfig::default(),
            processor: Processor::Host,
            wall_limit: Duration::from_secs(600),
            fence_frames: FenceFrames::ByPeer,
            road_map: None,
            camera: None,
        }
    }
}

/// What a SITL run produced.
#[derive(Clone, Debug)]
pub struct SitlReport {
    /// Per-episode metrics, from the vehicle's world.
    pub episodes: Vec<EpisodeMetrics>,
    /// The vehicle's link statistics.
    pub vehicle: VehicleCounters,
    /// The firmware's.
    pub firmware: FirmwareReport,
    /// The proxy's, when there was one.
    pub proxy: Option<ProxyCounters>,
    /// The bridge's and the target's, when the firmware ran on QEMU.
    pub pil: Option<PilCounters>,
    /// Wall time of the vehicle's run, seconds.
    pub wall_s: f64,
}

impl SitlReport {
    /// World ticks flown per wall second.
    pub fn ticks_per_s(&self) -> f64 {
        if self.wall_s > 0.0 {
            self.vehicle.ticks as f64 / self.wall_s
        } else {
            0.0
        }
    }
}

/// Runs a SITL session to the end of its episodes.
pub fn run(cfg: SitlConfig) -> anyhow::Result<SitlReport> {
    run_with(cfg, |_, _| {})
}

/// [`run`], calling `on_episode` as each episode finishes.
pub fn run_with(
    cfg: SitlConfig,
    on_episode: impl FnMut(usize, &EpisodeMetrics) + Send,
) -> anyhow::Result<SitlReport> {
    let socket = UdpSocket::bind("127.0.0.1:0").context("binding the vehicle's socket")?;
    let vehicle_addr = socket.local_addr()?;
    let proxy = match cfg.faults {
        Some(f) => Some(FaultProxy::start(vehicle_addr, f).context("starting the fault proxy")?),
        None => None,
    };
    let firmware_target: SocketAddr = proxy.as_ref().map_or(vehicle_addr, |p| p.front);
    let stop = Arc::new(AtomicBool::new(false));
    let mut vcfg = VehicleConfig::new(cfg.scenario.clone(), cfg.seeds.clone());
    vcfg.tick_ms = cfg.tick_ms;
    vcfg.fence_frames = cfg.fence_frames;
    vcfg.signing = cfg.firmware.signing;
    vcfg.camera = cfg.camera.as_ref().map(|c| c.spec);
    let lockstep = matches!(cfg.clock, Clock::Lockstep { .. });
    let vehicle = Vehicle::new(vcfg, lockstep);
    // QEMU's UART takes a byte at a time, tens of kilobytes a second: a
    // tick with its camera frame (about 11 KB) takes a few tenths of a
    // second to cross it. Sent again every 50 ms, the tick would pile
    // copies of its frame up in the line faster than the target reads
    // them, and the fence download's replies would wait behind them until
    // its set-up gave up; and a tick sent again while the line is slow
    // (a loaded host) puts another frame in it, which slows it further.
    // The bridge's line is TCP and loses nothing, so the tick is only
    // sent again after a wait the line never takes; and
    // the firmware takes telemetry for stale only after twice that wait,
    // as it otherwise does after ten resend periods: a lockstep vehicle
    // that waits for its answer is not a vehicle that went silent.
    let slow_line = cfg.camera.is_some() && matches!(cfg.processor, Processor::Qemu(_));
    let clock = match cfg.clock {
        Clock::Lockstep { retransmit_ms } if slow_line => Clock::Lockstep {
            retransmit_ms: retransmit_ms.max(QEMU_CAMERA_RETRANSMIT_MS),
        },
        clock => clock,
    };
    let mut fw_cfg = cfg.firmware;
    if slow_line {
        fw_cfg.stale_ms = fw_cfg.stale_ms.max(2 * QEMU_CAMERA_RETRANSMIT_MS);
    }

    let (vehicle_result, firmware_result) = std::thread::scope(|s| {
        let fw_stop = stop.clone();
        let blob = cfg.blob.blob().clone();
        let limit = cfg.wall_limit + Duration::from_secs(5);
        let processor = &cfg.processor;
        let bytes = cfg.blob.bytes();
        let road_map = cfg.road_map.as_deref();
        let camera = cfg.camera.as_ref().map(|c| FlashedCamera {
            detector: &c.detector,
            belief: c.belief,
            clutter: c.clutter,
        });
        let firmware = std::thread::Builder::new()
            .name("firmware".into())
            .spawn_scoped(s, move || {
                let flown = match processor {
                    Processor::Host => {
                        let bind: SocketAddr = ([127, 0, 0, 1], 0).into();
                        let flashed = Flashed {
                            blob,
                            road_map,
                            cfg: fw_cfg,
                            camera,
                        };
                        fly(flashed, bind, firmware_target, &fw_stop, limit).map(|f| (f, None))
                    }
                    Processor::Qemu(q) => {
                        let partition = Partition {
                            config: fw_cfg,
                            blob: bytes,
                            road_map,
                            camera: camera.map(|c| PartitionCamera {
                                detector: c.detector,
                                belief: c.belief,
                                clutter: c.clutter,
                            }),
                        };
                        qemu::fly(q, &partition, firmware_target, &fw_stop, limit)
                            .map(|r| (r.firmware, Some(r.pil)))
                    }
                };
                // A firmware that gave up (a vehicle it must not fly) ends
                // the session instead of leaving the vehicle waiting.
                if flown.is_err() {
                    fw_stop.store(true, Ordering::Relaxed);
                }
                flown
            })
            .map_err(anyhow::Error::from);
        let v = serve(&socket, vehicle, clock, &stop, cfg.wall_limit, on_episode);
        stop.store(true, Ordering::Relaxed);
        let f = match firmware {
            Ok(h) => h
                .join()
                .unwrap_or_else(|_| Err(anyhow::anyhow!("the firmware thread panicked"))),
            Err(e) => Err(e),
        };
        (v, f)
    });
    let proxy = proxy.map(FaultProxy::finish);
    // The firmware's error first: the vehicle's is then only that it was stopped.
    let (firmware, pil) = firmware_result?;
    let vehicle = vehicle_result?;
    Ok(SitlReport {
        episodes: vehicle.episodes,
        vehicle: vehicle.counters,
        firmware,
        proxy,
        pil,
        wall_s: vehicle.wall_s,
    })
}
