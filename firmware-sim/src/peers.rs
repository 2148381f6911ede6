//! The vehicle's peers: who it talks to, and what each of them asked for.
//!
//! Every peer (the firmware, a ground station, MAVSDK) has its own stream
//! intervals (SET_MESSAGE_INTERVAL changes only the asker's), its own
//! setpoint ordering (a stale or far-future `time_boot_ms` from one sender
//! never blocks another's), its own sequence numbers, and its own reply
//! budget. A peer is registered by the first datagram that holds a frame
//! with a good checksum (garbage registers nothing), expires after
//! [`PEER_TIMEOUT_MS`] of vehicle time without one, and when the table is
//! full the least recently heard peer makes room, except the one flying the
//! vehicle in offboard and the configured remote (`--remote`), which are
//! never evicted.
//!
//! With a signing key every encoder a peer gets signs; the timestamps are
//! the vehicle's to set (`vehicle/signing.rs`).
//!
//! Sans-IO: addresses are plain values and time is the vehicle's.

use std::net::SocketAddr;

use runtime::link::mavlink::dialects::common::{
    ATTITUDE_DATA, EXTENDED_SYS_STATE_DATA, GLOBAL_POSITION_INT_DATA, GPS_RAW_INT_DATA,
    HEARTBEAT_DATA, HOME_POSITION_DATA, LOCAL_POSITION_NED_DATA, MISSION_CURRENT_DATA,
    SYSTEM_TIME_DATA, SYS_STATUS_DATA,
};
use runtime::link::mavlink::MessageData;
use runtime::link::wire;
use runtime::link::{Encoder, SigningKey};

/// Most peers telemetry is sent to at once.
pub const MAX_PEERS: usize = 8;

/// A peer not heard from for this long (vehicle milliseconds) is forgotten,
/// unless it flies the vehicle or is the configured remote.
pub const PEER_TIMEOUT_MS: u32 = 5_000;

/// Reply bytes a peer may have in hand (a parameter list, the start-up
/// requests of MAVSDK or MAVProxy).
pub const REPLY_BURST_BYTES: u32 = 4_096;

/// Reply bytes a peer earns per tick of vehicle time.
pub const REPLY_BYTES_PER_TICK: u32 = 256;

/// Reply bytes a peer earns per byte of good frames it sends: under a flood
/// of requests the replies are at most this many times the requests, plus
/// the per-tick allowance.
pub const REPLY_BYTES_PER_BYTE_IN: u32 = 2;

/// What a peer said it is in its HEARTBEAT; it picks the default streams and
/// the fence's frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PeerKind {
    /// No heartbeat yet (or another type): a ground station's streams.
    Unknown,
    /// MAV_TYPE_GCS: the full PX4 "normal" streams and a global-frame fence.
    GroundStation,
    /// MAV_TYPE_ONBOARD_CONTROLLER (the firmware): the lockstep streams
    /// only, and the fence in the local frame.
    Onboard,
}

/// The vehicle's telemetry streams.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TelemetryStream {
    /// HEARTBEAT (#0).
    Heartbeat = 0,
    /// SYS_STATUS (#1).
    SysStatus = 1,
    /// MISSION_CURRENT (#42).
    MissionCurrent = 2,
    /// LOCAL_POSITION_NED (#32).
    LocalPosition = 3,
    /// GLOBAL_POSITION_INT (#33).
    GlobalPosition = 4,
    /// GPS_RAW_INT (#24).
    GpsRaw = 5,
    /// ATTITUDE (#30).
    Attitude = 6,
    /// EXTENDED_SYS_STATE (#245).
    ExtendedSysState = 7,
    /// HOME_POSITION (#242).
    HomePosition = 8,
    /// SYSTEM_TIME (#2).
    SystemTime = 9,
}

impl TelemetryStream {
    /// Number of streams.
    pub const COUNT: usize = 10;

    /// Every stream, in index order.
    pub const ALL: [TelemetryStream; TelemetryStream::COUNT] = [
        TelemetryStream::Heartbeat,
        TelemetryStream::SysStatus,
        TelemetryStream::MissionCurrent,
        TelemetryStream::LocalPosition,
        TelemetryStream::GlobalPosition,
        TelemetryStream::GpsRaw,
        TelemetryStream::Attitude,
        TelemetryStream::ExtendedSysState,
        TelemetryStream::HomePosition,
        TelemetryStream::SystemTime,
    ];

    /// The stream of MAVLink message `id`.
    pub fn of_message(id: u32) -> Option<TelemetryStream> {
        TelemetryStream::ALL
            .into_iter()
            .find(|s| s.message_id() == id)
    }

    /// Its message id.
    pub const fn message_id(self) -> u32 {
        match self {
            TelemetryStream::Heartbeat => HEARTBEAT_DATA::ID,
            TelemetryStream::SysStatus => SYS_STATUS_DATA::ID,
            TelemetryStream::MissionCurrent => MISSION_CURRENT_DATA::ID,
            TelemetryStream::LocalPosition => LOCAL_POSITION_NED_DATA::ID,
            TelemetryStream::GlobalPosition => GLOBAL_POSITION_INT_DATA::ID,
            TelemetryStream::GpsRaw => GPS_RAW_INT_DATA::ID,
            TelemetryStream::Attitude => ATTITUDE_DATA::ID,
            TelemetryStream::ExtendedSysState => EXTENDED_SYS_STATE_DATA::ID,
            TelemetryStream::HomePosition => HOME_POSITION_DATA::ID,
            TelemetryStream::SystemTime => SYSTEM_TIME_DATA::ID,
        }
    }

    /// Default interval for a peer of `kind`, vehicle milliseconds; `None`
    /// is off. The first four are the lockstep protocol's, for everyone;
    /// the others are PX4's ground-station streams (position and attitude
    /// every tick, the rest at 1 Hz), off for the firmware.
    pub fn default_interval(self, kind: PeerKind, tick_ms: u32) -> Option<u32> {
        let gcs = kind != PeerKind::Onboard;
        match self {
            TelemetryStream::Heartbeat | TelemetryStream::MissionCurrent => Some(1000),
            // PX4's onboard link mode sends SYS_STATUS at 1 Hz; the firmware
            // reads none of it, and every tick it would be a fifth of the
            // tick's bytes on the radio.
            TelemetryStream::SysStatus if !gcs => Some(1000),
            TelemetryStream::SysStatus | TelemetryStream::LocalPosition => Some(tick_ms),
            TelemetryStream::GlobalPosition | TelemetryStream::Attitude => gcs.then_some(tick_ms),
            TelemetryStream::GpsRaw
            | TelemetryStream::ExtendedSysState
            | TelemetryStream::HomePosition
            | TelemetryStream::SystemTime => gcs.then_some(1000),
        }
    }
}

/// A setpoint as a peer sent it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReceivedSetpoint {
    /// Its `time_boot_ms` (the sender's clock, or the tick it answers).
    pub time_ms: u32,
    /// Position, local NED, metres, whatever frame it was sent in; `None`
    /// where the type mask ignores it (a velocity or acceleration setpoint).
    pub ned: Option<[f32; 3]>,
    /// Velocity, local NED, m/s: a position setpoint's feed-forward, or
    /// what a velocity setpoint flies; `None` where the type mask ignores it.
    pub vel_ned: Option<[f32; 3]>,
    /// Acceleration, local NED, m/s²: a feed-forward, or what an
    /// acceleration setpoint (neither position nor velocity) flies; `None`
    /// where the type mask ignores it.
    pub acc_ned: Option<[f32; 3]>,
    /// Vehicle time it arrived, milliseconds.
    pub received_ms: u32,
}

/// One peer.
#[derive(Debug)]
pub struct Peer {
    /// Where it is.
    pub addr: SocketAddr,
    /// What its heartbeat says it is.
    pub kind: PeerKind,
    /// The configured remote (`--remote`): sent to before it speaks, never
    /// expired or evicted.
    pub pinned: bool,
    /// Vehicle time of its last good frame; `None` before it spoke.
    pub heard_ms: Option<u32>,
    /// Interval per stream, vehicle milliseconds; `None` is off.
    pub intervals: [Option<u32>; TelemetryStream::COUNT],
    /// Streams whose interval the peer set itself (kept when its kind changes).
    pub chosen: [bool; TelemetryStream::COUNT],
    /// When each stream was last sent to it.
    pub last_sent_ms: [Option<u32>; TelemetryStream::COUNT],
    /// Its newest accepted setpoint.
    pub setpoint: Option<ReceivedSetpoint>,
    /// Reply bytes it may still be sent.
    pub credit: u32,
    /// The autopilot's frames to it (its own sequence numbers).
    pub autopilot: Encoder,
    /// The camera's frames to it.
    pub camera: Encoder,
}

impl Peer {
    fn new(addr: SocketAddr, pinned: bool, tick_ms: u32, signing: Option<SigningKey>) -> Peer {
        let kind = PeerKind::Unknown;
        let encoder = |component| {
            let mut e = Encoder::new(wire::VEHICLE_SYSTEM, component);
            if let Some(key) = signing {
                e.sign_with(key);
            }
            e
        };
        Peer {
            addr,
            kind,
            pinned,
            heard_ms: None,
            intervals: TelemetryStream::ALL.map(|s| s.default_interval(kind, tick_ms)),
            chosen: [false; TelemetryStream::COUNT],
            last_sent_ms: [None; TelemetryStream::COUNT],
            setpoint: None,
            credit: REPLY_BURST_BYTES,
            autopilot: encoder(wire::AUTOPILOT_COMPONENT),
            camera: encoder(wire::CAMERA_COMPONENT),
        }
    }

    /// Takes the kind its heartbeat declares, and that kind's default
    /// streams where it has not chosen its own.
    pub fn declare(&mut self, kind: PeerKind, tick_ms: u32) {
        if kind == self.kind {
            return;
        }
        self.kind = kind;
        for s in TelemetryStream::ALL {
            if !self.chosen[s as usize] {
                self.intervals[s as usize] = s.default_interval(kind, tick_ms);
            }
        }
    }

    /// Whether `s` is due at `now_ms`; if so, it counts as sent.
    pub fn due(&mut self, s: TelemetryStream, now_ms: u32) -> bool {
        let i = s as usize;
        let Some(interval) = self.intervals[i] else {
            return false;
        };
        let due = self.last_sent_ms[i].is_none_or(|t| now_ms.saturating_sub(t) >= interval);
        if due {
            self.last_sent_ms[i] = Some(now_ms);
        }
        due
    }
}

/// Why a peer could not be registered.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Refused {
    /// Every slot holds a peer that may not be evicted.
    Full,
}

/// The peer table.
#[derive(Debug)]
pub struct Peers {
    list: Vec<Peer>,
    tick_ms: u32,
    /// The key every peer's encoders sign with, if any.
    signing: Option<SigningKey>,
    /// Peers forgotten for silence.
    pub expired: u64,
    /// Peers evicted to make room for a new one.
    pub evicted: u64,
}

impl Peers {
    /// An empty table; `remote`, if any, is registered pinned. With
    /// `signing`, every peer's encoders sign with that key.
    pub fn new(remote: Option<SocketAddr>, tick_ms: u32, signing: Option<SigningKey>) -> Peers {
        Peers {
            list: remote
                .into_iter()
                .map(|a| Peer::new(a, true, tick_ms, signing))
                .collect(),
            tick_ms,
            signing,
            expired: 0,
            evicted: 0,
        }
    }

    /// Every peer.
    pub fn iter(&self) -> impl Iterator<Item = &Peer> {
        self.list.iter()
    }

    /// Number of peers.
    pub fn len(&self) -> usize {
        self.list.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.list.is_empty()
    }

    /// The peer at index `i` (from [`Peers::find`] or [`Peers::heard`]).
    pub fn get_mut(&mut self, i: usize) -> &mut Peer {
        &mut self.list[i]
    }

    /// The peer at `i`.
    pub fn get(&self, i: usize) -> &Peer {
        &self.list[i]
    }

    /// The index of the peer at `addr`.
    pub fn find(&self, addr: SocketAddr) -> Option<usize> {
        self.list.iter().position(|p| p.addr == addr)
    }

    /// Whether any peer has spoken.
    pub fn any_heard(&self) -> bool {
        self.list.iter().any(|p| p.heard_ms.is_some())
    }

    /// `addr` sent `bytes_in` bytes of good frames at `now_ms`: its index,
    /// registering it (and evicting the least recently heard peer that is
    /// neither pinned nor `keep` when the table is full).
    pub fn heard(
        &mut self,
        addr: SocketAddr,
        bytes_in: usize,
        now_ms: u32,
        keep: Option<SocketAddr>,
    ) -> Result<usize, Refused> {
        let i = match self.find(addr) {
            Some(i) => i,
            None => {
                if self.list.len() >= MAX_PEERS {
                    let victim = self
                        .list
                        .iter()
                        .enumerate()
                        .filter(|(_, p)| !p.pinned && Some(p.addr) != keep)
                        .min_by_key(|(_, p)| p.heard_ms)
                        .map(|(i, _)| i)
                        .ok_or(Refused::Full)?;
                    self.list.remove(victim);
                    self.evicted += 1;
                }
                self.list
                    .push(Peer::new(addr, false, self.tick_ms, self.signing));
                self.list.len() - 1
            }
        };
        let p = &mut self.list[i];
        p.heard_ms = Some(now_ms);
        let earned = u32::try_from(bytes_in)
            .unwrap_or(u32::MAX)
            .saturating_mul(REPLY_BYTES_PER_BYTE_IN);
        p.credit = p.credit.saturating_add(earned).min(REPLY_BURST_BYTES);
        Ok(i)
    }

    /// One tick passed at `now_ms`: forget peers silent for longer than
    /// [`PEER_TIMEOUT_MS`] (never the pinned one or `keep`), and give every
    /// peer its reply allowance.
    pub fn tick(&mut self, now_ms: u32, keep: Option<SocketAddr>) {
        let before = self.list.len();
        self.list.retain(|p| {
            p.pinned
                || Some(p.addr) == keep
                || p.heard_ms
                    .is_some_and(|t| now_ms.saturating_sub(t) <= PEER_TIMEOUT_MS)
        });
        self.expired += (before - self.list.len()) as u64;
        for p in &mut self.list {
            p.credit = p
                .credit
                .saturating_add(REPLY_BYTES_PER_TICK)
                .min(REPLY_BURST_BYTES);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn addr(port: u16) -> SocketAddr {
        SocketAddr::from(([127, 0, 0, 1], port))
    }

    #[test]
    fn a_full_table_evicts_the_least_recently_heard_but_never_the_pilot_or_the_remote() {
        let mut peers = Peers::new(Some(addr(14550)), 100, None);
        // The controller speaks first, then goes quiet while six others chatter.
        peers.heard(addr(1), 10, 0, None).unwrap();
        for port in 2..=7 {
            peers
                .heard(addr(port), 10, u32::from(port), Some(addr(1)))
                .unwrap();
        }
        assert_eq!(peers.len(), MAX_PEERS);
        // A ninth: the oldest evictable one (port 2) goes, not the controller (1)
        // or the remote (never heard at all).
        peers.heard(addr(8), 10, 100, Some(addr(1))).unwrap();
        assert_eq!(peers.evicted, 1);
        assert!(peers.find(addr(1)).is_some());
        assert!(peers.find(addr(14550)).is_some());
        assert!(peers.find(addr(2)).is_none());
    }

    #[test]
    fn silent_peers_expire_except_the_pilot_and_the_remote() {
        let mut peers = Peers::new(Some(addr(14550)), 100, None);
        peers.heard(addr(1), 10, 0, None).unwrap();
        peers.heard(addr(2), 10, 0, None).unwrap();
        peers.tick(PEER_TIMEOUT_MS, Some(addr(1)));
        assert_eq!(peers.len(), 3, "not yet");
        peers.tick(PEER_TIMEOUT_MS + 1, Some(addr(1)));
        assert_eq!(peers.len(), 2);
        assert_eq!(peers.expired, 1);
        assert!(peers.find(addr(2)).is_none());
    }

    #[test]
    fn a_declared_kind_sets_the_default_streams_but_keeps_chosen_ones() {
        let mut peers = Peers::new(None, 100, None);
        let i = peers.heard(addr(1), 10, 0, None).unwrap();
        let p = peers.get_mut(i);
        assert_eq!(
            p.intervals[TelemetryStream::GlobalPosition as usize],
            Some(100)
        );
        p.intervals[TelemetryStream::Attitude as usize] = Some(500);
        p.chosen[TelemetryStream::Attitude as usize] = true;
        p.declare(PeerKind::Onboard, 100);
        assert_eq!(p.intervals[TelemetryStream::GlobalPosition as usize], None);
        assert_eq!(p.intervals[TelemetryStream::Attitude as usize], Some(500));
        assert_eq!(
            p.intervals[TelemetryStream::LocalPosition as usize],
            Some(100)
        );
    }

    #[test]
    fn reply_credit_is_bounded() {
        let mut peers = Peers::new(None, 100, None);
        let i = peers.heard(addr(1), 1_000_000, 0, None).unwrap();
        assert_eq!(peers.get(i).credit, REPLY_BURST_BYTES);
        peers.get_mut(i).credit = 0;
        peers.heard(addr(1), 20, 0, None).unwrap();
        assert_eq!(peers.get(i).credit, 40);
        peers.tick(100, None);
        assert_eq!(peers.get(i).credit, 40 + REPLY_BYTES_PER_TICK);
    }
}
