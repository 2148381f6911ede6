//! Episode metrics: the paper's three, and what they hide.

use crate::policy::ShieldCounters;
use crate::reward::{RewardBranch, StepFacts};

/// Running counts for one episode, updated by [`crate::World::step`].
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeTally {
    /// The vehicle's altitude band, lowest and highest, metres.
    band_m: (f64, f64),
    /// The episode's length in ticks, flown or not.
    t_max: u32,
    steps: u32,
    visible_steps: u32,
    distance_sum_m: f64,
    distance_3d_sum_m: f64,
    altitude_sum_m: f64,
    altitude_quarters: [u32; 4],
    reward_sum: f64,
    collision_steps: u32,
    occluded_steps: u32,
    hidden_steps: u32,
    current_loss: u32,
    longest_loss: u32,
    /// How the loss in progress began.
    loss_cause: Option<LossCause>,
    lost: LostSteps,
    first_sight: Option<u32>,
}

/// How a loss of sight began: what was true at its first step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LossCause {
    /// The target drove under a roof: no flight could see it then.
    Roof,
    /// The UAV was inside a building.
    Collision,
    /// A building blocked the line of sight, the target in the open.
    Blocked,
    /// The target left the footprint, in the open and in sight.
    LeftFootprint,
}

/// Steps without sight, by how the loss they belong to began
/// ([`LossCause`]): the whole loss counts to its first step's cause, so a
/// target that drove under a roof and came out unseen counts as a roof
/// loss throughout. They sum to `steps - visible_steps`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct LostSteps {
    /// Losses that began with the target under a roof.
    pub roof: u32,
    /// Losses that began with the UAV in a building.
    pub collision: u32,
    /// Losses that began with a building in the line of sight.
    pub blocked: u32,
    /// Losses that began with the target out of the footprint.
    pub left_footprint: u32,
}

impl LostSteps {
    fn add(&mut self, cause: LossCause) {
        let n = match cause {
            LossCause::Roof => &mut self.roof,
            LossCause::Collision => &mut self.collision,
            LossCause::Blocked => &mut self.blocked,
            LossCause::LeftFootprint => &mut self.left_footprint,
        };
        *n += 1;
    }
}

impl EpisodeTally {
    /// An empty tally for an episode of `t_max` ticks flown by a vehicle
    /// whose altitude band is `band_m`.
    pub fn new(band_m: (f64, f64), t_max: u32) -> EpisodeTally {
        EpisodeTally {
            band_m,
            t_max,
            steps: 0,
            visible_steps: 0,
            distance_sum_m: 0.0,
            distance_3d_sum_m: 0.0,
            altitude_sum_m: 0.0,
            altitude_quarters: [0; 4],
            reward_sum: 0.0,
            collision_steps: 0,
            occluded_steps: 0,
            hidden_steps: 0,
            current_loss: 0,
            longest_loss: 0,
            loss_cause: None,
            lost: LostSteps::default(),
            first_sight: None,
        }
    }

    /// Counts one tick: its facts, reward and branch, and whether the
    /// target was `hidden` (inside a building's footprint, see
    /// [`EpisodeMetrics::hidden_steps`]).
    pub(crate) fn record(
        &mut self,
        f: &StepFacts,
        reward: f64,
        branch: RewardBranch,
        hidden: bool,
    ) {
        self.steps += 1;
        self.hidden_steps += u32::from(hidden);
        self.distance_sum_m += f.dist_xy_m;
        // The target is on the ground, so its height gap is the altitude.
        self.distance_3d_sum_m += f.dist_xy_m.hypot(f.alt_m);
        self.altitude_sum_m += f.alt_m;
        let (lo, hi) = self.band_m;
        let quarter = match hi > lo {
            // `as` truncates toward zero and saturates (NaN to 0), which is
            // the floor clamped to [0, 3] without a call to `floor`.
            true => (((f.alt_m - lo) / (hi - lo) * 4.0) as usize).min(3),
            false => 0,
        };
        self.altitude_quarters[quarter] += 1;
        self.reward_sum += reward;
        match branch {
            RewardBranch::Visible => {
                self.visible_steps += 1;
                self.current_loss = 0;
                self.loss_cause = None;
                self.first_sight.get_or_insert(self.steps);
            }
            other => {
                let cause = *self.loss_cause.get_or_insert(match other {
                    _ if hidden => LossCause::Roof,
                    RewardBranch::Collision => LossCause::Collision,
                    RewardBranch::Occluded => LossCause::Blocked,
                    _ => LossCause::LeftFootprint,
                });
                self.lost.add(cause);
                self.current_loss += 1;
                self.longest_loss = self.longest_loss.max(self.current_loss);
                match other {
                    RewardBranch::Collision => self.collision_steps += 1,
                    RewardBranch::Occluded => self.occluded_steps += 1,
                    _ => {}
                }
            }
        }
    }

    /// The finished episode's metrics, with the policy's own counters.
    pub fn metrics(&self, shield: ShieldCounters) -> EpisodeMetrics {
        let per_step = |sum: f64| match self.steps {
            0 => 0.0,
            n => sum / f64::from(n),
        };
        EpisodeMetrics {
            steps: self.steps,
            visible_steps: self.visible_steps,
            avg_distance_m: per_step(self.distance_sum_m),
            avg_distance_3d_m: per_step(self.distance_3d_sum_m),
            avg_altitude_m: per_step(self.altitude_sum_m),
            altitude_quarters: self.altitude_quarters.map(|n| per_step(f64::from(n))),
            reward: self.reward_sum,
            reward_per_tick: match self.t_max {
                0 => 0.0,
                n => self.reward_sum / f64::from(n),
            },
            collision_steps: self.collision_steps,
            occluded_steps: self.occluded_steps,
            hidden_steps: self.hidden_steps,
            longest_loss: self.longest_loss,
            lost: self.lost,
            first_sight: self.first_sight,
            shield_interventions: shield.interventions.into(),
            shield_collision_blocks: shield.collision_blocks().into(),
            shield_static_blocks: shield.static_blocks.into(),
            shield_moving_blocks: shield.moving_blocks.into(),
            shield_altitude_masks: shield.altitude_masks.into(),
            shield_arena_masks: shield.arena_masks.into(),
            shield_forced: shield.forced.into(),
        }
    }
}

/// One episode's metrics.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct EpisodeMetrics {
    /// Steps taken (`t_max` unless the UAV crashed).
    pub steps: u32,
    /// Steps with the target visible: the paper's "Avg. Time" (out of `t_max`).
    pub visible_steps: u32,
    /// Mean horizontal UAV-target distance over the steps: the paper's "Avg. Distance", metres.
    pub avg_distance_m: f64,
    /// Mean 3D UAV-target distance over the steps, metres: the horizontal
    /// distance with the altitude, which a policy that sees from high up
    /// cannot hide.
    pub avg_distance_3d_m: f64,
    /// Mean altitude over the steps, metres.
    pub avg_altitude_m: f64,
    /// Share of the steps flown in each quarter of the vehicle's altitude
    /// band, lowest first (the top of the band counts in the last).
    pub altitude_quarters: [f64; 4],
    /// Sum of the world's reward: the paper's "Avg. Reward" is its mean over episodes.
    pub reward: f64,
    /// The world's reward (Algorithm 1) per tick of the episode's `t_max`:
    /// the paper's objective on a scale that does not grow with the
    /// episode's length. Ticks a crash cut off count 0.
    pub reward_per_tick: f64,
    /// Steps spent inside a building (at most 1 when a collision ends the episode).
    pub collision_steps: u32,
    /// Steps with the line of sight blocked.
    pub occluded_steps: u32,
    /// Steps with the target inside a building's footprint, on a road that
    /// runs under it. Every line of sight to a point inside a cylinder
    /// crosses the cylinder, so no flight sees the target then: these steps
    /// are the part of `occluded_steps` (or of a collision step) that no
    /// policy can avoid, and `steps - hidden_steps` bounds the visible
    /// steps of any flight, the oracle's included.
    pub hidden_steps: u32,
    /// Longest run of steps without sight.
    pub longest_loss: u32,
    /// Steps without sight, by how their loss began.
    pub lost: LostSteps,
    /// Step (1-based) of the first sight, if any.
    pub first_sight: Option<u32>,
    /// Moves the policy's action shield replaced, for any hazard.
    pub shield_interventions: u64,
    /// Of those, the moves into a known building (static or moving).
    pub shield_collision_blocks: u64,
    /// Of those, into a static building.
    pub shield_static_blocks: u64,
    /// Of those, too close to a moving building.
    pub shield_moving_blocks: u64,
    /// Of the interventions, out of the altitude band.
    pub shield_altitude_masks: u64,
    /// Of the interventions, out of the arena and its margin.
    pub shield_arena_masks: u64,
    /// Ticks where no move was safe and the least bad one was flown.
    pub shield_forced: u64,
}

/// A mean and the half-width of its 95 % confidence interval.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Stat {
    /// Sample mean.
    pub mean: f64,
    /// Half-width of the 95 % interval of the mean (Student's t).
    pub ci95: f64,
}

impl Stat {
    /// The mean and 95 % interval of `xs` (zero width for fewer than two samples).
    pub fn of(xs: impl Iterator<Item = f64> + Clone) -> Stat {
        let n = xs.clone().count();
        if n == 0 {
            return Stat {
                mean: 0.0,
                ci95: 0.0,
            };
        }
        let mean = xs.clone().sum::<f64>() / n as f64;
        if n < 2 {
            return Stat { mean, ci95: 0.0 };
        }
        let var = xs.map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1) as f64;
        Stat {
            mean,
            ci95: t975(n - 1) * (var / n as f64).sqrt(),
        }
    }
}

/// The 97.5 % quantile of Student's t with `dof` degrees of freedom.
fn t975(dof: usize) -> f64 {
    const TABLE: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match dof {
        0 => f64::INFINITY,
        1..=30 => TABLE[dof - 1],
        31..=60 => 2.000,
        61..=120 => 1.980,
        _ => 1.960,
    }
}

/// Metrics averaged over episodes.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Summary {
    /// Number of episodes.
    pub episodes: usize,
    /// Average horizontal distance, metres.
    pub avg_distance_m: Stat,
    /// Average 3D distance, metres.
    pub avg_distance_3d_m: Stat,
    /// Average altitude, metres.
    pub avg_altitude_m: Stat,
    /// Share of the steps in each quarter of the altitude band, lowest first.
    pub altitude_quarters: [Stat; 4],
    /// Visible steps per episode.
    pub visible_steps: Stat,
    /// Reward per episode.
    pub reward: Stat,
    /// Reward per tick of `t_max`.
    pub reward_per_tick: Stat,
    /// Episodes with at least one collision.
    pub collision_episodes: usize,
    /// Occluded steps per episode.
    pub occluded_steps: Stat,
    /// Steps with the target under a roof, per episode.
    pub hidden_steps: Stat,
    /// Longest loss of sight per episode.
    pub longest_loss: Stat,
    /// Lost steps per episode in losses that began under a roof.
    pub lost_roof: Stat,
    /// ... that began with the UAV in a building.
    pub lost_collision: Stat,
    /// ... that began with a building in the line of sight.
    pub lost_blocked: Stat,
    /// ... that began with the target out of the footprint.
    pub lost_left_footprint: Stat,
    /// First sight per episode, over the episodes with one.
    pub first_sight: Stat,
    /// Shield interventions per episode.
    pub shield_interventions: Stat,
    /// Shield interventions against a move into a building, per episode.
    pub shield_collision_blocks: Stat,
    /// Of those, static buildings, per episode.
    pub shield_static_blocks: Stat,
    /// Of those, moving buildings, per episode.
    pub shield_moving_blocks: Stat,
    /// Interventions against leaving the altitude band, per episode.
    pub shield_altitude_masks: Stat,
    /// Interventions against leaving the arena and its margin, per episode.
    pub shield_arena_masks: Stat,
    /// Ticks flown on the shield's least bad move, per episode.
    pub shield_forced: Stat,
}

impl Summary {
    /// Summarise episodes.
    pub fn of(eps: &[EpisodeMetrics]) -> Summary {
        let it = eps.iter();
        Summary {
            episodes: eps.len(),
            avg_distance_m: Stat::of(it.clone().map(|e| e.avg_distance_m)),
            avg_distance_3d_m: Stat::of(it.clone().map(|e| e.avg_distance_3d_m)),
            avg_altitude_m: Stat::of(it.clone().map(|e| e.avg_altitude_m)),
            altitude_quarters: [0, 1, 2, 3]
                .map(|q| Stat::of(it.clone().map(move |e| e.altitude_quarters[q]))),
            visible_steps: Stat::of(it.clone().map(|e| f64::from(e.visible_steps))),
            reward: Stat::of(it.clone().map(|e| e.reward)),
            reward_per_tick: Stat::of(it.clone().map(|e| e.reward_per_tick)),
            collision_episodes: eps.iter().filter(|e| e.collision_steps > 0).count(),
            occluded_steps: Stat::of(it.clone().map(|e| f64::from(e.occluded_steps))),
            hidden_steps: Stat::of(it.clone().map(|e| f64::from(e.hidden_steps))),
            longest_loss: Stat::of(it.clone().map(|e| f64::from(e.longest_loss))),
            lost_roof: Stat::of(it.clone().map(|e| f64::from(e.lost.roof))),
            lost_collision: Stat::of(it.clone().map(|e| f64::from(e.lost.collision))),
            lost_blocked: Stat::of(it.clone().map(|e| f64::from(e.lost.blocked))),
            lost_left_footprint: Stat::of(it.clone().map(|e| f64::from(e.lost.left_footprint))),
            first_sight: Stat::of(it.clone().filter_map(|e| e.first_sight.map(f64::from))),
            shield_interventions: Stat::of(it.clone().map(|e| e.shield_interventions as f64)),
            shield_collision_blocks: Stat::of(it.clone().map(|e| e.shield_collision_blocks as f64)),
            shield_static_blocks: Stat::of(it.clone().map(|e| e.shield_static_blocks as f64)),
            shield_moving_blocks: Stat::of(it.clone().map(|e| e.shield_moving_blocks as f64)),
            shield_altitude_masks: Stat::of(it.clone().map(|e| e.shield_altitude_masks as f64)),
            shield_arena_masks: Stat::of(it.clone().map(|e| e.shield_arena_masks as f64)),
            shield_forced: Stat::of(it.map(|e| e.shield_forced as f64)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stat_matches_hand_computation() {
        // Mean 2, sample variance 1 (1, 2, 3), t(2) = 4.303, se = 1/sqrt(3).
        let s = Stat::of([1.0, 2.0, 3.0].into_iter());
        assert!((s.mean - 2.0).abs() < 1e-12);
        assert!((s.ci95 - 4.303 / 3f64.sqrt()).abs() < 1e-9);
        assert_eq!(Stat::of([5.0].into_iter()).ci95, 0.0);
    }

    /// A step with the target in the footprint, 2 m away, at 10 m.
    fn in_view() -> StepFacts {
        StepFacts {
            collided: false,
            occluded: false,
            in_footprint: true,
            dist_xy_m: 2.0,
            alt_m: 10.0,
        }
    }

    #[test]
    fn tally_tracks_losses_and_first_sight() {
        let f = in_view();
        let mut t = EpisodeTally::new((5.0, 40.0), 10);
        for b in [
            RewardBranch::NotVisible,
            RewardBranch::Occluded,
            RewardBranch::Visible,
            RewardBranch::NotVisible,
            RewardBranch::NotVisible,
            RewardBranch::NotVisible,
            RewardBranch::Visible,
        ] {
            t.record(&f, 1.0, b, b == RewardBranch::Occluded);
        }
        let m = t.metrics(ShieldCounters::default());
        assert_eq!((m.steps, m.visible_steps, m.occluded_steps), (7, 2, 1));
        assert_eq!(m.hidden_steps, 1);
        assert_eq!(m.longest_loss, 3);
        assert_eq!(m.first_sight, Some(3));
        assert!((m.reward - 7.0).abs() < 1e-12);
        // The first loss began out of the footprint (its occluded, hidden
        // second step counts to it); the second likewise.
        assert_eq!(
            m.lost,
            LostSteps {
                left_footprint: 5,
                ..LostSteps::default()
            }
        );
    }

    /// Each loss counts whole to how it began: under a roof, with a
    /// building in the way, in a building, out of the footprint.
    #[test]
    fn lost_steps_count_to_the_cause_of_their_loss() {
        let f = in_view();
        let mut t = EpisodeTally::new((5.0, 40.0), 20);
        let (o, n, v, c) = (
            RewardBranch::Occluded,
            RewardBranch::NotVisible,
            RewardBranch::Visible,
            RewardBranch::Collision,
        );
        // (branch, hidden): a roof loss of 3 that ends out of the
        // footprint; a blocked loss of 2; a footprint loss of 1; a
        // collision.
        let steps = [
            (o, true),
            (o, true),
            (n, false),
            (v, false),
            (o, false),
            (n, false),
            (v, false),
            (n, false),
            (v, false),
            (c, false),
        ];
        for (b, hidden) in steps {
            t.record(&f, 0.0, b, hidden);
        }
        let m = t.metrics(ShieldCounters::default());
        assert_eq!(
            m.lost,
            LostSteps {
                roof: 3,
                collision: 1,
                blocked: 2,
                left_footprint: 1,
            }
        );
        let l = m.lost;
        assert_eq!(
            l.roof + l.collision + l.blocked + l.left_footprint,
            m.steps - m.visible_steps
        );
    }

    #[test]
    fn tally_measures_height_and_the_reward_per_tick() {
        // A 5-40 m band: quarters from 5, 13.75, 22.5 and 31.25 m; the top
        // of the band counts in the last.
        let mut t = EpisodeTally::new((5.0, 40.0), 10);
        for alt_m in [5.0, 10.0, 40.0, 40.0] {
            let f = StepFacts {
                collided: false,
                occluded: false,
                in_footprint: true,
                dist_xy_m: 3.0,
                alt_m,
            };
            t.record(&f, 2.5, RewardBranch::Visible, false);
        }
        let m = t.metrics(ShieldCounters::default());
        assert_eq!(m.altitude_quarters, [0.5, 0.0, 0.0, 0.5]);
        assert!((m.avg_altitude_m - 23.75).abs() < 1e-12);
        let d3 = (34.0f64.sqrt() + 109.0f64.sqrt() + 2.0 * 1609.0f64.sqrt()) / 4.0;
        assert!((m.avg_distance_3d_m - d3).abs() < 1e-12);
        assert!((m.avg_distance_m - 3.0).abs() < 1e-12);
        // Four ticks of ten flown: the six not flown count 0.
        assert!((m.reward_per_tick - 1.0).abs() < 1e-12);
    }
}
