//! The firmware flies the vehicle's fence in the global frame too: it asks
//! for HOME_POSITION and places each latitude and longitude through
//! `runtime::link::wire::geo`, as it would a PX4's geofence. The buildings
//! move by under a centimetre (the wire's 10⁻⁷ degree grid and the
//! projection about home rather than the origin), which is not exact: a
//! move that grazes a building can come out the other way, so the episodes
//! are close to the local fence's, not equal (seed 11 on paper-n3: visible
//! steps 423, 457, 448 against 423, 459, 448, and one collision the local
//! fence avoids). Lockstep parity with `eval` needs the local fence.

use firmware_sim::vehicle::FenceFrames;
use firmware_sim::{session, SitlConfig};
use runtime::PolicyBlob;
use world::eval::eval_episode_seed;
use world::Scenario;

fn fly(frames: FenceFrames) -> session::SitlReport {
    session::run(config(frames)).unwrap()
}

fn config(frames: FenceFrames) -> SitlConfig {
    let scenario = Scenario::load("paper-n3").unwrap();
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../policies/paper-n3.tfdqn");
    let blob = PolicyBlob::read(std::path::Path::new(path)).unwrap();
    let seeds = (0..3).map(|k| eval_episode_seed(11, k)).collect();
    let mut cfg = SitlConfig::lockstep(scenario, blob, seeds);
    cfg.fence_frames = frames;
    cfg
}

/// The arena a global fence gives is the local one to within the wire's
/// rounding: a flashed road map whose junctions lie on the arena's edge is
/// placed in it (`ROAD_MAP_SLACK_M`), and the belief flies every episode.
#[test]
fn a_global_fence_places_a_flashed_road_map() {
    let mut cfg = config(FenceFrames::Global);
    cfg.road_map = Some(perception::flashed_road_map(&cfg.scenario, &cfg.seeds).unwrap());
    let r = session::run(cfg).unwrap();
    assert_eq!(r.episodes.len(), 3);
    assert_eq!(r.firmware.counters.decisions, r.vehicle.ticks);
}

#[test]
fn a_global_fence_flies_like_the_local_one() {
    let local = fly(FenceFrames::ByPeer);
    let global = fly(FenceFrames::Global);
    assert_eq!(global.episodes.len(), local.episodes.len());
    let visible = |r: &session::SitlReport| {
        r.episodes
            .iter()
            .map(|e| u64::from(e.visible_steps))
            .sum::<u64>()
    };
    let (vg, vl) = (visible(&global) as f64, visible(&local) as f64);
    assert!(
        (vg - vl).abs() <= 0.02 * vl,
        "visible steps {vg} against {vl}"
    );
    let (l, g) = (&local.vehicle, &global.vehicle);
    // The firmware asked for home (a command more than the local run).
    assert!(g.commands_accepted > l.commands_accepted, "{g:?}");
    assert!(g.fence_items_served >= l.fence_items_served);
}
