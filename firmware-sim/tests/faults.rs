//! Faults between the halves: loss, corruption, duplication, reordering,
//! delay, and a cut link. Real sockets through the seeded fault proxy.

use std::sync::OnceLock;
use std::time::Duration;

use proptest::prelude::*;

use firmware_sim::{session, Clock, FaultConfig, SitlConfig, SitlReport};
use runtime::host::{default_blob, DEFAULT_SEED};
use runtime::ActionSet;
use world::eval::eval_episode_seed;
use world::Scenario;

fn config(episodes: u64) -> SitlConfig {
    let (_, _, bytes) = default_blob(ActionSet::Paper, DEFAULT_SEED);
    let blob = runtime::PolicyBlob::from_vec("random.tfdqn", bytes).unwrap();
    let seeds = (0..episodes).map(|k| eval_episode_seed(3, k)).collect();
    let mut cfg = SitlConfig::lockstep(Scenario::load("paper-n3").unwrap(), blob, seeds);
    cfg.wall_limit = Duration::from_secs(120);
    cfg
}

/// `config` on a scenario cut to `t_max` ticks.
fn short(scenario: &str, t_max: u32, episodes: u64, seed: u64) -> SitlConfig {
    let mut cfg = config(episodes);
    let mut s = Scenario::load(scenario).unwrap();
    s.t_max = t_max;
    cfg.scenario = s;
    cfg.seeds = (0..episodes).map(|k| eval_episode_seed(seed, k)).collect();
    // The random-weights blob carries the paper's envelope; urban-hard's
    // vehicle climbs higher.
    cfg.firmware.force_envelope = true;
    // Lost fence items are asked for again sooner: moving buildings make a
    // download of every tick, and lockstep only changes the wall time.
    cfg.firmware.retry_ms = 50;
    cfg
}

fn real_time(cfg: &mut SitlConfig, speed: f64) {
    cfg.clock = Clock::RealTime { speed };
    cfg.tick_ms = 100;
}

#[test]
fn lockstep_survives_loss_duplication_and_reordering_exactly() {
    let clean = session::run(config(2)).unwrap();
    let mut cfg = config(2);
    cfg.faults = Some(FaultConfig {
        loss: 0.1,
        duplicate: 0.05,
        reorder: 0.05,
        delay_ms: 1,
        ..FaultConfig::clean(11)
    });
    let faulty = session::run(cfg).unwrap();
    // Lockstep only advances on an answer, and unanswered ticks are sent again,
    // so whole lost datagrams change nothing but the wall time.
    assert_eq!(faulty.episodes, clean.episodes);
    let proxy = faulty.proxy.unwrap();
    assert!(proxy.uplink.lost + proxy.downlink.lost > 0);
    assert!(faulty.vehicle.lockstep_retransmits > 0);
}

#[test]
fn ten_percent_loss_and_corruption_degrade_gracefully() {
    let mut cfg = config(1);
    real_time(&mut cfg, 50.0);
    cfg.faults = Some(FaultConfig {
        loss: 0.1,
        corrupt: 0.1,
        ..FaultConfig::clean(5)
    });
    let r: SitlReport = session::run(cfg).unwrap();
    assert_eq!(r.episodes.len(), 1, "the episode completes");
    assert_eq!(r.episodes[0].steps, 500);
    let proxy = r.proxy.unwrap();
    let corrupted = proxy.uplink.corrupted + proxy.downlink.corrupted;
    assert!(corrupted > 0);
    // Flipped bytes land in a frame's checksummed span (counted as a CRC
    // error) or in a start marker (garbage, the frame is lost): never decoded.
    let crc = r.vehicle.rx.crc_errors + r.firmware.counters.rx.crc_errors;
    assert!(crc > 0, "corruption shows up as CRC errors");
    assert!(crc <= 3 * corrupted);
    assert!(
        r.firmware.counters.decisions > 300,
        "{:?}",
        r.firmware.counters
    );
}

#[test]
fn a_three_second_cut_fails_safe_and_both_sides_recover() {
    let mut cfg = config(1);
    // 10 Hz at 10x: 10 ms of wall time per tick, a 500-tick episode in 5 s.
    real_time(&mut cfg, 10.0);
    cfg.faults = Some(FaultConfig {
        cut: Some((Duration::from_millis(1500), Duration::from_secs(3))),
        ..FaultConfig::clean(2)
    });
    let r = session::run(cfg).unwrap();
    assert_eq!(r.episodes.len(), 1);
    let (v, f) = (&r.vehicle, &r.firmware.counters);
    assert!(v.failsafe_events >= 1, "the vehicle failed safe: {v:?}");
    assert!(f.stale_events >= 1, "the firmware held: {f:?}");
    assert!(f.offboard_lost >= 1, "the firmware saw the failsafe: {f:?}");
    assert!(
        f.offboard_engaged >= 2,
        "offboard was engaged again after the cut: {f:?}"
    );
    let proxy = r.proxy.unwrap();
    assert!(proxy.uplink.cut > 0 && proxy.downlink.cut > 0);
    // About 300 of the 500 ticks passed in the cut or in failsafe hold.
    assert!(f.decisions > 100 && f.decisions < 450, "{f:?}");
}

/// Corrupted datagrams in lockstep: a tick whose camera report or fence
/// stamp was lost is waited for (the vehicle sends the tick again), never
/// decided without it, so the episodes are the fault-free ones, moving
/// buildings (a fence download every tick) included.
#[test]
fn lockstep_is_exact_under_loss_and_corruption() {
    for (scenario, t_max) in [("paper-n3", 150), ("urban-hard", 25)] {
        let clean = session::run(short(scenario, t_max, 1, 9)).unwrap();
        let mut cfg = short(scenario, t_max, 1, 9);
        cfg.faults = Some(FaultConfig {
            loss: 0.05,
            corrupt: 0.1,
            ..FaultConfig::clean(13)
        });
        let faulty = session::run(cfg).unwrap();
        assert_eq!(faulty.episodes, clean.episodes, "{scenario}");
        let proxy = faulty.proxy.unwrap();
        assert!(proxy.uplink.corrupted + proxy.downlink.corrupted > 0);
        let crc = faulty.vehicle.rx.crc_errors + faulty.firmware.counters.rx.crc_errors;
        assert!(crc > 0, "{scenario}: corruption shows up as CRC errors");
    }
}

/// Faults from the first datagram: set-up (parameters, fence, arm,
/// takeoff, the offboard request) loses requests and answers too, and
/// retries them until each step is done; a tick that followed a lost
/// set-up reply is the same tick. Heavy loss, so that every step loses
/// something: the episode is still the clean one.
#[test]
fn set_up_under_heavy_loss_retries_and_flies_the_clean_episode() {
    let clean = session::run(short("paper-n3", 30, 1, 5)).unwrap();
    let mut cfg = short("paper-n3", 30, 1, 5);
    cfg.faults = Some(FaultConfig {
        loss: 0.3,
        corrupt: 0.1,
        ..FaultConfig::clean(3)
    });
    let faulty = session::run(cfg).unwrap();
    assert_eq!(faulty.episodes, clean.episodes);
    let f = &faulty.firmware.counters;
    assert!(
        f.retries > 0,
        "set-up lost something and asked again: {f:?}"
    );
    assert_eq!(f.decisions, 30, "one decision a tick: {f:?}");
}

fn clean_paper_run() -> &'static Vec<world::metrics::EpisodeMetrics> {
    static CLEAN: OnceLock<Vec<world::metrics::EpisodeMetrics>> = OnceLock::new();
    CLEAN.get_or_init(|| session::run(short("paper-n3", 80, 1, 21)).unwrap().episodes)
}

proptest! {
    // Each case flies a real session over sockets (about a second).
    #![proptest_config(ProptestConfig { cases: 6, ..ProptestConfig::default() })]

    /// Any fault schedule (loss, corruption, duplication, reordering,
    /// delay, a cut) changes a lockstep episode's wall time, never its outcome.
    #[test]
    fn lockstep_episodes_equal_the_fault_free_run_under_any_schedule(
        loss in 0.0f64..0.12,
        corrupt in 0.0f64..0.12,
        duplicate in 0.0f64..0.1,
        reorder in 0.0f64..0.1,
        delay_ms in 0u64..4,
        cut in proptest::option::of((100u64..600, 100u64..900)),
        seed in 0u64..1000,
    ) {
        let mut cfg = short("paper-n3", 80, 1, 21);
        cfg.faults = Some(FaultConfig {
            loss,
            corrupt,
            duplicate,
            reorder,
            delay_ms,
            cut: cut.map(|(at, len)| (Duration::from_millis(at), Duration::from_millis(len))),
            seed,
        });
        let faulty = session::run(cfg).unwrap();
        prop_assert_eq!(&faulty.episodes, clean_paper_run());
    }
}

/// The schedule the property above once found: offboard engaged while a
/// tick waited (the request was retried), and corruption took the shield
/// report of the firmware's first decision but not its setpoint. The
/// vehicle waits for the report (it comes with the answer sent again),
/// where it used to take the decision for a hold and leave the firmware
/// one decision ahead of the world.
#[test]
fn a_first_decision_whose_report_was_corrupted_is_still_flown() {
    let mut cfg = short("paper-n3", 80, 1, 21);
    cfg.faults = Some(FaultConfig {
        loss: 0.028314714599517444,
        corrupt: 0.02017756339286475,
        duplicate: 0.04716165775153671,
        reorder: 0.06368978458631852,
        delay_ms: 1,
        cut: None,
        seed: 361,
    });
    let faulty = session::run(cfg).unwrap();
    assert_eq!(&faulty.episodes, clean_paper_run());
    assert_eq!(
        faulty.firmware.counters.decisions, 80,
        "one decision a tick"
    );
}
