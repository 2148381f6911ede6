//! Temporary stand-in for `trainer::perception` (helper-1's), removed once it lands.

use runtime::{Arena, Obstacle, Perception, VehicleSpec};
use world::Sensed;

/// The runtime's perception of what the world says the vehicle senses.
pub fn perceive(s: &Sensed<'_>) -> Perception {
    let spec = VehicleSpec {
        step_m: s.uav_spec.step_m as f32,
        h_min_m: s.uav_spec.h_min_m as f32,
        h_max_m: s.uav_spec.h_max_m as f32,
        n_levels: s.uav_spec.n_levels as u16,
        fov_half_angle_rad: s.fov.half_angle_rad as f32,
        margin_m: s.uav_spec.margin_m as f32,
        hold_enabled: s.uav_spec.hold_enabled,
    };
    let mut p = Perception::new(s.tick, [s.uav.x as f32, s.uav.y as f32, s.uav.z as f32], Arena::square(s.side_m as f32), spec);
    p.target_from_uav_m = s.target_from_uav.map(|v| [v.x as f32, v.y as f32, v.z as f32]);
    for c in s.obstacles {
        let _ = p.push_obstacle(Obstacle::new(c.center.x as f32, c.center.y as f32, c.radius_m as f32, c.height_m as f32));
    }
    p
}
