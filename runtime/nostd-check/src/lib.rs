//! The decide path as a firmware would call it, with no std anywhere.
#![no_std]

use runtime::{Agent, Arena, Blob, Obstacle, Perception, VehicleSpec};

/// The golden blob, as a flash section would hold it.
static POLICY: &[u8] = include_bytes!("../../tests/data/golden.tfdqn");

/// Loads the blob and flies one tick from `(x, y, alt)` with the target at
/// `(dx, dy)`, then one tick long after with the target lost, so that the
/// lost-target sweep flies too, then the next tick with the building moved
/// towards the vehicle, so that the shield predicts its motion and checks
/// each move for a way out; returns that last action index, or 255 if the
/// blob is refused.
pub fn decide(x: f32, y: f32, alt: f32, dx: f32, dy: f32) -> u8 {
    let Ok(blob) = Blob::load(POLICY) else {
        return 255;
    };
    let vehicle = VehicleSpec {
        step_m: 1.0,
        h_min_m: 10.0,
        h_max_m: 60.0,
        n_levels: 11,
        fov_half_angle_rad: 0.6,
        margin_m: 0.0,
        hold_enabled: false,
    };
    let mut p = Perception::new(1, [x, y, alt], Arena::square(100.0), vehicle);
    p.target_from_uav_m = Some([dx, dy, -alt]);
    if p.push_obstacle(Obstacle::new(58.0, 50.0, 5.0, 30.0))
        .is_err()
    {
        return 254;
    }
    let mut agent = Agent::new(blob);
    let seen = agent.step(&p);
    p.tick += runtime::sweep::SWEEP_AFTER_TICKS + 1;
    p.target_from_uav_m = None;
    let lost = agent.step(&p);
    if seen.swept || !lost.swept {
        return 253;
    }
    p.tick += 1;
    p.obstacles[0].center_m[0] -= 0.4;
    let moved = agent.step(&p);
    moved.action.index() as u8
}
