//! The shield against the world's own rules, through the perception the
//! vehicle really gets (centres on the fence's 0.1 mm grid, `f32`): for
//! every shipped vehicle, moves that end exactly on, or a hair inside, a
//! wall, a roof, a moving building's wall or an arena edge.
//!
//! The world judges collision exactly (`Cylinder::contains`,
//! `Cylinder::swept_hit`, in `f64`) and moves the UAV with `Uav::apply`; the
//! shield judges its rounded copy. The properties: a move the world calls a
//! collision is never flown; a move the shield passes never ends inside a
//! building; the margin (`WALL_CLEARANCE_M`) masks nothing more than a
//! rounding's width beyond itself; and the shield's arena edge is the
//! world's.

use std::sync::LazyLock;

use nalgebra::{Vector2, Vector3};
use perception::{obstacle_of, scenario_vehicle_spec};
use proptest::prelude::*;
use runtime::motion::ObstacleMotion;
use runtime::shield::{assess, hazard, Hazard, WALL_CLEARANCE_M};
use runtime::{Action, ActionMask, ActionSet, Arena, Perception};
use world::geometry::Cylinder;
use world::scenario::BUILTIN;
use world::uav::{Uav, UavSpec};
use world::Scenario;

/// Every vehicle a shipped scenario flies, as a scenario of its own
/// (loaded once: a family's load validates every corner of its ranges).
fn shipped_vehicles() -> &'static [Scenario] {
    static VEHICLES: LazyLock<Vec<Scenario>> = LazyLock::new(|| {
        BUILTIN
            .iter()
            .flat_map(|(name, _)| Scenario::load(name).expect(name).vehicle_scenarios())
            .collect()
    });
    &VEHICLES
}

/// The moves that change the horizontal position.
const HORIZONTAL: [Action; 4] = [Action::North, Action::South, Action::East, Action::West];

/// The perception of a UAV `uav` of scenario `s` among `buildings`, at `tick`.
fn perceive(s: &Scenario, uav: &Uav, buildings: &[Cylinder], tick: u32) -> Perception {
    let at = uav.position(&s.uav);
    let mut p = Perception::new(
        tick,
        [at.x as f32, at.y as f32, at.z as f32],
        Arena::square(s.side_m as f32),
        scenario_vehicle_spec(s),
    );
    for c in buildings {
        p.push_obstacle(obstacle_of(c)).unwrap();
    }
    p
}

/// A UAV whose `action` ends at `end` (horizontally) at `level`, with the
/// world's arithmetic: `end` minus the move.
fn uav_ending_at(spec: &UavSpec, action: Action, end: Vector2<f64>, level: u32) -> Uav {
    let (dx, dy) = action.horizontal();
    Uav {
        x_m: end.x - f64::from(dx) * spec.step_m,
        y_m: end.y - f64::from(dy) * spec.step_m,
        level,
    }
}

/// Where the world puts the UAV after `action`.
fn world_end(s: &Scenario, uav: &Uav, action: Action) -> Vector3<f64> {
    uav.apply(action, &s.uav, s.side_m).position(&s.uav)
}

/// A point well inside the arena (a quarter of the side from every edge).
fn inner_point(s: &Scenario, fx: f64, fy: f64) -> Vector2<f64> {
    Vector2::new(s.side_m * (0.25 + 0.5 * fx), s.side_m * (0.25 + 0.5 * fy))
}

fn unit(theta: f64) -> Vector2<f64> {
    Vector2::new(theta.cos(), theta.sin())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    /// A building whose wall the move ends exactly on, or up to 1 mm inside
    /// (the held-out collision was 3 µm inside), below its roof: the world
    /// calls it a collision, and the shield masks it as one.
    #[test]
    fn a_move_ending_on_or_a_hair_inside_a_wall_is_masked(
        vehicle in any::<prop::sample::Index>(),
        action in prop::sample::select(HORIZONTAL.to_vec()),
        (fx, fy) in (0.0..1.0f64, 0.0..1.0f64),
        theta in prop_oneof![
            Just(0.0), Just(std::f64::consts::FRAC_PI_2), Just(std::f64::consts::PI),
            0.0..std::f64::consts::TAU,
        ],
        depth_m in prop_oneof![Just(0.0), 1e-9..1e-6f64, 1e-6..1e-3f64],
        radius_m in 0.5..40.0f64,
        level in any::<prop::sample::Index>(),
    ) {
        let s = vehicle.get(shipped_vehicles());
        let level = level.index(s.uav.n_levels as usize) as u32;
        let end = inner_point(s, fx, fy);
        let z = s.uav.altitude_m(level);
        let centre = end - unit(theta) * (radius_m - depth_m);
        let building = Cylinder::new(centre.x, centre.y, radius_m, z + 5.0);
        let uav = uav_ending_at(&s.uav, action, end, level);
        let truth = world_end(s, &uav, action);
        // Exactly on the wall can land an ulp outside in f64: the world
        // decides what "on" is.
        prop_assume!(building.contains(&truth));
        let p = perceive(s, &uav, &[building], 0);
        prop_assert_eq!(hazard(&p, action), Some(Hazard::Collision), "{}: {:?}", s.name, building);
    }

    /// A roof the move's end is exactly level with, or up to 1 mm below,
    /// inside the footprint: a collision in the world, masked by the shield.
    /// Every move, vertical ones included.
    #[test]
    fn a_move_ending_on_or_a_hair_below_a_roof_is_masked(
        vehicle in any::<prop::sample::Index>(),
        action in prop::sample::select(Action::ALL.to_vec()),
        (fx, fy) in (0.0..1.0f64, 0.0..1.0f64),
        offset in (0.0..1.0f64, 0.0..std::f64::consts::TAU),
        depth_m in prop_oneof![Just(0.0), 1e-9..1e-6f64, 1e-6..1e-3f64],
        radius_m in 0.5..40.0f64,
        level in any::<prop::sample::Index>(),
    ) {
        let s = vehicle.get(shipped_vehicles());
        let n = s.uav.n_levels as i32;
        let from_level = level.index(s.uav.n_levels as usize) as i32;
        let end_level = (from_level + action.level_delta()).clamp(0, n - 1) as u32;
        let end = inner_point(s, fx, fy);
        let centre = end - unit(offset.1) * (radius_m * 0.99 * offset.0);
        let roof = s.uav.altitude_m(end_level) + depth_m;
        let building = Cylinder::new(centre.x, centre.y, radius_m, roof);
        let uav = uav_ending_at(&s.uav, action, end, from_level as u32);
        let truth = world_end(s, &uav, action);
        prop_assume!(building.contains(&truth));
        let p = perceive(s, &uav, &[building], 0);
        let h = hazard(&p, action);
        // A vertical move out of the band is masked for that first.
        prop_assert!(
            matches!(h, Some(Hazard::Collision | Hazard::OutOfAltitude)),
            "{}: {:?} gave {:?}", s.name, building, h
        );
    }

    /// Any building near any move's end, from 1 mm inside to 2 cm outside
    /// its wall and roof: what the shield passes never ends inside it in
    /// the world, and what it masks lies within the margin plus 1 mm.
    #[test]
    fn the_shield_passes_no_collision_and_masks_only_the_margin(
        vehicle in any::<prop::sample::Index>(),
        action in prop::sample::select(Action::ALL.to_vec()),
        (fx, fy) in (0.0..1.0f64, 0.0..1.0f64),
        theta in 0.0..std::f64::consts::TAU,
        gap_m in prop_oneof![-1e-3..2e-2f64, -1e-4..1e-4f64],
        roof_gap_m in prop_oneof![-1e-3..2e-2f64, Just(-100.0)],
        radius_m in 0.5..40.0f64,
        level in any::<prop::sample::Index>(),
    ) {
        let s = vehicle.get(shipped_vehicles());
        let level = level.index(s.uav.n_levels as usize) as u32;
        let end = inner_point(s, fx, fy);
        let uav = uav_ending_at(&s.uav, action, end, level);
        let truth = world_end(s, &uav, action);
        let centre = truth.xy() - unit(theta) * (radius_m + gap_m);
        // The roof `roof_gap_m` below the end (far above it for -100 m).
        let building = Cylinder::new(centre.x, centre.y, radius_m, truth.z - roof_gap_m);
        let p = perceive(s, &uav, &[building], 0);
        let h = hazard(&p, action);
        if h.is_none() {
            prop_assert!(!building.contains(&truth), "{}: flew into {:?}", s.name, building);
        }
        if h == Some(Hazard::Collision) {
            let wall_gap = (truth.xy() - building.center).norm() - radius_m;
            let roof_gap = truth.z - building.height_m;
            let skin = f64::from(WALL_CLEARANCE_M) + 1e-3;
            prop_assert!(
                wall_gap < skin && roof_gap < skin,
                "{}: masked {wall_gap} m from the wall, {roof_gap} m above the roof", s.name
            );
        }
    }

    /// A building sliding at up to the speed bound, whose wall reaches the
    /// move's end exactly, or a hair past it, by the tick's end: the world's
    /// swept test calls it a collision and the shield masks the move; and
    /// any move the shield passes misses the sliding building in the world.
    #[test]
    fn a_moving_wall_reaching_the_end_of_a_move_masks_it(
        vehicle in any::<prop::sample::Index>(),
        action in prop::sample::select(HORIZONTAL.to_vec()),
        (fx, fy) in (0.0..1.0f64, 0.0..1.0f64),
        theta in 0.0..std::f64::consts::TAU,
        (speed, heading) in (0.05..0.5f64, 0.0..std::f64::consts::TAU),
        depth_m in prop_oneof![Just(0.0), 1e-9..1e-3f64],
        radius_m in 0.5..40.0f64,
        level in any::<prop::sample::Index>(),
    ) {
        let s = vehicle.get(shipped_vehicles());
        let level = level.index(s.uav.n_levels as usize) as u32;
        let end = inner_point(s, fx, fy);
        let uav = uav_ending_at(&s.uav, action, end, level);
        let from = uav.position(&s.uav);
        let truth = world_end(s, &uav, action);
        let v = unit(heading) * speed;
        // At the tick's end the wall is `depth_m` past the move's end.
        let moved_to = truth.xy() - unit(theta) * (radius_m - depth_m);
        let now = moved_to - v;
        let before = now - v;
        let height = truth.z + 5.0;
        let building = Cylinder::new(now.x, now.y, radius_m, height);
        prop_assume!(building.swept_hit(moved_to, &from, &truth));
        let mut motion = ObstacleMotion::new();
        motion.update(&perceive(s, &uav, &[Cylinder::new(before.x, before.y, radius_m, height)], 0));
        let p = perceive(s, &uav, &[building], 1);
        motion.update(&p);
        prop_assert!(motion.is_moving(0));
        let verdict = assess(&p, &motion, ActionMask::of_set(ActionSet::for_vehicle(p.vehicle.hold_enabled)));
        prop_assert!(
            !verdict.safe.contains(action.index()),
            "{}: flew {:?} into a building sliding to {:?}", s.name, action, moved_to
        );
        for b in Action::ALL.iter().filter(|b| verdict.safe.contains(b.index())) {
            let to = world_end(s, &uav, *b);
            prop_assert!(!building.swept_hit(moved_to, &from, &to), "{}: {:?}", s.name, b);
        }
    }

    /// A move ending exactly on the arena's edge plus margin, or inside it,
    /// is flown; one ending a hair beyond is masked; and in each case the
    /// world agrees (it refuses a move out of the region, leaving the UAV
    /// where it was).
    #[test]
    fn the_arena_edge_is_the_worlds(
        vehicle in any::<prop::sample::Index>(),
        action in prop::sample::select(HORIZONTAL.to_vec()),
        along in 0.0..1.0f64,
        beyond_m in prop_oneof![Just(0.0), -1.0..-1e-3f64, 1e-3..1.0f64],
        level in any::<prop::sample::Index>(),
    ) {
        let s = vehicle.get(shipped_vehicles());
        let level = level.index(s.uav.n_levels as usize) as u32;
        let (dx, dy) = action.horizontal();
        let (lo, hi) = (-s.uav.margin_m, s.side_m + s.uav.margin_m);
        // The edge the move heads for, `beyond_m` past it; anywhere along it.
        let edge = |d: i8| if d > 0 { hi + beyond_m } else { lo - beyond_m };
        let across = lo + (hi - lo) * along;
        let end = Vector2::new(
            if dx == 0 { across } else { edge(dx) },
            if dy == 0 { across } else { edge(dy) },
        );
        let uav = uav_ending_at(&s.uav, action, end, level);
        let moved = uav.apply(action, &s.uav, s.side_m) != uav;
        let p = perceive(s, &uav, &[], 0);
        let masked = hazard(&p, action) == Some(Hazard::OutOfArena);
        prop_assert_eq!(masked, beyond_m > 0.0, "{}: {} m beyond", s.name, beyond_m);
        prop_assert_eq!(moved, !masked, "{}: {} m beyond", s.name, beyond_m);
    }
}
