//! The world with a multicopter: it flies its moves instead of teleporting,
//! within PX4's limits, deterministically, and a building touched anywhere
//! on the flown path is a collision.

use world::dynamics::Dynamics;
use world::reward::RewardBranch;
use world::scenario::ScenarioError;
use world::{Action, Scenario, World};

fn flying(name: &str, preset: &str) -> World {
    let mut s = Scenario::load(name).unwrap();
    s.dynamics = Dynamics::preset(preset, 100).unwrap();
    World::new(s)
}

#[test]
fn a_move_is_flown_not_teleported_and_never_faster_than_the_limit() {
    let mut s = Scenario::load("paper-n3").unwrap();
    s.dynamics = Dynamics::preset("multicopter", 100).unwrap();
    s.obstacles.clear(); // an open arena: nothing to stop the flight
    let mut w = World::new(s);
    w.reset(4);
    let start = w.uav_position();
    // Toward the far side: 100 m of arena ahead, at most.
    let go = if start.x < 50.0 {
        Action::East
    } else {
        Action::West
    };
    w.step(go);
    let first = w.uav_position() - start;
    // From rest, 0.1 s under an 8 m/s^3 jerk limit: millimetres, not 2 m.
    assert!(first.norm() < 0.01, "first tick moved {first:?}");
    let limit = Dynamics::preset("multicopter", 100)
        .unwrap()
        .multicopter()
        .unwrap()
        .xy_vel_max_m_s;
    let mut top = 0.0f64;
    for _ in 0..60 {
        if w.step(go).done {
            break;
        }
        let v = w.body().unwrap().velocity;
        top = top.max(v.xy().norm());
        assert!(v.xy().norm() <= limit * (1.0 + 1e-9), "{v:?}");
    }
    // The discrete world asks for 20 m/s; the multicopter tops out at its limit.
    assert!(top > 0.95 * limit, "top speed {top}");
}

#[test]
fn multicopter_episodes_repeat_bit_for_bit_with_wind_and_noise() {
    let run = |seed: u64| {
        let mut w = flying("city-family", "windy");
        w.reset(seed);
        let mut out = Vec::new();
        for k in 0..200u32 {
            let a = Action::ALL[(k as usize * 7 + 3) % 6];
            let o = w.step(a);
            out.push((w.uav_position(), w.sense().uav, o.reward));
            if o.done {
                break;
            }
        }
        out
    };
    assert_eq!(run(21), run(21));
    assert_ne!(run(21), run(22));
    // The estimate is not the truth under position noise.
    let r = run(21);
    assert!(r.iter().any(|(truth, est, _)| (truth - est).norm() > 0.05));
}

#[test]
fn the_family_keeps_its_dynamics_across_resets() {
    let mut w = flying("city-family", "multicopter");
    for seed in 0..3 {
        w.reset(seed);
        assert_eq!(w.scenario().dynamics.name(), "multicopter");
        assert!(w.body().is_some());
    }
}

#[test]
fn a_building_crossed_between_two_ticks_is_a_collision() {
    // A post 0.3 m across, on the line the UAV flies east at 12 m/s: a tick
    // covers 1.2 m, so the tick ends clear of it but the path went through.
    // Collision prevention off: with it the vehicle stops short (below).
    let text = Scenario::load("paper-n3")
        .map(|_| {
            world::scenario::BUILTIN
                .iter()
                .find(|(n, _)| *n == "paper-n3")
                .unwrap()
                .1
        })
        .unwrap();
    let head = text.split("[[obstacles]]").next().unwrap();
    let post = |x: f64| {
        format!(
            "{head}\n[dynamics]\nmodel = \"multicopter\"\ncollision_prevention_m = 0.0\n\n[[obstacles]]\ncenter = [{x}, 50.0]\nradius_m = 0.3\nheight_m = 60.0\n"
        )
    };
    let mut found = false;
    for x in [60.0, 61.7, 63.3, 64.1, 65.9, 67.4] {
        let s = Scenario::from_toml(&post(x), "post.toml").unwrap();
        let mut s = s;
        s.target.start_node = None;
        let mut w = World::new(s.clone());
        // Start at the junction (25, 50) or (50, 50): y = 50 on the lattice.
        let seed = (0..64)
            .find(|&seed| {
                w.reset(seed);
                w.uav_position().y == 50.0 && w.uav_position().x < x - 10.0
            })
            .expect("a start on y = 50 west of the post");
        w.reset(seed);
        for _ in 0..200 {
            let o = w.step(Action::East);
            if o.branch == RewardBranch::Collision {
                let p = w.uav_position();
                let clear = ((p.x - x).powi(2) + (p.y - 50.0).powi(2)).sqrt() > 0.3;
                found |= clear;
                assert!(o.done, "a crash ends the episode");
                break;
            }
            assert!(w.uav_position().x < x + 0.3, "flew past the post untouched");
        }
    }
    assert!(found, "no tick ended clear of the post it crossed");
}

#[test]
fn dynamics_settings_are_validated_by_name() {
    let base = world::scenario::BUILTIN
        .iter()
        .find(|(n, _)| *n == "paper-n3")
        .unwrap()
        .1;
    let with =
        |table: &str| Scenario::from_toml(&format!("{base}\n[dynamics]\n{table}\n"), "d.toml");
    let err = |table: &str| -> ScenarioError { with(table).unwrap_err() };
    assert_eq!(
        err("model = \"multicopter\"\nxy_vel_max_m_s = 0.0").field,
        "dynamics.xy_vel_max_m_s"
    );
    assert_eq!(
        err("model = \"multicopter\"\ntick_ms = 5").field,
        "dynamics.tick_ms"
    );
    assert_eq!(
        err("model = \"discrete\"\nwind_m_s = 3.0").field,
        "dynamics.model"
    );
    assert!(err("model = \"rocket\"").reason.contains("rocket"));
    let m = with("model = \"multicopter\"\nwind_m_s = 3.0\ncamera_latency_ticks = 2").unwrap();
    let spec = m.dynamics.multicopter().unwrap();
    assert_eq!(
        (
            spec.wind.mean_m_s,
            spec.camera_latency_ticks,
            spec.xy_vel_max_m_s
        ),
        (3.0, 2, 12.0)
    );
}

#[test]
fn camera_latency_delays_the_report_by_whole_ticks() {
    let mut s = Scenario::load("paper-n3").unwrap();
    s.dynamics = Dynamics::preset("multicopter", 100).unwrap();
    let mut late = s.clone();
    if let Dynamics::Multicopter(m) = &mut late.dynamics {
        m.camera_latency_ticks = 2;
    }
    let (mut a, mut b) = (World::new(s), World::new(late));
    a.reset(5);
    b.reset(5);
    let mut seen_now = vec![a.sense().target_from_uav];
    let mut seen_late = vec![b.sense().target_from_uav];
    for k in 0..80 {
        let act = [Action::North, Action::East, Action::Up][k % 3];
        a.step(act);
        b.step(act);
        seen_now.push(a.sense().target_from_uav);
        seen_late.push(b.sense().target_from_uav);
    }
    assert_eq!(&seen_late[..2], &[None, None]);
    assert_eq!(&seen_late[2..], &seen_now[..seen_now.len() - 2]);
    assert!(seen_now.iter().any(Option::is_some), "the target was seen");
}

#[test]
fn collision_prevention_keeps_even_a_random_policy_off_every_building() {
    // Moving buildings (urban-hard), gusts, estimate error and a late
    // camera (windy), and a policy that asks for anything: the vehicle
    // brakes short of every wall and roof it knows.
    use world::eval::{eval_episode_seed, run_episode};
    use world::policy::{Greedy, Policy, RandomPolicy};
    // Urban-hard at SITL's 10 Hz and at the 4 Hz its moves fly at (the
    // bench's rate, where a gust once crept a vehicle into a wall).
    for (scenario, preset, tick_ms) in [
        ("urban-hard", "windy", 100),
        ("urban-hard", "windy", 250),
        ("paper-n5-multicopter", "", 0),
    ] {
        let mut s = Scenario::load(scenario).unwrap();
        if !preset.is_empty() {
            s.dynamics = Dynamics::preset(preset, tick_ms).unwrap();
        }
        let mut w = World::new(s);
        let policies: [Box<dyn Policy>; 2] =
            [Box::new(RandomPolicy::new(3)), Box::new(Greedy::new())];
        for mut p in policies {
            for k in 0..12 {
                let m = run_episode(&mut w, p.as_mut(), eval_episode_seed(7, k), None);
                assert_eq!(
                    m.collision_steps,
                    0,
                    "{scenario} {preset} {tick_ms} ms {} episode {k}",
                    p.name()
                );
            }
        }
    }
}

/// The hop that bounds a multicopter: each episode of a family flies its
/// own vehicle with the bound's move and a hold, with no body, and the
/// target drives exactly the path it drives under the multicopter.
#[test]
fn the_hop_bound_flies_the_multicopters_episodes_with_the_bounding_move() {
    let mut flown = flying("city-fleet", "windy");
    let m = flown.scenario().dynamics.multicopter().unwrap().clone();
    let step = m.hop_bound_step_m();
    assert!((step - std::f64::consts::SQRT_2 * 12.0 * 0.1).abs() < 1e-12);
    let mut bound = {
        let mut s = Scenario::load("city-fleet").unwrap();
        s.dynamics = flown.scenario().dynamics.hop_bound().unwrap();
        World::new(s)
    };
    assert_eq!(bound.scenario().dynamics.name(), "hop-bound");
    assert!(bound.scenario().dynamics.hop_bound().is_none());
    for seed in 0..3 {
        flown.reset(seed);
        bound.reset(seed);
        let (a, b) = (flown.scenario(), bound.scenario());
        assert_eq!(b.uav.step_m, step, "seed {seed}");
        assert!(b.uav.hold_enabled);
        assert_eq!(
            (a.vehicle.as_deref(), a.side_m),
            (b.vehicle.as_deref(), b.side_m)
        );
        assert!(bound.body().is_none() && flown.body().is_some());
        for _ in 0..50 {
            flown.step(Action::Up);
            bound.step(Action::Up);
            assert_eq!(
                flown.target_position(),
                bound.target_position(),
                "seed {seed}"
            );
        }
    }
}
