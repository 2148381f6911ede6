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

/// The golden road map (`runtime/examples/make_golden_map.rs`): a 5 x 5
/// lattice of roads over a 100 m square.
static MAP: &[u8] = include_bytes!("../../tests/data/lattice.tfdqnmap");

/// The paper's vehicle (2 m moves, eight levels from 5 to 40 m): the belief's
/// script flies it, and the Cortex-M4F check times `Agent::step` with it.
pub const PAPER_VEHICLE: VehicleSpec = VehicleSpec {
    step_m: 2.0,
    h_min_m: 5.0,
    h_max_m: 40.0,
    n_levels: 8,
    fov_half_angle_rad: 0.52,
    margin_m: 0.0,
    hold_enabled: false,
};

/// Ticks of the belief's script ([`belief_tick`]).
pub const BELIEF_TICKS: u32 = 64;

/// The golden road map, loaded.
pub fn map() -> Option<runtime::roadmap::RoadMap<'static>> {
    runtime::roadmap::RoadMap::load(MAP, &Arena::square(100.0)).ok()
}

/// A belief on the golden map with every particle the runtime holds.
pub fn belief(map: &runtime::roadmap::RoadMap<'_>) -> runtime::belief::Belief {
    let mut cfg = runtime::belief::BeliefConfig::for_speeds(0.5, 1.5);
    cfg.seed = 7;
    runtime::belief::Belief::new(map, cfg)
}

/// Tick `i` of the belief's script: the target seen driving east along the
/// road at y = 50 for 16 ticks, then lost, the camera hovering over the
/// junction it drove to, with a building beside the road.
pub fn belief_tick(map: &runtime::roadmap::RoadMap<'_>, b: &mut runtime::belief::Belief, i: u32) {
    let k = i % BELIEF_TICKS;
    let uav = if k < 16 {
        [10.0 + k as f32, 50.0, 20.0]
    } else {
        [25.0, 50.0, 20.0]
    };
    let mut p = Perception::new(i, uav, Arena::square(100.0), PAPER_VEHICLE);
    if k < 16 {
        p.target_from_uav_m = Some([0.0, 0.0, -20.0]);
    }
    let _ = p.push_obstacle(Obstacle::new(37.5, 40.0, 5.0, 30.0));
    b.update(map, &p);
}

/// The belief after its script, as a CRC-32 of every particle's and
/// weight's bits: the host and the Cortex-M4F must agree bit for bit.
/// `u32::MAX` when the golden map is refused.
pub fn belief_digest() -> u32 {
    let Some(map) = map() else {
        return u32::MAX;
    };
    let mut b = belief(&map);
    for i in 0..BELIEF_TICKS {
        belief_tick(&map, &mut b, i);
    }
    let mut crc = runtime::format::CRC32.digest();
    for (p, w) in b.particles().iter().zip(b.weights()) {
        crc.update(&p.edge.to_le_bytes());
        crc.update(&[u8::from(p.reversed)]);
        crc.update(&p.along_m.to_bits().to_le_bytes());
        crc.update(&p.speed_m.to_bits().to_le_bytes());
        crc.update(&w.to_bits().to_le_bytes());
    }
    crc.finalize()
}
