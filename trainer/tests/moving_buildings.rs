//! The shield against moving buildings, flown in the world.
//!
//! Any network may ask for any move, so the property checked is the shield's
//! alone: behind it, a pilot choosing its moves at random (and one that
//! always prefers the same direction) never hits a building, on random
//! layouts whose buildings move at up to the world's speed bound. The same
//! episodes flown behind the old, motion-blind shield (the move's end
//! against where buildings are now) do hit them: the test fails without the
//! motion-aware shield.

use runtime::shield::hazard;
use runtime::{Action, ActionMask, Pilot};
use world::{Scenario, World};

/// Random layouts of moving buildings: 10 of them, half moving at the
/// world's speed bound along 20 m tracks, up to 60 m tall (above the 40 m
/// ceiling, so climbing is not always a way out), on the paper's arena.
fn moving_city(fraction: f64) -> Scenario {
    let text = world::scenario::BUILTIN
        .iter()
        .find(|(n, _)| *n == "random-n5")
        .unwrap()
        .1
        .replace("n = 5", "n = 10")
        .replace("height_m = [1.0, 50.0]", "height_m = [20.0, 60.0]")
        .replace(
            "dynamic_fraction = 0.0",
            &format!("dynamic_fraction = {fraction}"),
        )
        .replace(
            "dynamic_speed = 0.0",
            &format!("dynamic_speed = {}", world::scenario::MAX_BUILDING_SPEED),
        )
        .replace("dynamic_track_m = 0.0", "dynamic_track_m = 20.0");
    Scenario::from_toml(&text, "moving-city").unwrap()
}

/// How the pilot ranks the moves each tick.
#[derive(Clone, Copy)]
enum Chooser {
    /// A fresh random order every tick (a seeded stream).
    Random(u64),
    /// Always east first, then north, south, west, down, up.
    East,
}

/// Flies one episode; returns whether the UAV hit a building. `motion`
/// picks the shield: the runtime's (`Pilot::prepare`), or the old one that
/// judged only the end of each move against the buildings as they stand.
fn collides(world: &mut World, seed: u64, chooser: Chooser, motion: bool) -> bool {
    world.reset(seed);
    let set = world.scenario().uav.action_set();
    let mut pilot = Pilot::new(set);
    pilot.set_sweep(false);
    let mut rng = match chooser {
        Chooser::Random(s) => base::SplitMix64::new(s ^ seed),
        Chooser::East => base::SplitMix64::new(0),
    };
    while !world.done() {
        let p = perception::perceive(&world.sense());
        let order: Vec<Action> = match chooser {
            Chooser::Random(_) => {
                let mut moves = set.actions().to_vec();
                for i in (1..moves.len()).rev() {
                    moves.swap(i, rng.below(i + 1));
                }
                moves
            }
            Chooser::East => vec![
                Action::East,
                Action::North,
                Action::South,
                Action::West,
                Action::Down,
                Action::Up,
            ],
        };
        let best_in = |mask: ActionMask| order.iter().copied().find(|a| mask.contains(a.index()));
        let action = if motion {
            let prepared = pilot.prepare(&p);
            pilot.finish(&prepared, best_in).action
        } else {
            let safe = set
                .actions()
                .iter()
                .filter(|a| hazard(&p, **a).is_none())
                .fold(ActionMask::NONE, |m, a| m.with(*a));
            best_in(safe).unwrap_or(order[0])
        };
        world.step(action);
    }
    world.tally().metrics(Default::default()).collision_steps > 0
}

#[test]
fn behind_the_shield_no_move_hits_a_moving_building() {
    let episodes = 200;
    let mut old_hits = 0;
    for fraction in [0.5, 1.0] {
        let mut world = World::new(moving_city(fraction));
        for seed in 0..episodes {
            for chooser in [Chooser::Random(0x5eed), Chooser::East] {
                assert!(
                    !collides(&mut world, seed, chooser, true),
                    "episode {seed} ({fraction} moving): hit a building behind the motion-aware shield"
                );
                old_hits += u32::from(collides(&mut world, seed, chooser, false));
            }
        }
    }
    // The layouts are hard enough that the old shield fails on them.
    eprintln!(
        "motion-blind shield: {old_hits} of {} episodes hit a building; motion-aware: 0",
        4 * episodes
    );
    assert!(
        old_hits >= 10,
        "the motion-blind shield hit buildings in only {old_hits} of {} episodes",
        4 * episodes
    );
}

#[test]
fn with_static_buildings_the_shield_is_the_old_one() {
    // No building moves: both shields fly the same episodes, and neither hits.
    let mut world = World::new(moving_city(0.0));
    for seed in 0..20 {
        let a = collides(&mut world, seed, Chooser::Random(7), true);
        let trace_a = world.uav_position();
        let b = collides(&mut world, seed, Chooser::Random(7), false);
        assert_eq!(
            trace_a,
            world.uav_position(),
            "episode {seed} flew differently"
        );
        assert!(!a && !b, "episode {seed}");
    }
}
