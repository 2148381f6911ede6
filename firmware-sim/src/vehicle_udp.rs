//! The std UDP adapter that runs the simulated autopilot's protocol core
//! ([`Vehicle`]) on a socket, under one of two clocks ([`Clock`]): the twin
//! of [`crate::firmware_udp`], and the only place the vehicle meets a
//! socket or the wall clock (its ticks in real time, its lockstep
//! retransmissions, and once, at the start, the epoch of its signing
//! timestamps).

use std::io;
use std::net::UdpSocket;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use world::metrics::EpisodeMetrics;

use crate::vehicle::{Clock, Datagram, Outgoing, Vehicle, VehicleCounters};

/// What [`serve`] hands back.
#[derive(Clone, Debug)]
pub struct VehicleReport {
    /// Metrics of every finished episode.
    pub episodes: Vec<EpisodeMetrics>,
    /// Link statistics.
    pub counters: VehicleCounters,
    /// Wall time from the first tick to the last, seconds.
    pub wall_s: f64,
}

/// Why [`serve`] stopped early.
#[derive(Debug)]
pub enum ServeError {
    /// The socket failed.
    Io(io::Error),
    /// The wall-clock limit passed before every episode was flown.
    TimedOut {
        /// Episodes finished.
        episodes_done: usize,
        /// World tick of the episode in progress.
        tick: u32,
        /// What was flown and counted until then.
        report: Box<VehicleReport>,
    },
}

impl std::fmt::Display for ServeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ServeError::Io(e) => write!(f, "vehicle socket: {e}"),
            ServeError::TimedOut {
                episodes_done,
                tick,
                ..
            } => write!(
                f,
                "the vehicle ran out of wall time after {episodes_done} episodes (tick {tick} of the next): is the firmware connected?"
            ),
        }
    }
}

impl std::error::Error for ServeError {}

impl From<io::Error> for ServeError {
    fn from(e: io::Error) -> ServeError {
        ServeError::Io(e)
    }
}

/// MAVLink signing's epoch, 2015-01-01 00:00 UTC, in Unix seconds.
const SIGNING_EPOCH_UNIX_S: u64 = 1_420_070_400;

/// The wall clock now as a MAVLink signing timestamp: 10 µs units since
/// 2015-01-01 UTC (0 for a clock set before then).
fn signing_time_now() -> u64 {
    let since_unix = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap_or_default();
    let since_2015 = since_unix.saturating_sub(Duration::from_secs(SIGNING_EPOCH_UNIX_S));
    u64::try_from(since_2015.as_micros() / 10).unwrap_or(u64::MAX)
}

fn is_timeout(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut | io::ErrorKind::Interrupted
    )
}

/// Runs `vehicle` on `socket` until every episode is flown, `stop` is set or
/// `wall_limit` passes. Telemetry goes to every peer that has sent a good
/// frame (like PX4's `udpin`) and to the configured remote from the start
/// (PX4's `-o`); replies go to the peer that asked. `on_episode` is called
/// with each finished episode's metrics.
pub fn serve(
    socket: &UdpSocket,
    mut vehicle: Vehicle,
    clock: Clock,
    stop: &AtomicBool,
    wall_limit: Duration,
    mut on_episode: impl FnMut(usize, &EpisodeMetrics),
) -> Result<VehicleReport, ServeError> {
    // The signing timestamps' epoch: the vehicle boots now.
    vehicle.set_signing_epoch(signing_time_now());
    let mut buf = vec![0u8; 65_536];
    let mut reply = Datagram::new();
    let mut telemetry = Outgoing::new();
    let started = Instant::now();
    let deadline = started + wall_limit;
    let poll = Duration::from_millis(50);
    let tick_wall = match clock {
        Clock::RealTime { speed } => {
            let speed = if speed.is_finite() && speed > 0.0 {
                speed
            } else {
                1.0
            };
            Some(Duration::from_secs_f64(
                f64::from(vehicle.tick_ms().max(1)) / 1000.0 / speed,
            ))
        }
        Clock::Lockstep { .. } => None,
    };
    let retransmit = match clock {
        Clock::Lockstep { retransmit_ms } => Duration::from_millis(retransmit_ms.max(1)),
        Clock::RealTime { .. } => poll,
    };

    let mut receive = |vehicle: &mut Vehicle, timeout: Duration| -> io::Result<bool> {
        socket.set_read_timeout(Some(timeout.max(Duration::from_micros(100))))?;
        match socket.recv_from(&mut buf) {
            Ok((n, from)) => {
                reply.clear();
                vehicle.on_datagram(from, &buf[..n], &mut reply);
                if !reply.is_empty() {
                    match socket.send_to(&reply, from) {
                        Ok(n) => vehicle.count_sent(from, n),
                        Err(_) => vehicle.count_send_error(),
                    }
                }
                Ok(true)
            }
            Err(e) if is_timeout(&e) => Ok(false),
            // A peer that went away (ICMP port unreachable) is not our failure.
            Err(e)
                if e.kind() == io::ErrorKind::ConnectionRefused
                    || e.kind() == io::ErrorKind::ConnectionReset =>
            {
                Ok(false)
            }
            Err(e) => Err(e),
        }
    };
    let send = |vehicle: &mut Vehicle, out: &Outgoing| {
        for (to, d) in out {
            if !d.is_empty() {
                match socket.send_to(d, to) {
                    Ok(n) => vehicle.count_sent(*to, n),
                    Err(_) => vehicle.count_send_error(),
                }
            }
        }
    };
    let report = |vehicle: &Vehicle| VehicleReport {
        episodes: vehicle.results().to_vec(),
        counters: vehicle.counters(),
        wall_s: started.elapsed().as_secs_f64(),
    };

    let mut next_tick = Instant::now();
    let mut greeted: Option<Instant> = None;
    let mut episodes_seen = 0;
    loop {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        if Instant::now() > deadline {
            return Err(ServeError::TimedOut {
                episodes_done: vehicle.results().len(),
                tick: vehicle.world().tick(),
                report: Box::new(report(&vehicle)),
            });
        }
        if tick_wall.is_none() && !vehicle.heard_any() {
            // Lockstep: no simulated time passes before someone speaks; a
            // configured remote is greeted once a second meanwhile.
            if greeted.is_none_or(|t| t.elapsed() >= Duration::from_secs(1)) {
                vehicle.heartbeats(&mut telemetry);
                send(&mut vehicle, &telemetry);
                greeted = Some(Instant::now());
            }
            receive(&mut vehicle, poll)?;
            continue;
        }
        vehicle.tick(&mut telemetry);
        while episodes_seen < vehicle.results().len() {
            on_episode(episodes_seen, &vehicle.results()[episodes_seen]);
            episodes_seen += 1;
        }
        send(&mut vehicle, &telemetry);
        if vehicle.finished() {
            // Say so a few times: UDP may lose one.
            for _ in 0..3 {
                vehicle.heartbeats(&mut telemetry);
                send(&mut vehicle, &telemetry);
            }
            break;
        }
        match tick_wall {
            None => {
                let mut sent_at = Instant::now();
                while !vehicle.answered()
                    && !stop.load(Ordering::Relaxed)
                    && Instant::now() < deadline
                {
                    let wait = retransmit.saturating_sub(sent_at.elapsed());
                    if !receive(&mut vehicle, wait)? && sent_at.elapsed() >= retransmit {
                        vehicle.count_lockstep_retransmit();
                        vehicle.repeat_tick(&mut telemetry);
                        send(&mut vehicle, &telemetry);
                        sent_at = Instant::now();
                    }
                }
            }
            Some(period) => {
                next_tick += period;
                let now = Instant::now();
                if next_tick < now {
                    // Running late (a slow machine): do not try to catch up in a burst.
                    next_tick = now;
                }
                while Instant::now() < next_tick {
                    let wait = next_tick.saturating_duration_since(Instant::now());
                    receive(&mut vehicle, wait)?;
                }
            }
        }
    }
    Ok(report(&vehicle))
}
