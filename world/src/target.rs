//! The ground target: drives the road graph with a varying speed and random turns.

use nalgebra::Vector2;

use crate::rng::Rng;
use crate::roads::RoadGraph;

/// How the target drives, from the scenario.
#[derive(Clone, Debug, PartialEq)]
pub struct TargetSpec {
    /// Slowest cruising speed, metres per tick.
    pub speed_min: f64,
    /// Fastest cruising speed, metres per tick.
    pub speed_max: f64,
    /// A new speed is drawn after a hold of this many ticks at least.
    pub hold_min_ticks: u32,
    /// ... and at most.
    pub hold_max_ticks: u32,
    /// Chance that a new speed is a stop (speed 0) instead.
    pub stop_probability: f64,
    /// The junction the target starts at; `None` draws one per episode.
    pub start_node: Option<usize>,
}

/// The target's state: on an edge, heading from one node to the other.
#[derive(Clone, Debug, PartialEq)]
pub struct Target {
    /// The node it left.
    pub from: usize,
    /// The node it is driving to.
    pub to: usize,
    /// The edge between them.
    pub edge: usize,
    /// Distance travelled along the edge, metres.
    pub along_m: f64,
    /// Current speed, metres per tick.
    pub speed: f64,
    /// Ticks left before the next speed change.
    pub hold_left: u32,
}

impl Target {
    /// A target at `start` heading down a uniformly chosen road.
    pub fn new(roads: &RoadGraph, start: usize, spec: &TargetSpec, rng: &mut Rng) -> Target {
        let out = roads.neighbours(start);
        let (edge, to) = out[rng.below(out.len() as u64) as usize];
        let mut t = Target {
            from: start,
            to,
            edge,
            along_m: 0.0,
            speed: 0.0,
            hold_left: 0,
        };
        t.new_speed(spec, rng);
        t
    }

    fn new_speed(&mut self, spec: &TargetSpec, rng: &mut Rng) {
        self.speed = if rng.chance(spec.stop_probability) {
            0.0
        } else {
            rng.range_f64(spec.speed_min, spec.speed_max)
        };
        self.hold_left = rng.range_u32(spec.hold_min_ticks, spec.hold_max_ticks);
    }

    /// Position on the ground, metres.
    pub fn position(&self, roads: &RoadGraph) -> Vector2<f64> {
        let a = roads.nodes()[self.from];
        let b = roads.nodes()[self.to];
        // The same bits as `(b - a).norm()`, whichever way the target drives.
        let len = roads.edge_length(self.edge);
        a + (b - a) * (self.along_m / len)
    }

    /// Unit heading along the current road.
    pub fn heading(&self, roads: &RoadGraph) -> Vector2<f64> {
        (roads.nodes()[self.to] - roads.nodes()[self.from]).normalize()
    }

    /// Advance one tick.
    ///
    /// At a junction the target picks uniformly among the roads that are not a
    /// U-turn; it turns back only at a dead end. Distance left over at a
    /// junction carries on down the new road, so the speed is exact.
    pub fn step(&mut self, roads: &RoadGraph, spec: &TargetSpec, rng: &mut Rng) {
        if self.hold_left == 0 {
            self.new_speed(spec, rng);
        }
        self.hold_left -= 1;
        let mut left = self.speed;
        // A bounded loop: a tick crosses at most a handful of junctions
        // unless roads are shorter than the speed, which validation forbids.
        for _ in 0..64 {
            let len = roads.edge_length(self.edge);
            if self.along_m + left < len {
                self.along_m += left;
                return;
            }
            left -= len - self.along_m;
            self.turn(roads, rng);
        }
        self.along_m = 0.0;
    }

    fn turn(&mut self, roads: &RoadGraph, rng: &mut Rng) {
        let at = self.to;
        let out = roads.neighbours(at);
        let n_forward = out.iter().filter(|&&(e, _)| e != self.edge).count();
        let (edge, to) = if n_forward == 0 {
            // A dead end: the only way on is back.
            (self.edge, self.from)
        } else {
            let pick = rng.below(n_forward as u64) as usize;
            *out.iter()
                .filter(|&&(e, _)| e != self.edge)
                .nth(pick)
                .expect("pick < n_forward")
        };
        self.from = at;
        self.to = to;
        self.edge = edge;
        self.along_m = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::roads::Edge;

    fn spec() -> TargetSpec {
        TargetSpec {
            speed_min: 1.0,
            speed_max: 1.0,
            hold_min_ticks: 5,
            hold_max_ticks: 5,
            stop_probability: 0.0,
            start_node: None,
        }
    }

    #[test]
    fn junction_choices_are_uniform_and_never_u_turn() {
        // At the centre junction of the lattice (node 12 at (50, 50)) a target
        // arriving from the west must pick north, east or south, each a third of the time.
        let roads = RoadGraph::lattice(100.0, 25.0).unwrap();
        let mut rng = Rng::new(42);
        let mut counts = std::collections::HashMap::new();
        let n = 30_000;
        for _ in 0..n {
            let edge = roads
                .neighbours(11)
                .iter()
                .find(|&&(_, m)| m == 12)
                .unwrap()
                .0;
            let mut t = Target {
                from: 11,
                to: 12,
                edge,
                along_m: 24.5,
                speed: 1.0,
                hold_left: 10,
            };
            t.step(&roads, &spec(), &mut rng);
            assert_eq!(t.from, 12, "crossed the junction");
            assert_ne!(t.to, 11, "never a U-turn at a four-way junction");
            *counts.entry(t.to).or_insert(0u32) += 1;
        }
        assert_eq!(counts.len(), 3);
        for (&to, &c) in &counts {
            let share = f64::from(c) / f64::from(n);
            assert!((share - 1.0 / 3.0).abs() < 0.015, "to {to}: {share}");
        }
    }

    #[test]
    fn dead_end_turns_back() {
        let nodes = vec![Vector2::new(0.0, 0.0), Vector2::new(10.0, 0.0)];
        let roads = RoadGraph::new(nodes, vec![Edge { a: 0, b: 1 }], 100.0).unwrap();
        let mut rng = Rng::new(1);
        let mut t = Target {
            from: 0,
            to: 1,
            edge: 0,
            along_m: 9.5,
            speed: 1.0,
            hold_left: 10,
        };
        t.step(&roads, &spec(), &mut rng);
        assert_eq!((t.from, t.to), (1, 0));
        assert!((t.along_m - 0.5).abs() < 1e-12);
        assert!((t.position(&roads) - Vector2::new(9.5, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn target_stays_on_roads_with_speed_in_bounds() {
        let roads = RoadGraph::lattice(100.0, 25.0).unwrap();
        let sp = TargetSpec {
            speed_min: 0.5,
            speed_max: 1.5,
            hold_min_ticks: 2,
            hold_max_ticks: 6,
            stop_probability: 0.1,
            start_node: None,
        };
        let mut rng = Rng::new(9);
        let mut t = Target::new(&roads, 12, &sp, &mut rng);
        let mut stops = 0;
        for _ in 0..5_000 {
            let before = t.position(&roads);
            t.step(&roads, &sp, &mut rng);
            let p = t.position(&roads);
            assert!(roads.distance_to_road(&p) < 1e-9);
            assert!((0.0..=100.0).contains(&p.x) && (0.0..=100.0).contains(&p.y));
            // Along a lattice the path length bounds the displacement.
            assert!((p - before).norm() <= 1.5 + 1e-9);
            assert!(t.speed == 0.0 || (0.5..1.5).contains(&t.speed));
            if t.speed == 0.0 {
                stops += 1;
            }
        }
        assert!(stops > 0, "stops happen with probability 0.1");
    }
}
