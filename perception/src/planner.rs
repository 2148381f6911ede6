//! `--policy belief`: a planner over the road-map belief, the strongest
//! causal flyer we have, and so the causal ceiling beside the clairvoyant
//! oracle.
//!
//! It knows what the runtime knows (the road map, the buildings as they
//! stand now, its own position, the camera's detections) and the
//! scenario's target model as the scenario declares it (the speed range,
//! how often the speed changes, the chance of a stop, the camera's noise
//! and misses); never the target's path. Each tick:
//!
//! 1. The road-map belief (`runtime::belief`, [`MAX_PARTICLES`] particles)
//!    takes in what the camera saw and did not see.
//! 2. A copy of it is thinned to [`PlannerConfig::hypotheses`] particles
//!    drawn by weight, and each is driven [`PlannerConfig::horizon`] ticks
//!    ahead by the motion model: sampled futures of the target.
//! 3. Candidate flights are rolled out against every future with the
//!    world's own rules (`Uav::apply` for the moves, the camera's footprint
//!    and `Cylinder::blocks_segment` for what is seen, a clearance from
//!    every building) and scored by the expected number of ticks the
//!    target is seen, sooner counting a little more.
//! 4. The first move of the best flight is flown, through the runtime's
//!    shield (`runtime::Pilot`), as a blob's is.
//!
//! A candidate flight chases one future at one height: each tick it takes
//! the safe move that brings it closest to where that future puts the
//! target a lead of ticks later (none, a third of the horizon, or its end:
//! a vehicle no faster than the target catches it only by cutting across),
//! and to its height, height first or ground first. The futures chased are
//! the [`PlannerConfig::chases`] most different ones; every move of the
//! action set is also tried as the first move of the best flight, so the
//! shield always has a score for each.
//!
//! A flight is scored closed-loop in the one way that matters: in each
//! future, from the first tick the flight sees the target it follows that
//! target, as the planner will once a detection has gathered its belief.
//! Scored open-loop instead (every future flown the same path), a flight
//! that hedges high and far above several branches beats one that stays
//! close enough to follow whichever branch the target takes (on a
//! development seed, the closed-loop score was the largest single gain on
//! urban-hard and authors-sim, where branches are many).
//!
//! Why sampled futures and chasing flights rather than POMCP: POMCP's tree
//! over move and observation histories branches six ways each tick, and a
//! 20-tick horizon (the far side of a block) is out of reach of any budget a
//! table of 100 episodes can afford; the chasing flights are the few macro
//! moves that matter here (stay over one hypothesis, at the height that sees
//! it past the buildings), and replanning every tick closes the loop. What
//! it gives up: it never plans to look first and decide later, so it values
//! information only through the belief it replans from and the follow rule.
//!
//! Under a multicopter it plans the same way, the hop's moves from where
//! the estimate puts the vehicle, and its first move is flown as a
//! setpoint through the dynamics like any policy's; replanning every tick
//! absorbs the lag. A version whose flights modelled the lag (a velocity
//! and acceleration step a tick, the limits of `MulticopterSpec`) flew
//! lower and lost the target out of the footprint more often on a
//! development seed, so it was dropped: the planner is the causal ceiling
//! of the hop, and only a baseline under a multicopter.
//!
//! The cost of a decision is a setting ([`PlannerConfig`]): at most
//! `flights * horizon * hypotheses` sight tests, each a footprint test and,
//! inside the footprint, one segment test per building, for about
//! `chases * 6 heights * 2 * 3 leads + 6` flights; a place and tick seen
//! twice in one decision is judged once, and so is following one future
//! from one place.

use nalgebra::{Vector2, Vector3};
use runtime::belief::{Belief, BeliefConfig};
use runtime::limits::MAX_PARTICLES;
use runtime::roadmap::RoadMap;
use runtime::{Action, ActionMask, ActionSet, Arena, Pilot};
use rustc_hash::FxHashMap;
use world::geometry::{Cylinder, Sight};
use world::policy::{Policy, ShieldCounters};
use world::uav::Uav;
use world::{Scenario, Sensed};

use crate::{perceive, road_map_of};

/// Clearance a planned move keeps from every building, metres, beyond
/// the shield's own check of the first move: the greedy baseline's.
const PLAN_CLEARANCE_M: f64 = 0.6;

/// Weight of a tick `k` ticks ahead is `DISCOUNT^k`: a sighting now is
/// worth a little more than one later, which the belief is less sure of.
const DISCOUNT: f32 = 0.98;

/// Per metre of distance from the flight's end to the hypotheses, taken off
/// its score: a tie-break that draws the vehicle toward the mass when no
/// flight sees anything within the horizon, far below one tick seen.
const DISTANCE_TIE_BREAK: f32 = 1e-4;

const N_ACTIONS: usize = Action::ALL.len();

/// Most futures a decision weighs: one bit each in the sight cache.
pub const MAX_HYPOTHESES: usize = 64;

/// How hard the planner thinks per decision.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct PlannerConfig {
    /// Sampled futures of the target each flight is scored against.
    pub hypotheses: usize,
    /// Ticks each flight looks ahead.
    pub horizon: u32,
    /// Futures chased: each at every candidate height, height first and
    /// ground first, with each lead.
    pub chases: usize,
}

impl Default for PlannerConfig {
    /// 24 futures, 24 ticks (the far side of a 25 m block at 1 m a tick),
    /// 8 chases.
    fn default() -> PlannerConfig {
        PlannerConfig {
            hypotheses: 24,
            horizon: 24,
            chases: 8,
        }
    }
}

/// The belief planner (module docs).
pub struct BeliefPlanner {
    cfg: PlannerConfig,
    /// The filter's settings, from the scenario's declared target model.
    model: BeliefConfig,
    pilot: Pilot,
    /// The episode's road map (rebuilt at the first tick after each reset:
    /// a family draws its roads per episode) and the belief on it.
    belief: Option<(Vec<u8>, Belief)>,
    /// The buildings' centres last tick, to extrapolate moving ones.
    last_centres: Vec<Vector2<f64>>,
    /// Which futures each (tick ahead, cell, level) has been judged for,
    /// and which of them it sees, one bit a future.
    seen_cache: FxHashMap<CellKey, (u64, u64)>,
    /// What following a future from a cell is worth (see
    /// [`BeliefPlanner::follow`]), by cell, height and future.
    follow_cache: FxHashMap<(CellKey, u32, u32), (f32, f32)>,
}

/// A place in one decision's look ahead: ticks ahead, cell (moves east
/// and north of the vehicle) and level.
type CellKey = (u32, i32, i32, u32);

/// One decision's inputs, shared by every flight rolled out.
struct Lookahead<'s> {
    sensed: &'s Sensed<'s>,
    /// `futures[k][j]`: future `j`'s target position `k + 1` ticks ahead.
    futures: Vec<Vec<Vector3<f64>>>,
    /// The buildings `k + 1` ticks ahead, moving ones extrapolated.
    buildings: Vec<Vec<Cylinder>>,
    /// The vehicle now.
    start: Uav,
}

/// A candidate flight's rule: chase one future at one height, aiming
/// `lead` ticks ahead of where the future puts the target (a vehicle no
/// faster than the target catches it only by cutting across to where it
/// will be).
#[derive(Clone, Copy, Debug)]
struct Chase {
    future: usize,
    level: u32,
    height_first: bool,
    lead: usize,
}

/// The leads a chase aims with, as fractions of the horizon.
const LEADS: [f32; 3] = [0.0, 0.33, 1.0];

impl BeliefPlanner {
    /// The planner for `scenario`, thinking as `cfg` says.
    pub fn new(scenario: &Scenario, cfg: PlannerConfig) -> BeliefPlanner {
        let [lo, hi] = scenario.target_speed_range();
        let t = &scenario.target;
        let hold = 0.5 * (f64::from(t.hold_min_ticks) + f64::from(t.hold_max_ticks));
        let model = BeliefConfig {
            particles: MAX_PARTICLES,
            speed_min_m: lo as f32,
            speed_max_m: hi as f32,
            change_probability: (1.0 / hold.max(1.0)) as f32,
            stop_probability: t.stop_probability as f32,
            // The particles' own spacing, plus the camera's noise.
            detection_sigma_m: (1.0 + 2.0 * scenario.sensor.noise_std_m) as f32,
            miss_probability: scenario.sensor.miss_probability.max(0.01) as f32,
            seed: 0,
        };
        // Every move a fleet's vehicles may offer; the pilot drops `hold`
        // for a vehicle without it. The sweep is the planner's own job.
        let mut pilot = Pilot::new(ActionSet::WithHold);
        pilot.set_sweep(false);
        BeliefPlanner {
            cfg: PlannerConfig {
                hypotheses: cfg.hypotheses.clamp(1, MAX_HYPOTHESES),
                horizon: cfg.horizon.max(1),
                chases: cfg.chases.max(1),
            },
            model,
            pilot,
            belief: None,
            last_centres: Vec::new(),
            seen_cache: FxHashMap::default(),
            follow_cache: FxHashMap::default(),
        }
    }

    /// How hard it thinks.
    pub fn config(&self) -> PlannerConfig {
        self.cfg
    }

    /// How far the belief's nearest particle is from the ground point
    /// `at` in an arena of side `side_m`, metres; `None` before the first
    /// tick of an episode. For calibration: is the true target covered?
    pub fn nearest_particle_m(&self, side_m: f64, at: [f32; 2]) -> Option<f32> {
        let (bytes, belief) = self.belief.as_ref()?;
        let map = RoadMap::load(bytes, &Arena::square(side_m as f32)).ok()?;
        Some(belief.nearest_m(&map, at))
    }

    /// The belief after this tick's perception, and the sampled futures;
    /// none when the episode's road map is one the runtime refuses (over
    /// its capacity: `eval` refuses such a scenario before it flies), and
    /// the planner then flies the shield's first allowed move.
    fn futures(&mut self, sensed: &Sensed<'_>, p: &runtime::Perception) -> Vec<Vec<Vector3<f64>>> {
        let arena = Arena::square(sensed.side_m as f32);
        if self.belief.is_none() {
            let bytes = road_map_of(sensed.roads);
            if let Ok(map) = RoadMap::load(&bytes, &arena) {
                let belief = Belief::new(&map, self.model);
                self.belief = Some((bytes, belief));
            }
        }
        let Some((bytes, belief)) = self.belief.as_mut() else {
            return Vec::new();
        };
        let Ok(map) = RoadMap::load(bytes, &arena) else {
            return Vec::new();
        };
        belief.update(&map, p);
        let mut ahead = belief.clone();
        ahead.thin(self.cfg.hypotheses);
        (0..self.cfg.horizon)
            .map(|_| {
                ahead.predict(&map);
                ahead
                    .particles()
                    .iter()
                    .map(|q| {
                        let [x, y] = ahead.position(&map, q);
                        Vector3::new(f64::from(x), f64::from(y), 0.0)
                    })
                    .collect()
            })
            .collect()
    }

    /// The buildings at each tick ahead: a moving one slides on at the
    /// velocity it showed since last tick.
    fn buildings_ahead(&mut self, sensed: &Sensed<'_>) -> Vec<Vec<Cylinder>> {
        let now: Vec<Vector2<f64>> = sensed.obstacles.iter().map(|c| c.center).collect();
        let velocity: Vec<Vector2<f64>> = match self.last_centres.len() == now.len() {
            true => now
                .iter()
                .zip(&self.last_centres)
                .map(|(a, b)| a - b)
                .collect(),
            false => vec![Vector2::zeros(); now.len()],
        };
        self.last_centres = now;
        (1..=self.cfg.horizon)
            .map(|k| {
                sensed
                    .obstacles
                    .iter()
                    .zip(&velocity)
                    .map(|(c, v)| Cylinder {
                        center: c.center + v * f64::from(k),
                        ..*c
                    })
                    .collect()
            })
            .collect()
    }

    /// The chases worth flying: the most different futures (by where they
    /// end, farther apart than a quarter of the top footprint), each at
    /// every candidate height, height first and ground first.
    fn chases(&self, look: &Lookahead<'_>) -> Vec<Chase> {
        let s = look.sensed;
        let Some(end) = look.futures.last() else {
            return Vec::new();
        };
        let apart = 0.25 * s.fov.half_width_m(s.uav_spec.h_max_m);
        let mut chosen: Vec<usize> = Vec::new();
        for (j, q) in end.iter().enumerate() {
            if chosen.len() >= self.cfg.chases {
                break;
            }
            if chosen.iter().all(|&i| (end[i] - q).xy().norm() > apart) {
                chosen.push(j);
            }
        }
        let levels = candidate_levels(s.level, s.uav_spec.n_levels);
        let mut out = Vec::new();
        let horizon = look.futures.len();
        for &future in &chosen {
            for &level in &levels {
                for height_first in [true, false] {
                    for lead in LEADS {
                        out.push(Chase {
                            future,
                            level,
                            height_first,
                            lead: (lead * horizon as f32) as usize,
                        });
                    }
                }
            }
        }
        out
    }

    /// Expected ticks seen by the flight that opens with `first` (if given)
    /// and then follows `chase`; `None` if it cannot open with `first`.
    ///
    /// The flight is closed-loop in the one way that matters: in each
    /// future, from the first tick it sees the target it follows that
    /// target (a chase of it with no lead, at the flight's height), as the
    /// planner will once a detection has gathered its belief. Until then
    /// every future shares the flight: nothing yet tells them apart.
    fn roll_out(
        &mut self,
        look: &Lookahead<'_>,
        first: Option<Action>,
        chase: Chase,
    ) -> Option<(Action, f32, Uav)> {
        let s = look.sensed;
        let horizon = look.futures.len();
        // The shared flight, tick by tick; it stops where no move is safe.
        let mut shared: Vec<Uav> = Vec::with_capacity(horizon);
        let mut opening = None;
        let mut uav = look.start;
        for k in 0..horizon {
            let buildings = &look.buildings[k];
            let moved = match (k, first) {
                (0, Some(a)) => {
                    let next = uav.apply(a, s.uav_spec, s.side_m);
                    (!hits(s, buildings, &next.position(s.uav_spec))).then_some((a, next))
                }
                _ => {
                    let aim = (k + chase.lead).min(horizon - 1);
                    let goal = &look.futures[aim][chase.future];
                    chase_move(s, buildings, uav, goal, chase)
                }
            };
            let Some((action, next)) = moved else { break };
            opening.get_or_insert(action);
            shared.push(next);
            uav = next;
        }
        // An opening `first` the planner finds unsafe still gets its
        // (lowest) score; the shield may allow it.
        let opening = first.or(opening)?;
        let mut total = 0.0;
        let mut far = 0.0;
        for j in 0..look.futures[0].len() {
            let mut weight = 1.0;
            let mut end = look.start;
            let mut lost = true;
            for (k, &uav) in shared.iter().enumerate() {
                end = uav;
                weight *= DISCOUNT;
                if self.sees(look, k, j, uav) {
                    // Seen: follow it from here.
                    let (after, end_far) = self.follow(look, k, j, uav, chase.level);
                    total += weight * (1.0 + after);
                    far += end_far;
                    lost = false;
                    break;
                }
            }
            if lost {
                // Never seen; a flight cut short by no safe move sees nothing
                // for the rest of the horizon, at a tick's cost each.
                let cut = (horizon - shared.len()) as f32;
                total -= weight * cut;
                far += (look.futures[horizon - 1][j].xy() - end.position(s.uav_spec).xy()).norm()
                    as f32;
            }
        }
        let n = look.futures[0].len().max(1) as f32;
        let last = shared.last().copied().unwrap_or(look.start);
        Some((opening, (total - DISTANCE_TIE_BREAK * far) / n, last))
    }

    /// Following future `j`'s target from `uav`, where the vehicle saw it
    /// `k + 1` ticks ahead, at height `level` (a chase with no lead, ground
    /// first) to the horizon: the ticks seen after tick `k`, discounted from
    /// the next one as 1, and the distance left to it at the end. Flights
    /// that meet at one place and tick share it (judged once a decision).
    fn follow(
        &mut self,
        look: &Lookahead<'_>,
        k: usize,
        j: usize,
        uav: Uav,
        level: u32,
    ) -> (f32, f32) {
        let s = look.sensed;
        let key = (self.cell_key(look, k, uav), level, j as u32);
        if let Some(&v) = self.follow_cache.get(&key) {
            return v;
        }
        let chase = Chase {
            future: j,
            level,
            height_first: false,
            lead: 0,
        };
        let horizon = look.futures.len();
        let (mut sum, mut weight, mut at) = (0.0, 1.0, uav);
        for t in k + 1..horizon {
            let Some((_, next)) = chase_move(s, &look.buildings[t], at, &look.futures[t][j], chase)
            else {
                sum -= weight * (horizon - t) as f32;
                break;
            };
            at = next;
            if self.sees(look, t, j, at) {
                sum += weight;
            }
            weight *= DISCOUNT;
        }
        let end_far =
            (look.futures[horizon - 1][j].xy() - at.position(s.uav_spec).xy()).norm() as f32;
        self.follow_cache.insert(key, (sum, end_far));
        (sum, end_far)
    }

    /// Tick ahead, cell (in moves from the vehicle) and level of `uav`.
    fn cell_key(&self, look: &Lookahead<'_>, k: usize, uav: Uav) -> CellKey {
        let step = look.sensed.uav_spec.step_m.max(1e-6);
        (
            k as u32,
            ((uav.x_m - look.start.x_m) / step).round() as i32,
            ((uav.y_m - look.start.y_m) / step).round() as i32,
            uav.level,
        )
    }

    /// Whether the vehicle at `uav` sees future `j`'s target `k + 1` ticks
    /// ahead: in the footprint, no building in the way.
    fn sees(&mut self, look: &Lookahead<'_>, k: usize, j: usize, uav: Uav) -> bool {
        let s = look.sensed;
        let key = self.cell_key(look, k, uav);
        let bit = 1u64 << j;
        let (judged, seen) = self.seen_cache.entry(key).or_insert((0, 0));
        if *judged & bit == 0 {
            let at = uav.position(s.uav_spec);
            let q = &look.futures[k][j];
            let visible = s.fov.covers(&at, q)
                && !look.buildings[k].iter().any(|c| c.blocks_segment(&at, q))
                && !s.prisms.blocks(&Sight::new(&at, q));
            *judged |= bit;
            if visible {
                *seen |= bit;
            }
        }
        *seen & bit != 0
    }

    /// Each move's score: the best flight opening with it.
    fn score_moves(
        &mut self,
        sensed: &Sensed<'_>,
        futures: Vec<Vec<Vector3<f64>>>,
    ) -> [Option<f32>; N_ACTIONS] {
        let buildings = self.buildings_ahead(sensed);
        let look = Lookahead {
            sensed,
            futures,
            buildings,
            start: Uav {
                x_m: sensed.uav.x,
                y_m: sensed.uav.y,
                level: sensed.level,
            },
        };
        self.seen_cache.clear();
        self.follow_cache.clear();
        let mut scores = [None::<f32>; N_ACTIONS];
        let mut best: Option<(Chase, f32)> = None;
        let keep = |scores: &mut [Option<f32>; N_ACTIONS], a: Action, v: f32| {
            let slot = &mut scores[a.index()];
            if slot.is_none_or(|old| v > old) {
                *slot = Some(v);
            }
        };
        for chase in self.chases(&look) {
            if let Some((a, v, _)) = self.roll_out(&look, None, chase) {
                keep(&mut scores, a, v);
                if best.is_none_or(|(_, b)| v > b) {
                    best = Some((chase, v));
                }
            }
        }
        if let Some((chase, _)) = best {
            for &a in sensed.uav_spec.actions() {
                if let Some((a, v, _)) = self.roll_out(&look, Some(a), chase) {
                    keep(&mut scores, a, v);
                }
            }
        }
        scores
    }
}

/// The heights a chase may fly at: every level of a band of up to five,
/// else the lowest, the highest, the middle, and two levels either side of
/// the current one.
fn candidate_levels(now: u32, n_levels: u32) -> Vec<u32> {
    let top = n_levels.saturating_sub(1);
    let mut levels: Vec<u32> = match n_levels <= 5 {
        true => (0..=top).collect(),
        false => vec![
            0,
            top,
            top / 2,
            now,
            now.saturating_sub(2),
            (now + 2).min(top),
        ],
    };
    levels.sort_unstable();
    levels.dedup();
    levels
}

/// Whether a vehicle at `p` is inside a building or within
/// [`PLAN_CLEARANCE_M`] of its wall and roof.
fn hits(s: &Sensed<'_>, buildings: &[Cylinder], p: &Vector3<f64>) -> bool {
    buildings.iter().any(|c| {
        let r = c.radius_m + PLAN_CLEARANCE_M;
        (p.xy() - c.center).norm_squared() <= r * r && p.z <= c.height_m + PLAN_CLEARANCE_M
    }) || s.prisms.within(p, PLAN_CLEARANCE_M)
}

/// `chase`'s move from `uav` toward `goal`: the safe move that leaves the
/// least distance to it, counting the ground distance in moves and the
/// height in levels, the height weighed ten times the ground when height
/// comes first and a tenth of it when the ground does. A move the vehicle
/// cannot make (up at the top, down at the bottom, out of the arena) is
/// not one.
fn chase_move(
    s: &Sensed<'_>,
    buildings: &[Cylinder],
    uav: Uav,
    goal: &Vector3<f64>,
    chase: Chase,
) -> Option<(Action, Uav)> {
    let height_weight = if chase.height_first { 10.0 } else { 0.1 };
    let step = s.uav_spec.step_m.max(1e-6);
    let mut best: Option<(Action, Uav, f64)> = None;
    for &a in s.uav_spec.actions() {
        let next = uav.apply(a, s.uav_spec, s.side_m);
        if next == uav && a != Action::Hold {
            continue;
        }
        if hits(s, buildings, &next.position(s.uav_spec)) {
            continue;
        }
        let ground = ((goal.x - next.x_m).abs() + (goal.y - next.y_m).abs()) / step;
        let height = f64::from(next.level.abs_diff(chase.level));
        let cost = ground + height_weight * height;
        if best.is_none_or(|(_, _, c)| cost < c) {
            best = Some((a, next, cost));
        }
    }
    best.map(|(a, next, _)| (a, next))
}

impl Policy for BeliefPlanner {
    fn name(&self) -> String {
        "belief".to_string()
    }

    fn reset(&mut self, episode_seed: u64) {
        self.pilot.reset();
        self.belief = None;
        self.model.seed = episode_seed;
        self.last_centres.clear();
    }

    fn act(&mut self, sensed: &Sensed<'_>) -> Action {
        let p = perceive(sensed);
        let futures = self.futures(sensed, &p);
        let prepared = self.pilot.prepare(&p);
        let scores = match futures.first().is_some_and(|f| !f.is_empty()) {
            true => self.score_moves(sensed, futures),
            false => [None; N_ACTIONS],
        };
        let best_in = |mask: ActionMask| {
            Action::ALL
                .iter()
                .copied()
                .filter(|a| mask.contains(a.index()))
                .filter_map(|a| scores[a.index()].map(|v| (a, v)))
                .fold(None::<(Action, f32)>, |best, (a, v)| match best {
                    Some((_, b)) if b >= v => best,
                    _ => Some((a, v)),
                })
                .map(|(a, _)| a)
                .or_else(|| {
                    Action::ALL
                        .iter()
                        .copied()
                        .find(|a| mask.contains(a.index()))
                })
        };
        self.pilot.finish(&prepared, best_in).action
    }

    fn counters(&self) -> ShieldCounters {
        self.pilot.shield_counters()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use world::policy::Greedy;
    use world::World;

    /// Over the same episodes of a paper arena, the planner repeats itself
    /// exactly, never hits a building, and sees the target more than the
    /// greedy tracker does.
    #[test]
    fn repeats_itself_and_tracks_better_than_greedy() {
        let scenario = Scenario::load("paper-n5").unwrap();
        let mut world = World::new(scenario.clone());
        let cfg = PlannerConfig {
            hypotheses: 12,
            horizon: 16,
            chases: 4,
        };
        let mut planner = BeliefPlanner::new(&scenario, cfg);
        let mut greedy = Greedy::new();
        let (mut seen, mut seen_greedy) = (0, 0);
        for seed in 0..3 {
            let m = world::eval::run_episode(&mut world, &mut planner, seed, None);
            let again = world::eval::run_episode(&mut world, &mut planner, seed, None);
            assert_eq!(format!("{m:?}"), format!("{again:?}"), "seed {seed}");
            assert_eq!(m.collision_steps, 0, "seed {seed}");
            seen += m.visible_steps;
            seen_greedy +=
                world::eval::run_episode(&mut world, &mut greedy, seed, None).visible_steps;
        }
        assert!(seen > seen_greedy, "{seen} <= greedy's {seen_greedy}");
    }

    /// The planner's belief, fed authors-sim's declared target model (no
    /// camera noise), keeps a particle within 3 m of the true target on
    /// nearly every tick it flies.
    #[test]
    fn its_belief_keeps_the_true_target() {
        let scenario = Scenario::load("authors-sim").unwrap();
        let mut world = World::new(scenario.clone());
        let mut planner = BeliefPlanner::new(&scenario, PlannerConfig::default());
        let (mut near, mut ticks) = (0, 0);
        for seed in 0..2 {
            world.reset(seed);
            planner.reset(seed);
            while !world.done() {
                let (action, side_m) = {
                    let sensed = world.sense();
                    (planner.act(&sensed), sensed.side_m)
                };
                let truth = world.target_position();
                let d = planner.nearest_particle_m(side_m, [truth.x as f32, truth.y as f32]);
                near += usize::from(d.is_some_and(|d| d <= 3.0));
                ticks += 1;
                world.step(action);
            }
        }
        assert!(near * 100 >= ticks * 99, "{near} of {ticks} ticks");
    }

    /// The heights a chase flies at stay in the band and include the
    /// current one.
    #[test]
    fn candidate_levels_are_in_the_band() {
        assert_eq!(candidate_levels(2, 4), vec![0, 1, 2, 3]);
        for (now, n) in [(0, 11), (5, 11), (10, 11), (9, 10)] {
            let levels = candidate_levels(now, n);
            assert!(
                levels.contains(&now) && levels.iter().all(|&l| l < n),
                "{levels:?}"
            );
            assert!(levels.windows(2).all(|w| w[0] < w[1]), "sorted, no repeats");
        }
    }
}
