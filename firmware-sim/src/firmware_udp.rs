//! The std UDP adapter that runs the runtime's firmware state machine
//! ([`runtime::link::Firmware`]) on a socket, with the host's monotonic clock
//! as its time source.

use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use runtime::belief::{Belief, BeliefConfig, Clutter};
use runtime::detector::Detector;
use runtime::limits::MAX_IMAGE_SIDE;
use runtime::link::firmware::OnboardCamera;
pub use runtime::link::FirmwareReport;
use runtime::link::{Firmware, FirmwareConfig, Outbox, Phase};
use runtime::{Agent, Blob};

/// How often the state machine is polled when nothing arrives.
const POLL: Duration = Duration::from_millis(2);

/// What a flight controller boots with: the policy partition's contents,
/// the blob already loaded.
#[derive(Clone, Debug)]
pub struct Flashed<'a> {
    /// The validated blob.
    pub blob: Blob<'a>,
    /// The road map beside it, if any (`runtime::link::Partition::road_map`).
    pub road_map: Option<&'a [u8]>,
    /// The firmware's settings.
    pub cfg: FirmwareConfig,
    /// A camera on board, if the vehicle sends its frames.
    pub camera: Option<FlashedCamera<'a>>,
}

/// The camera on board: the detector blob and the association's settings
/// (`perception::camera_sensor::association`). The frame buffer, the
/// detector's scratch and the belief are the firmware's memory, made at
/// boot.
#[derive(Clone, Copy, Debug)]
pub struct FlashedCamera<'a> {
    /// The detector blob's bytes.
    pub detector: &'a [u8],
    /// The association's belief settings.
    pub belief: BeliefConfig,
    /// The other cars it expects.
    pub clutter: Clutter,
}

/// Flies what is `flashed` against the vehicle at `vehicle` from a socket
/// bound to `bind`, until the vehicle powers off, `stop` is set, or
/// `wall_limit` passes.
pub fn fly(
    flashed: Flashed<'_>,
    bind: SocketAddr,
    vehicle: SocketAddr,
    stop: &AtomicBool,
    wall_limit: Duration,
) -> anyhow::Result<FirmwareReport> {
    // The camera's memory first: the firmware borrows it for its life.
    let detector = match flashed.camera {
        Some(c) => Some(
            Detector::load(c.detector)
                .map_err(|e| anyhow::anyhow!("the flashed detector is refused: {e}"))?,
        ),
        None => None,
    };
    let mut frame = vec![0u8; MAX_IMAGE_SIDE * MAX_IMAGE_SIDE];
    let mut scratch = vec![0i8; detector.as_ref().map_or(0, Detector::scratch_len)];
    let mut belief = Box::new(Belief::unplaced(
        flashed
            .camera
            .map_or(BeliefConfig::for_speeds(0.0, 0.0), |c| c.belief),
    ));
    let mut fw = Firmware::new(Agent::new(flashed.blob), flashed.cfg);
    if let Some(map) = flashed.road_map {
        fw.set_road_map(map)
            .map_err(|e| anyhow::anyhow!("the flashed road map is refused: {e}"))?;
    }
    if let (Some(detector), Some(c)) = (detector, flashed.camera) {
        fw.set_camera(OnboardCamera {
            detector,
            frame: &mut frame,
            scratch: &mut scratch,
            belief: &mut belief,
            clutter: c.clutter,
        })
        .map_err(|e| anyhow::anyhow!("the camera on board is refused: {e}"))?;
    }
    let socket = UdpSocket::bind(bind)?;
    socket.connect(vehicle)?;
    socket.set_read_timeout(Some(POLL))?;
    let start = Instant::now();
    let mut buf = vec![0u8; 65_536];
    let mut out = Outbox::new();
    let send = |out: &Outbox| {
        if !out.is_empty() {
            // A vehicle not up yet refuses (ICMP); the next heartbeat tries again.
            let _ = socket.send(out);
        }
    };
    while !stop.load(Ordering::Relaxed) && !fw.phase().is_final() && start.elapsed() < wall_limit {
        let now_ms = start.elapsed().as_millis() as u64;
        out.clear();
        fw.poll(now_ms, &mut out);
        send(&out);
        match socket.recv(&mut buf) {
            Ok(n) => {
                out.clear();
                fw.on_datagram(start.elapsed().as_millis() as u64, &buf[..n], &mut out);
                send(&out);
            }
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock
                        | io::ErrorKind::TimedOut
                        | io::ErrorKind::Interrupted
                        | io::ErrorKind::ConnectionRefused
                        | io::ErrorKind::ConnectionReset
                ) => {}
            Err(e) => return Err(e.into()),
        }
    }
    if let Some(m) = fw.envelope_mismatch() {
        anyhow::bail!(
            "the vehicle is not the one the policy was trained for ({m}); the firmware did not arm it \
             (--force flies it anyway)"
        );
    }
    if let Phase::Failed(why) = fw.phase() {
        anyhow::bail!(
            "the firmware gave up setting up the vehicle: {why} ({})",
            setup_history(&fw.report().counters)
        );
    }
    Ok(fw.report())
}

/// What the firmware had been through when a set-up failed, for the error:
/// which flight, and the counters that tell a lossy link from a vehicle that
/// refuses.
pub(crate) fn setup_history(c: &runtime::link::FirmwareCounters) -> String {
    format!(
        "after {} flights; {} commands refused, {} retries, {} reboots seen, {} stale-telemetry \
         events, {} offboard losses, {} frames received, {} bad CRCs",
        c.flights,
        c.commands_refused,
        c.retries,
        c.reboots,
        c.stale_events,
        c.offboard_lost,
        c.rx.frames,
        c.rx.crc_errors,
    )
}
