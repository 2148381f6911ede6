//! Validation: the checks every value of a scenario file passes, and the
//! conversion of a file that passes them into a [`Scenario`].
//!
//! [`Validator`] records the first failure, with the file and the field as
//! a TOML path; [`RawScenario::check`] runs every check in the order of
//! the file's sections, stops where a bad value would size what follows,
//! and builds nothing from a bad value; [`RawScenario::validate`] then
//! builds the scenario from a file that passed.
//!
//! The checks take the road graph and the start rule from a [`Derived`],
//! which derives each once per distinct input: a family checks thousands of
//! instantiations of one file that share a handful of graphs, and
//! assembles only the one it keeps.

use std::sync::Arc;

use nalgebra::Vector2;

use super::derived::Derived;
use super::raw::{RawFootprint, RawNotVisible, RawScenario};
use super::{Scenario, ScenarioError, SensorSpec, MAX_BUILDINGS, MAX_BUILDING_SPEED, MAX_PRISMS};
use crate::camera::CameraSpec;
use crate::dynamics::Dynamics;
use crate::fov::{FootprintShape, Fov};
use crate::geometry::Cylinder;
use crate::layout::{LAYOUT_PROBES, LAYOUT_PROBE_ATTEMPTS};
use crate::obstacles::{LayoutSpec, Obstacle, LAYOUT_ATTEMPTS};
use crate::prism::Prisms;
use crate::reward::{NotVisibleForm, RewardSpec};
use crate::roads::RoadGraph;
use crate::target::TargetSpec;
use crate::uav::UavSpec;

/// Records the first validation failure.
pub(super) struct Validator<'a> {
    pub(super) file: &'a str,
    pub(super) error: Option<ScenarioError>,
}

impl Validator<'_> {
    pub(super) fn check(&mut self, ok: bool, field: &str, reason: impl FnOnce() -> String) -> bool {
        if !ok && self.error.is_none() {
            self.error = Some(ScenarioError {
                file: self.file.to_string(),
                field: field.to_string(),
                reason: reason(),
            });
        }
        ok
    }

    pub(super) fn range(&mut self, value: f64, lo: f64, hi: f64, field: &str) -> bool {
        self.check(
            value.is_finite() && value >= lo && value <= hi,
            field,
            || format!("{value} is out of range [{lo}, {hi}]"),
        )
    }
}

/// What the checks derived on the way, besides the file's own values: the
/// parts of a [`Scenario`] that [`RawScenario::validate`] does not copy
/// from the file as they are.
pub(super) struct Checked {
    roads: Arc<RoadGraph>,
    uav: UavSpec,
    dynamics: Dynamics,
    obstacles: Vec<Obstacle>,
    prisms: Arc<Prisms>,
    layout: Option<LayoutSpec>,
    start_nodes: Arc<Vec<usize>>,
}

impl RawScenario {
    /// The scenario, or `None` with the first failure in `v`. `probe`:
    /// draw [`LAYOUT_PROBES`] layouts to check a random `[layout]` fits
    /// (off for a family's episodes, whose load probed them).
    pub(super) fn validate(
        self,
        v: &mut Validator<'_>,
        file: &str,
        probe: bool,
    ) -> Option<Scenario> {
        let mut derived = Derived::default();
        let checked = self.check(v, probe, &mut derived)?;
        // The graph is then this scenario's alone, and moves into it.
        drop(derived);
        Some(self.assemble(checked, file))
    }

    /// [`RawScenario::validate`] with the road graph and the start rule
    /// from `derived`, which keeps them for the next instantiation.
    pub(super) fn validate_with(
        self,
        v: &mut Validator<'_>,
        file: &str,
        probe: bool,
        derived: &mut Derived,
    ) -> Option<Scenario> {
        let checked = self.check(v, probe, derived)?;
        Some(self.assemble(checked, file))
    }

    /// Every check, in order; what they derived if all pass, or `None` with
    /// the first failure in `v`. Builds no scenario: a family's load checks
    /// thousands of its instantiations this way and keeps none of them.
    pub(super) fn check(
        &self,
        v: &mut Validator<'_>,
        probe: bool,
        derived: &mut Derived,
    ) -> Option<Checked> {
        let side = self.arena.side_m;
        // Everything below is sized by the side: stop at a bad one.
        if !v.range(side, 10.0, 10_000.0, "arena.side_m") {
            return None;
        }
        v.range(self.arena.uav_margin_m, 0.0, side, "arena.uav_margin_m");
        v.check(!self.name.trim().is_empty(), "name", || {
            "must not be empty".into()
        });
        v.check(!self.name.chars().any(char::is_control), "name", || {
            format!(
                "{:?} holds a control character: a name is printed in tables and logs",
                self.name
            )
        });

        // Roads: a lattice, or explicit nodes and edges, not both.
        let roads = match (
            self.roads.lattice_spacing_m,
            &self.roads.nodes,
            &self.roads.edges,
        ) {
            (Some(spacing), None, None) => {
                if !v.range(spacing, 1.0, side, "roads.lattice_spacing_m") {
                    return None;
                }
                match derived.lattice(side, spacing) {
                    Ok(g) => g,
                    Err(e) => {
                        v.check(false, "roads.lattice_spacing_m", || e.to_string());
                        return None;
                    }
                }
            }
            (None, Some(nodes), Some(edges)) => {
                if nodes.len() > crate::roads::MAX_ROAD_NODES {
                    v.check(false, "roads.nodes", || {
                        crate::roads::RoadError::TooManyNodes {
                            n: nodes.len() as f64,
                        }
                        .to_string()
                    });
                    return None;
                }
                match derived.explicit(side, nodes, edges) {
                    Ok(g) => g,
                    Err(e) => {
                        v.check(false, "roads", || e.to_string());
                        return None;
                    }
                }
            }
            _ => {
                v.check(false, "roads", || {
                    "give either `lattice_spacing_m`, or both `nodes` and `edges`".into()
                });
                return None;
            }
        };

        let shortest = roads.shortest_m;
        let roads = roads.graph;
        let t = &self.target;
        v.range(t.speed_max, 1e-6, side, "target.speed_max");
        v.range(t.speed_min, 0.0, t.speed_max, "target.speed_min");
        v.check(
            t.hold_ticks[0] >= 1 && t.hold_ticks[0] <= t.hold_ticks[1],
            "target.hold_ticks",
            || {
                format!(
                    "{:?} must be [min, max] with 1 <= min <= max",
                    t.hold_ticks.0
                )
            },
        );
        v.range(t.stop_probability, 0.0, 1.0, "target.stop_probability");
        v.check(shortest > t.speed_max, "target.speed_max", || {
            format!(
                "{} is not below the shortest road's length {shortest}",
                t.speed_max
            )
        });
        if let Some(n) = t.start_node {
            v.check(n < roads.nodes().len(), "target.start_node", || {
                format!(
                    "node {n} does not exist (the graph has {})",
                    roads.nodes().len()
                )
            });
        }

        let u = &self.uav;
        v.range(u.step_m, 1e-3, side, "uav.step_m");
        v.range(u.h_min_m, 0.1, 10_000.0, "uav.h_min_m");
        v.range(u.h_max_m, u.h_min_m + 1e-3, 10_000.0, "uav.h_max_m");
        v.check((2..=64).contains(&u.n_levels), "uav.n_levels", || {
            format!("{} is out of range [2, 64]", u.n_levels)
        });
        v.check(u.start_level < u.n_levels, "uav.start_level", || {
            format!("{} is not below n_levels = {}", u.start_level, u.n_levels)
        });

        let s = &self.sensor;
        v.range(s.fov_half_angle_deg, 1.0, 89.0, "sensor.fov_half_angle_deg");
        v.range(s.noise_std_m, 0.0, side, "sensor.noise_std_m");
        v.range(s.miss_probability, 0.0, 1.0, "sensor.miss_probability");

        if let Some(c) = &self.camera {
            let range = crate::camera::PIXELS_RANGE;
            if let Some(n) = c.pixels {
                v.check(range.contains(&n), "camera.pixels", || {
                    format!("{n} is out of range [{}, {}]", range.start(), range.end())
                });
            }
            if let Some(n) = c.traffic {
                let most = crate::camera::MAX_TRAFFIC;
                v.check(n <= most, "camera.traffic", || {
                    format!("{n} is out of range [0, {most}]")
                });
            }
        }

        let r = &self.reward;
        v.range(r.collision, -1e9, 0.0, "reward.collision");
        v.range(r.occlusion, -1e9, 0.0, "reward.occlusion");
        v.range(r.not_visible, -1e9, 0.0, "reward.not_visible");
        v.range(r.visible_distance, 0.0, 1e9, "reward.visible_distance");
        v.range(r.visible_height, 0.0, 1e9, "reward.visible_height");
        v.range(r.beta, 0.0, 1e3, "reward.beta");
        v.range(r.growth_ticks, 1e-3, 1e9, "reward.growth_ticks");
        v.range(r.distance_floor_m, 1e-3, 1e6, "reward.distance_floor_m");

        v.check(
            (1..=1_000_000).contains(&self.episode.t_max),
            "episode.t_max",
            || format!("{} is out of range [1, 1000000]", self.episode.t_max),
        );

        if !v.check(self.obstacles.len() <= MAX_BUILDINGS, "obstacles", || {
            format!(
                "{} buildings, more than a scenario can hold ({MAX_BUILDINGS})",
                self.obstacles.len()
            )
        }) {
            return None;
        }
        let mut obstacles = Vec::with_capacity(self.obstacles.len());
        for (i, o) in self.obstacles.iter().enumerate() {
            let inside = |p: [f64; 2]| (0.0..=side).contains(&p[0]) && (0.0..=side).contains(&p[1]);
            v.check(inside(*o.center), &format!("obstacles[{i}].center"), || {
                format!("{:?} lies outside the arena [0, {side}]^2", o.center.0)
            });
            v.range(
                o.radius_m,
                0.1,
                side / 2.0,
                &format!("obstacles[{i}].radius_m"),
            );
            v.range(
                o.height_m,
                0.1,
                10_000.0,
                &format!("obstacles[{i}].height_m"),
            );
            if let Some(end) = o.moves_to {
                v.check(inside(*end), &format!("obstacles[{i}].moves_to"), || {
                    format!("{:?} lies outside the arena [0, {side}]^2", end.0)
                });
                v.check(o.speed.is_some(), &format!("obstacles[{i}].speed"), || {
                    "a moving obstacle (`moves_to`) needs a speed".into()
                });
            }
            if let Some(sp) = o.speed {
                v.range(
                    sp,
                    0.0,
                    MAX_BUILDING_SPEED,
                    &format!("obstacles[{i}].speed"),
                );
            }
            obstacles.push(Obstacle {
                base: Cylinder::new(o.center[0], o.center[1], o.radius_m, o.height_m),
                moves_to: o.moves_to.map(|p| Vector2::new(p[0], p[1])),
                speed: o.speed.unwrap_or(0.0),
            });
        }

        if !v.check(self.polygons.len() <= MAX_PRISMS, "polygons", || {
            format!(
                "{} buildings over polygons, more than a scenario can hold ({MAX_PRISMS})",
                self.polygons.len()
            )
        }) {
            return None;
        }
        // A building may reach past the arena (a real city's window cuts
        // through blocks), within one side of it.
        let near = |p: [f64; 2]| p.iter().all(|c| (-side..=2.0 * side).contains(c));
        for (i, p) in self.polygons.iter().enumerate() {
            v.range(
                p.height_m,
                0.1,
                10_000.0,
                &format!("polygons[{i}].height_m"),
            );
            if let Some(far) = p.outline.iter().find(|q| !near(q.0)) {
                v.check(false, &format!("polygons[{i}].outline"), || {
                    format!(
                        "{:?} lies farther than one side from the arena [0, {side}]^2",
                        far.0
                    )
                });
            }
        }
        if v.error.is_some() {
            return None;
        }
        let prisms = match derived.prisms(&self.polygons) {
            Ok(prisms) => prisms,
            Err((i, e)) => {
                v.check(false, &format!("polygons[{i}].outline"), || e.to_string());
                return None;
            }
        };

        let layout = self.layout.as_ref().map(|l| {
            v.check(self.polygons.is_empty(), "layout", || {
                "give either `polygons` or a random `layout`, not both".into()
            });
            v.check(self.obstacles.is_empty(), "layout", || {
                "give either a fixed `obstacles` list or a random `layout`, not both".into()
            });
            v.check(l.n <= MAX_BUILDINGS, "layout.n", || {
                format!("{} is out of range [0, {MAX_BUILDINGS}]", l.n)
            });
            let ordered = |r: [f64; 2], hi: f64| r[0] > 0.0 && r[0] <= r[1] && r[1] <= hi;
            v.check(ordered(*l.radius_m, side / 2.0), "layout.radius_m", || {
                format!(
                    "{:?} must be [min, max] with 0 < min <= max <= {}",
                    l.radius_m.0,
                    side / 2.0
                )
            });
            v.check(ordered(*l.height_m, 10_000.0), "layout.height_m", || {
                format!(
                    "{:?} must be [min, max] with 0 < min <= max <= 10000",
                    l.height_m.0
                )
            });
            v.range(l.keep_out_m, 0.0, side, "layout.keep_out_m");
            v.range(l.min_gap_m, 0.0, side, "layout.min_gap_m");
            v.range(l.dynamic_fraction, 0.0, 1.0, "layout.dynamic_fraction");
            v.range(
                l.dynamic_speed,
                0.0,
                MAX_BUILDING_SPEED,
                "layout.dynamic_speed",
            );
            v.range(l.dynamic_track_m, 0.0, side, "layout.dynamic_track_m");
            LayoutSpec {
                n: l.n,
                radius_m: (l.radius_m[0], l.radius_m[1]),
                height_m: (l.height_m[0], l.height_m[1]),
                keep_out_m: l.keep_out_m,
                min_gap_m: l.min_gap_m,
                dynamic_fraction: l.dynamic_fraction,
                dynamic_speed: l.dynamic_speed,
                dynamic_track_m: l.dynamic_track_m,
            }
        });
        if v.error.is_some() {
            return None;
        }
        if let Some(spec) = layout.as_ref().filter(|_| probe) {
            let most = crate::obstacles::packing_bound(spec, side);
            v.check(spec.n <= most, "layout.n", || {
                format!(
                    "{} buildings of radius at least {} m, {} m apart, cannot stand in a {side} m \
                     arena: at most {most} fit (disk packing bound)",
                    spec.n, spec.radius_m.0, spec.min_gap_m
                )
            });
            let mut placed = Vec::with_capacity(spec.n);
            for seed in 0..LAYOUT_PROBES {
                if v.error.is_some() {
                    return None;
                }
                let (_, drawn) = crate::layout::draw_layout_within(
                    spec,
                    side,
                    &roads,
                    seed,
                    &mut placed,
                    LAYOUT_PROBE_ATTEMPTS,
                );
                if let Err(e) = drawn {
                    v.check(false, "layout.n", || {
                        format!(
                            "{} buildings do not fit reliably: the episode with seed {seed} {e} \
                             (a quarter of the {LAYOUT_ATTEMPTS} an episode may spend; `n`, \
                             `radius_m`, `min_gap_m`, `keep_out_m` and `dynamic_track_m` \
                             together ask for more room than the arena has)",
                            spec.n
                        )
                    });
                }
            }
            if v.error.is_some() {
                return None;
            }
        }

        let dynamics = self
            .dynamics
            .as_ref()
            .map_or(Dynamics::Discrete, |d| d.validate(v, side));
        if v.error.is_some() {
            return None;
        }
        let uav = UavSpec {
            step_m: u.step_m,
            h_min_m: u.h_min_m,
            h_max_m: u.h_max_m,
            n_levels: u.n_levels,
            hold_enabled: u.hold_action,
            margin_m: self.arena.uav_margin_m,
        };
        // The start rule (`Derived::start_nodes`): junctions where the UAV
        // starts clear of every building.
        let start_alt = uav.altitude_m(u.start_level);
        let start_nodes = derived.start_nodes(&roads, &obstacles, &prisms, start_alt, t.start_node);
        v.check(!start_nodes.is_empty(), "target.start_node", || {
            "no junction is clear of buildings at the UAV's start altitude".into()
        });
        if v.error.is_some() {
            return None;
        }
        Some(Checked {
            roads,
            uav,
            dynamics,
            obstacles,
            prisms,
            layout,
            start_nodes,
        })
    }

    /// The scenario of a file that passed [`RawScenario::check`], which
    /// derived `checked` from it.
    fn assemble(self, checked: Checked, file: &str) -> Scenario {
        let (t, u, s, r) = (&self.target, &self.uav, &self.sensor, &self.reward);
        let Checked {
            roads,
            uav,
            dynamics,
            obstacles,
            prisms,
            layout,
            start_nodes,
        } = checked;
        Scenario {
            name: self.name,
            description: self.description,
            source: file.to_string(),
            side_m: self.arena.side_m,
            // Copied only where another instantiation still shares them.
            roads: Arc::unwrap_or_clone(roads),
            target: TargetSpec {
                speed_min: t.speed_min,
                speed_max: t.speed_max,
                hold_min_ticks: t.hold_ticks[0],
                hold_max_ticks: t.hold_ticks[1],
                stop_probability: t.stop_probability,
                start_node: t.start_node,
            },
            uav,
            dynamics,
            start_level: u.start_level,
            fov: Fov::new(
                s.fov_half_angle_deg.to_radians(),
                match s.footprint {
                    RawFootprint::Square => FootprintShape::Square,
                    RawFootprint::Disk => FootprintShape::Disk,
                },
            ),
            sensor: SensorSpec {
                noise_std_m: s.noise_std_m,
                miss_probability: s.miss_probability,
            },
            camera: {
                let d = CameraSpec::default();
                let c = self.camera.as_ref();
                CameraSpec {
                    pixels: c.and_then(|c| c.pixels).unwrap_or(d.pixels),
                    traffic: c.and_then(|c| c.traffic).unwrap_or(d.traffic),
                }
            },
            reward: RewardSpec {
                collision: r.collision,
                occlusion: r.occlusion,
                visible_distance: r.visible_distance,
                visible_height: r.visible_height,
                not_visible: r.not_visible,
                beta: r.beta,
                not_visible_form: match r.not_visible_form {
                    RawNotVisible::Paper => NotVisibleForm::Paper,
                    RawNotVisible::Growing => NotVisibleForm::Growing,
                },
                growth_ticks: r.growth_ticks,
                distance_floor_m: r.distance_floor_m,
            },
            t_max: self.episode.t_max,
            on_collision: self.episode.on_collision,
            obstacles,
            prisms,
            layout,
            start_nodes: Arc::unwrap_or_clone(start_nodes),
            family: None,
            windows: None,
            drawn: Vec::new(),
            vehicle: None,
        }
    }
}
