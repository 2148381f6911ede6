//! A seeded UDP fault proxy: sits between the firmware and the vehicle and
//! loses, delays, duplicates, reorders and corrupts datagrams, or cuts the
//! link for a while.
//!
//! Each direction has its own thread and its own seeded PRNG, so the faults
//! a direction suffers depend only on the seed and the datagrams it carried.
//! (Which datagrams those are can still depend on thread timing in real-time
//! mode; in lockstep they do not.)

use std::collections::VecDeque;
use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// What the proxy does to the datagrams it carries.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct FaultConfig {
    /// Probability a datagram is lost.
    pub loss: f64,
    /// Probability a datagram has 1 to 3 of its bytes flipped.
    pub corrupt: f64,
    /// Probability a datagram is delivered twice.
    pub duplicate: f64,
    /// Probability a datagram is held back and delivered after the next one.
    pub reorder: f64,
    /// Each datagram is delayed by a uniform 0..=`delay_ms` milliseconds.
    pub delay_ms: u64,
    /// Drop everything from `start` to `start + duration` after the proxy starts
    /// (serialised as `{"at_s": start, "for_s": duration}`, seconds).
    #[serde(serialize_with = "cut_seconds")]
    pub cut: Option<(Duration, Duration)>,
    /// Seed of the fault draws.
    pub seed: u64,
}

impl FaultConfig {
    /// No faults at all.
    pub fn clean(seed: u64) -> FaultConfig {
        FaultConfig {
            loss: 0.0,
            corrupt: 0.0,
            duplicate: 0.0,
            reorder: 0.0,
            delay_ms: 0,
            cut: None,
            seed,
        }
    }
}

fn cut_seconds<S: serde::Serializer>(
    cut: &Option<(Duration, Duration)>,
    s: S,
) -> Result<S::Ok, S::Error> {
    #[derive(serde::Serialize)]
    struct Cut {
        at_s: f64,
        for_s: f64,
    }
    let cut = cut.map(|(at, length)| Cut {
        at_s: at.as_secs_f64(),
        for_s: length.as_secs_f64(),
    });
    serde::Serialize::serialize(&cut, s)
}

/// What one direction of the proxy did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct DirectionCounters {
    /// Datagrams received.
    pub received: u64,
    /// Datagrams delivered (duplicates included).
    pub delivered: u64,
    /// Datagrams lost on purpose.
    pub lost: u64,
    /// Datagrams with flipped bytes.
    pub corrupted: u64,
    /// Datagrams delivered twice.
    pub duplicated: u64,
    /// Datagrams held back behind the next one.
    pub reordered: u64,
    /// Datagrams dropped because the link was cut.
    pub cut: u64,
}

/// Both directions.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct ProxyCounters {
    /// Firmware to vehicle.
    pub uplink: DirectionCounters,
    /// Vehicle to firmware.
    pub downlink: DirectionCounters,
}

/// Fault draws: SplitMix64, small and seeded.
use base::SplitMix64 as Rng;

/// A running proxy: the address the firmware should talk to, and the threads.
pub struct FaultProxy {
    /// Where the firmware connects.
    pub front: SocketAddr,
    handles: Vec<JoinHandle<DirectionCounters>>,
    stop: Arc<AtomicBool>,
}

impl FaultProxy {
    /// Starts a proxy on 127.0.0.1 (ephemeral port) in front of `vehicle`.
    pub fn start(vehicle: SocketAddr, cfg: FaultConfig) -> io::Result<FaultProxy> {
        let front = UdpSocket::bind("127.0.0.1:0")?;
        let back = UdpSocket::bind("127.0.0.1:0")?;
        back.connect(vehicle)?;
        let front_addr = front.local_addr()?;
        let firmware: Arc<Mutex<Option<SocketAddr>>> = Arc::new(Mutex::new(None));
        let stop = Arc::new(AtomicBool::new(false));
        let started = Instant::now();

        let up = Direction {
            rx: front.try_clone()?,
            tx: back.try_clone()?,
            learn: true,
            firmware: firmware.clone(),
            cfg,
            rng: Rng::new(cfg.seed ^ 0x0075_7000),
            stop: stop.clone(),
            started,
        };
        let down = Direction {
            rx: back,
            tx: front,
            learn: false,
            firmware,
            cfg,
            rng: Rng::new(cfg.seed ^ 0x00d0_4e00),
            stop: stop.clone(),
            started,
        };
        let handles = vec![
            std::thread::Builder::new()
                .name("proxy-up".into())
                .spawn(move || up.run())?,
            std::thread::Builder::new()
                .name("proxy-down".into())
                .spawn(move || down.run())?,
        ];
        Ok(FaultProxy {
            front: front_addr,
            handles,
            stop,
        })
    }

    /// Stops both threads and returns what they did.
    pub fn finish(self) -> ProxyCounters {
        self.stop.store(true, Ordering::Relaxed);
        let mut it = self
            .handles
            .into_iter()
            .map(|h| h.join().unwrap_or_default());
        ProxyCounters {
            uplink: it.next().unwrap_or_default(),
            downlink: it.next().unwrap_or_default(),
        }
    }
}

struct Direction {
    rx: UdpSocket,
    tx: UdpSocket,
    /// Uplink: learn the firmware's address from what it sends. Downlink:
    /// send to that address.
    learn: bool,
    firmware: Arc<Mutex<Option<SocketAddr>>>,
    cfg: FaultConfig,
    rng: Rng,
    stop: Arc<AtomicBool>,
    started: Instant,
}

impl Direction {
    fn run(mut self) -> DirectionCounters {
        let mut c = DirectionCounters::default();
        let mut buf = vec![0u8; 65_536];
        let mut queue: VecDeque<(Instant, Vec<u8>)> = VecDeque::new();
        let mut held: Option<Vec<u8>> = None;
        let _ = self.rx.set_read_timeout(Some(Duration::from_millis(1)));
        while !self.stop.load(Ordering::Relaxed) {
            let now = Instant::now();
            while queue.front().is_some_and(|(t, _)| *t <= now) {
                if let Some((_, d)) = queue.pop_front() {
                    if self.deliver(&d) {
                        c.delivered += 1;
                    }
                }
            }
            let received = if self.learn {
                self.rx.recv_from(&mut buf).map(|(n, from)| {
                    if let Ok(mut f) = self.firmware.lock() {
                        *f = Some(from);
                    }
                    n
                })
            } else {
                self.rx.recv(&mut buf)
            };
            let Ok(n) = received else { continue };
            c.received += 1;
            let elapsed = self.started.elapsed();
            if let Some((start, len)) = self.cfg.cut {
                if elapsed >= start && elapsed < start + len {
                    c.cut += 1;
                    continue;
                }
            }
            if self.rng.chance(self.cfg.loss) {
                c.lost += 1;
                continue;
            }
            let mut d = buf[..n].to_vec();
            if self.rng.chance(self.cfg.corrupt) && !d.is_empty() {
                c.corrupted += 1;
                for _ in 0..1 + self.rng.below(3) {
                    let i = self.rng.below(d.len());
                    d[i] ^= 1 << self.rng.below(8);
                }
            }
            let copies = if self.rng.chance(self.cfg.duplicate) {
                c.duplicated += 1;
                2
            } else {
                1
            };
            let mut batch = Vec::with_capacity(3);
            if self.rng.chance(self.cfg.reorder) && held.is_none() {
                c.reordered += 1;
                held = Some(d);
            } else {
                for _ in 0..copies {
                    batch.push(d.clone());
                }
                if let Some(h) = held.take() {
                    batch.push(h);
                }
            }
            for d in batch {
                let delay =
                    Duration::from_millis(self.rng.below(self.cfg.delay_ms as usize + 1) as u64);
                if delay.is_zero() && queue.is_empty() {
                    if self.deliver(&d) {
                        c.delivered += 1;
                    }
                } else {
                    let at = Instant::now() + delay;
                    let pos = queue
                        .iter()
                        .position(|(t, _)| *t > at)
                        .unwrap_or(queue.len());
                    queue.insert(pos, (at, d));
                }
            }
        }
        c
    }

    fn deliver(&self, d: &[u8]) -> bool {
        if self.learn {
            self.tx.send(d).is_ok()
        } else {
            let to = self.firmware.lock().ok().and_then(|f| *f);
            to.is_some_and(|to| self.tx.send_to(d, to).is_ok())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_prng_is_seeded_and_uniform_enough() {
        let mut a = Rng::new(7);
        let mut b = Rng::new(7);
        let xs: Vec<u64> = (0..100).map(|_| a.next_u64()).collect();
        let ys: Vec<u64> = (0..100).map(|_| b.next_u64()).collect();
        assert_eq!(xs, ys);
        let mut r = Rng::new(1);
        let hits = (0..10_000).filter(|_| r.chance(0.1)).count();
        assert!((800..1200).contains(&hits), "{hits}");
    }
}
