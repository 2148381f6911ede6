//! Lockstep SITL gives exactly the metrics of the in-process evaluator (the
//! code behind `tfdqn eval --policy X.tfdqn`) for the same scenario, policy
//! and seeds.

use firmware_sim::{session, SitlConfig};
use perception::{BlobPolicy, FlashedMapError, Search};
use runtime::host::{default_blob, DEFAULT_SEED};
use runtime::{ActionSet, PolicyBlob};
use world::eval::{eval_episode_seed, evaluate};
use world::{Scenario, World};

fn check(scenario: &str, episodes: u64, seed: u64) {
    let scenario = Scenario::load(scenario).unwrap();
    let (_, _, bytes) = default_blob(ActionSet::Paper, DEFAULT_SEED);
    let blob = PolicyBlob::from_vec("random.tfdqn", bytes).unwrap();
    let mut policy = BlobPolicy::new(&blob);
    let mut world = World::new(scenario.clone());
    let expected = evaluate(&mut world, &mut policy, episodes, seed, |_| {});

    let seeds = (0..episodes).map(|k| eval_episode_seed(seed, k)).collect();
    let mut cfg = SitlConfig::lockstep(scenario, blob, seeds);
    // The random-weights blob carries the paper's envelope; urban-hard's
    // vehicle climbs higher, over more levels.
    cfg.firmware.force_envelope = true;
    let report = session::run(cfg).unwrap();
    assert_eq!(report.episodes.len(), expected.len());
    for (k, (got, want)) in report.episodes.iter().zip(&expected).enumerate() {
        assert_eq!(got, want, "episode {k}");
    }
    let v = &report.vehicle;
    assert_eq!(v.rx.crc_errors, 0);
    assert_eq!(v.failsafe_events, 0);
    assert_eq!(report.firmware.counters.decisions, report.vehicle.ticks);
    // One download a layout, moving buildings or not: they travel as the
    // tick's TRK_MOVES, not as a new fence.
    assert_eq!(report.firmware.counters.fence_downloads, episodes);
}

#[test]
fn lockstep_matches_eval_on_paper_n3() {
    check("paper-n3", 3, 7);
}

/// Moving buildings: the fence stays and each tick carries their positions,
/// which the firmware waits for before deciding. The evaluator's glue rounds
/// centres to the fence's 0.1 mm grid too, so random layouts are bit-exact
/// on any seed.
#[test]
fn lockstep_matches_eval_with_moving_buildings() {
    check("urban-hard", 2, 2);
    check("urban-hard", 2, 31);
}

/// A new random layout every episode, at arbitrary (not 0.5 m) positions.
#[test]
fn lockstep_matches_eval_on_random_layouts() {
    check("random-n5", 3, 17);
}

/// A scenario family: every episode a city of its own size (the fence's
/// arena polygon changes between flights) and its own buildings.
#[test]
fn lockstep_matches_eval_on_a_scenario_family() {
    check("city-family", 3, 5);
}

/// A blob trained on a family of vehicles (`city-fleet`) lists them all in
/// its envelope: the firmware accepts each vehicle's `TRK_*` parameters
/// without `force_envelope`, and flies each as the evaluator does.
/// Real cities: each building crosses the link as a fence polygon, the
/// firmware keeps the nearest 16 of their enclosing cylinders each tick as
/// `eval` does, and each window of the family is a new fence.
#[test]
fn lockstep_matches_eval_over_real_cities() {
    check("helsinki-south", 2, 3);
    check("helsinki-windows", 3, 11);
}

#[test]
fn a_fleet_blob_flies_each_of_its_vehicles_without_force() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../policies/city-fleet.tfdqn");
    for name in ["urban-hard", "authors-sim", "paper-n5"] {
        let mut scenario = Scenario::load(name).unwrap();
        scenario.t_max = 150;
        let blob = PolicyBlob::read(std::path::Path::new(path)).unwrap();
        let mut policy = BlobPolicy::new(&blob);
        let mut world = World::new(scenario.clone());
        let expected = evaluate(&mut world, &mut policy, 1, 3, |_| {});
        let cfg = SitlConfig::lockstep(scenario, blob, vec![eval_episode_seed(3, 0)]);
        assert!(!cfg.firmware.force_envelope);
        let report = session::run(cfg).unwrap_or_else(|e| panic!("{name}: {e:#}"));
        assert_eq!(report.episodes, expected, "{name}");
    }
}

/// With the scenario's road map in its partition, the firmware updates the
/// belief every tick and its sweep searches it: exactly `eval
/// --belief-sweep`, and not the grid's flight (the test would pass with
/// the map ignored otherwise).
#[test]
fn lockstep_with_a_flashed_road_map_matches_eval_belief_sweep() {
    let mut scenario = Scenario::load("authors-sim").unwrap();
    scenario.t_max = 400;
    let (episodes, seed) = (2, 9);
    let (_, _, bytes) = default_blob(ActionSet::Paper, DEFAULT_SEED);
    let blob = PolicyBlob::from_vec("random.tfdqn", bytes).unwrap();
    let mut world = World::new(scenario.clone());
    let mut fly = |search| {
        let mut policy = BlobPolicy::new(&blob).with_search(search);
        evaluate(&mut world, &mut policy, episodes, seed, |_| {})
    };
    let (expected, grid) = (fly(Search::Belief), fly(Search::Grid));
    assert_ne!(expected, grid, "the belief must change the flight");

    let seeds: Vec<u64> = (0..episodes).map(|k| eval_episode_seed(seed, k)).collect();
    let map = perception::flashed_road_map(&scenario, &seeds).unwrap();
    let mut cfg = SitlConfig::lockstep(scenario, blob, seeds);
    cfg.firmware.force_envelope = true;
    cfg.road_map = Some(map);
    let report = session::run(cfg).unwrap();
    assert_eq!(report.episodes, expected);
}

/// A family that draws its roads per episode has no one map to flash.
#[test]
fn a_family_drawing_its_roads_has_no_map_to_flash() {
    let scenario = Scenario::load("city-family").unwrap();
    let seeds: Vec<u64> = (0..4).map(|k| eval_episode_seed(1, k)).collect();
    let e = perception::flashed_road_map(&scenario, &seeds).unwrap_err();
    assert!(matches!(e, FlashedMapError::RoadsVary { .. }), "{e:?}");
    assert!(e.to_string().contains("one area"), "{e}");
}

/// The firmware reads the vehicle's `TRK_*` parameters and refuses to arm a
/// vehicle the blob was not trained for, naming the field, instead of flying
/// it or leaving the session waiting.
#[test]
fn the_firmware_refuses_a_vehicle_outside_the_blobs_envelope() {
    let scenario = Scenario::load("urban-hard").unwrap();
    let (_, _, bytes) = default_blob(ActionSet::Paper, DEFAULT_SEED);
    let blob = PolicyBlob::from_vec("random.tfdqn", bytes).unwrap();
    let start = std::time::Instant::now();
    let e = session::run(SitlConfig::lockstep(scenario, blob, vec![1])).unwrap_err();
    let text = format!("{e:#}");
    assert!(
        text.contains("h_max_m: the blob was trained for 40, the vehicle has 50"),
        "{text}"
    );
    assert!(
        start.elapsed() < std::time::Duration::from_secs(20),
        "it waited"
    );
}
