//! Random bytes and malformed MAVLink frames sent to each side for a bounded
//! time: no panic, no stall, and the counters say what was dropped.

use std::net::UdpSocket;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use firmware_sim::firmware_udp::{fly, Flashed};
use firmware_sim::vehicle::{serve, Clock, Datagram, Outgoing, Vehicle, VehicleConfig};
use proptest::prelude::*;
use runtime::host::{default_blob, DEFAULT_SEED};
use runtime::link::mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavState, MavType, COMMAND_LONG_DATA,
    HEARTBEAT_DATA, PARAM_REQUEST_LIST_DATA,
};
use runtime::link::mavlink::MessageData;
use runtime::link::{Encoder, FirmwareConfig, Frames, Outbox, RawFrame};
use runtime::ActionSet;
use runtime::Blob;
use world::Scenario;

/// Junk datagrams, drawn from SplitMix64.
struct Junk(base::SplitMix64);

impl Junk {
    fn next(&mut self) -> u64 {
        self.0.next_u64()
    }

    /// One bad datagram of kind `i % 6`.
    fn datagram(&mut self, i: u64, enc: &mut Encoder) -> Vec<u8> {
        let len = 1 + (self.next() % 300) as usize;
        let mut out = Outbox::new();
        match i % 6 {
            // Noise.
            0 => return (0..len).map(|_| self.next() as u8).collect(),
            // Noise that starts like a MAVLink 2 frame.
            1 => {
                let mut d: Vec<u8> = (0..len).map(|_| self.next() as u8).collect();
                d[0] = 0xFD;
                return d;
            }
            // A good frame with one flipped bit (bad CRC).
            2 => {
                let _ = enc.push(&heartbeat(MavType::MAV_TYPE_GCS), &mut out);
                let at = 1 + (self.next() % (out.len() as u64 - 1)) as usize;
                out[at] ^= 1 << (self.next() % 8);
            }
            // A message id outside the dialect.
            3 => {
                let _ = enc.push_raw(
                    0x00AB_CDEF & (self.next() as u32 | 0x0F_0000),
                    0,
                    &[1, 2, 3],
                    &mut out,
                );
            }
            // A good COMMAND_LONG with a command id the dialect does not know.
            4 => {
                let mut p = [0u8; COMMAND_LONG_DATA::ENCODED_LEN];
                p[28..30].copy_from_slice(&65_000u16.to_le_bytes());
                p[30] = 1;
                p[31] = 1;
                let _ = enc.push_raw(
                    COMMAND_LONG_DATA::ID,
                    COMMAND_LONG_DATA::EXTRA_CRC,
                    &p,
                    &mut out,
                );
            }
            // A truncated frame.
            _ => {
                let _ = enc.push(&heartbeat(MavType::MAV_TYPE_GCS), &mut out);
                out.truncate(5 + (self.next() % 10) as usize);
            }
        }
        out.to_vec()
    }
}

fn heartbeat(mavtype: MavType) -> HEARTBEAT_DATA {
    HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    }
}

const FLOOD: Duration = Duration::from_millis(1500);

/// Sends `request` and reads datagrams until `want` says yes; after a flood
/// the peer's receive buffer may have overflowed and dropped the request
/// (that is UDP, not a stall), so it is sent again every half second, five
/// times at most.
fn probe(socket: &UdpSocket, request: &[u8], mut want: impl FnMut(&RawFrame<'_>) -> bool) -> bool {
    socket
        .set_read_timeout(Some(Duration::from_millis(20)))
        .unwrap();
    let mut buf = [0u8; 65_536];
    for _ in 0..5 {
        socket.send(request).unwrap();
        let deadline = Instant::now() + Duration::from_millis(500);
        while Instant::now() < deadline {
            if let Ok(n) = socket.recv(&mut buf) {
                for frame in Frames::new(&buf[..n]).flatten() {
                    if want(&frame) {
                        return true;
                    }
                }
            }
        }
    }
    false
}

#[test]
fn the_vehicle_drops_garbage_and_keeps_answering() {
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = socket.local_addr().unwrap();
    let cfg = VehicleConfig::new(Scenario::load("paper-n3").unwrap(), vec![1]);
    let stop = AtomicBool::new(false);
    let peer = UdpSocket::bind("127.0.0.1:0").unwrap();
    peer.connect(addr).unwrap();
    let report = std::thread::scope(|s| {
        let vehicle = s.spawn(|| {
            serve(
                &socket,
                Vehicle::new(cfg, true),
                Clock::Lockstep { retransmit_ms: 20 },
                &stop,
                Duration::from_secs(30),
                |_, _| {},
            )
        });
        let mut junk = Junk(base::SplitMix64::new(42));
        let mut enc = Encoder::new(255, 190);
        let start = Instant::now();
        let mut i = 0;
        while start.elapsed() < FLOOD {
            let _ = peer.send(&junk.datagram(i, &mut enc));
            i += 1;
        }
        // Still alive: an unknown command is answered UNSUPPORTED, a parameter request is answered.
        let mut out = Outbox::new();
        let mut p = [0u8; COMMAND_LONG_DATA::ENCODED_LEN];
        p[28..30].copy_from_slice(&65_000u16.to_le_bytes());
        p[30] = 1;
        p[31] = 1;
        enc.push_raw(
            COMMAND_LONG_DATA::ID,
            COMMAND_LONG_DATA::EXTRA_CRC,
            &p,
            &mut out,
        )
        .unwrap();
        // The typed COMMAND_ACK cannot hold command 65000: read the raw
        // payload (command u16, then result u8; 3 is MAV_RESULT_UNSUPPORTED).
        let unsupported = probe(&peer, &out, |f| {
            f.message_id == 77 && f.payload.get(..3) == Some(&[0xE8, 0xFD, 3][..])
        });
        out.clear();
        let req = PARAM_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
        };
        enc.push(&req, &mut out).unwrap();
        let params = probe(&peer, &out, |f| {
            matches!(f.decode(), Ok(MavMessage::PARAM_VALUE(_)))
        });
        stop.store(true, Ordering::Relaxed);
        let r = vehicle.join().unwrap().unwrap();
        eprintln!("vehicle after {i} bad datagrams: {:?}", r.counters);
        assert!(
            unsupported,
            "an unknown command id was answered MAV_RESULT_UNSUPPORTED"
        );
        assert!(params, "the vehicle still answers after the flood");
        r
    });
    let rx = report.counters.rx;
    assert!(
        rx.crc_errors > 0 && rx.unknown_messages > 0 && rx.truncated > 0 && rx.garbage_bytes > 0,
        "{rx:?}"
    );
    assert!(report.counters.commands_unsupported > 0);
}

#[test]
fn the_firmware_drops_garbage_and_keeps_flying() {
    let (_, _, blob) = default_blob(ActionSet::Paper, DEFAULT_SEED);
    let vehicle = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = vehicle.local_addr().unwrap();
    let stop = AtomicBool::new(false);
    let report = std::thread::scope(|s| {
        let fw = s.spawn(|| {
            let flashed = Flashed {
                blob: Blob::load(&blob).unwrap(),
                road_map: None,
                cfg: FirmwareConfig::default(),
                camera: None,
            };
            fly(
                flashed,
                "127.0.0.1:0".parse().unwrap(),
                addr,
                &stop,
                Duration::from_secs(30),
            )
        });
        // The firmware speaks first (its heartbeat): that is its address.
        vehicle
            .set_read_timeout(Some(Duration::from_secs(2)))
            .unwrap();
        let mut buf = [0u8; 4096];
        let (_, firmware) = vehicle.recv_from(&mut buf).unwrap();
        vehicle.connect(firmware).unwrap();
        let mut junk = Junk(base::SplitMix64::new(7));
        let mut enc = Encoder::new(1, 1);
        let start = Instant::now();
        let mut i = 0;
        while start.elapsed() < FLOOD {
            let _ = vehicle.send(&junk.datagram(i, &mut enc));
            i += 1;
        }
        // Still alive: a vehicle heartbeat gets the parameter request.
        let mut out = Datagram::new();
        let mut hb = heartbeat(MavType::MAV_TYPE_QUADROTOR);
        hb.autopilot = MavAutopilot::MAV_AUTOPILOT_PX4;
        enc.push(&hb, &mut out).unwrap();
        let asked = probe(&vehicle, &out, |f| {
            matches!(f.decode(), Ok(MavMessage::PARAM_REQUEST_LIST(_)))
        });
        stop.store(true, Ordering::Relaxed);
        let r = fw.join().unwrap().unwrap();
        eprintln!("firmware after {i} bad datagrams: {:?}", r.counters);
        assert!(asked, "the firmware still answers after the flood");
        r
    });
    let rx = report.counters.rx;
    assert!(
        rx.crc_errors > 0 && rx.unknown_messages > 0 && rx.truncated > 0 && rx.garbage_bytes > 0,
        "{rx:?}"
    );
    assert!(
        rx.malformed > 0,
        "the unknown command id is a decode failure on the firmware: {rx:?}"
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn the_vehicle_core_never_panics(datagrams in proptest::collection::vec(proptest::collection::vec(any::<u8>(), 0..300), 1..20)) {
        let cfg = VehicleConfig::new(Scenario::load("paper-n3").unwrap(), vec![1]);
        let mut v = Vehicle::new(cfg, false);
        let mut out = Datagram::new();
        let mut telemetry = Outgoing::new();
        let from = std::net::SocketAddr::from(([127, 0, 0, 1], 14550));
        for d in &datagrams {
            out.clear();
            v.on_datagram(from, d, &mut out);
            v.tick(&mut telemetry);
        }
        prop_assert!(!v.armed());
    }
}

#[test]
fn mav_cmd_unknown_to_the_vehicle_is_unsupported_not_ignored() {
    let cfg = VehicleConfig::new(Scenario::load("paper-n3").unwrap(), vec![1]);
    let mut v = Vehicle::new(cfg, false);
    let mut enc = Encoder::new(255, 190);
    let mut out = Outbox::new();
    let cmd = COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_DO_SET_SERVO,
        target_system: 1,
        target_component: 1,
        ..COMMAND_LONG_DATA::default()
    };
    enc.push(&cmd, &mut out).unwrap();
    let mut reply = Datagram::new();
    v.on_datagram(
        std::net::SocketAddr::from(([127, 0, 0, 1], 14550)),
        &out,
        &mut reply,
    );
    let acks: Vec<_> = Frames::new(&reply)
        .flatten()
        .filter_map(|f| f.decode().ok())
        .collect();
    assert!(
        matches!(&acks[..], [MavMessage::COMMAND_ACK(a)] if a.command == MavCmd::MAV_CMD_DO_SET_SERVO
        && a.result == runtime::link::mavlink::dialects::common::MavResult::MAV_RESULT_UNSUPPORTED)
    );
}
