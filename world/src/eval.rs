//! Running policies for whole episodes, optionally recording a trace.

use nalgebra::Vector3;

use crate::env::World;
use crate::metrics::EpisodeMetrics;
use crate::policy::Policy;
use crate::reward::RewardBranch;
use crate::rng::derive_seed;
use crate::uav::Action;

/// Salt mixed into evaluation episode seeds. Trainers draw their training
/// episodes with [`training_episode_seed`], so the two sets never meet.
const EVAL_SALT: u64 = 0x5EED_E7A1_0000_0000;
const TRAIN_SALT: u64 = 0x5EED_76A1_0000_0000;

/// Seed of evaluation episode `k` of a run with seed `seed`.
pub fn eval_episode_seed(seed: u64, k: u64) -> u64 {
    derive_seed(seed ^ EVAL_SALT, k)
}

/// Seed of training episode `k` of a run with seed `seed` (disjoint stream from evaluation).
pub fn training_episode_seed(seed: u64, k: u64) -> u64 {
    derive_seed(seed ^ TRAIN_SALT, k)
}

/// One recorded tick of an episode, for plots and replays.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TraceStep {
    /// Tick after the step.
    pub tick: u32,
    /// The move taken.
    pub action: Action,
    /// UAV position after the step.
    pub uav: Vector3<f64>,
    /// Target position after the step.
    pub target: Vector3<f64>,
    /// The reward.
    pub reward: f64,
    /// The branch of Algorithm 1.
    pub branch: RewardBranch,
}

/// Run one episode of `policy` from `seed`; push every step into `trace` if given.
pub fn run_episode(
    world: &mut World,
    policy: &mut dyn Policy,
    seed: u64,
    mut trace: Option<&mut Vec<TraceStep>>,
) -> EpisodeMetrics {
    world.reset(seed);
    policy.reset(seed);
    while !world.done() {
        let action = policy.act(&world.sense());
        let out = world.step(action);
        if let Some(t) = trace.as_deref_mut() {
            t.push(TraceStep {
                tick: world.tick(),
                action,
                uav: world.uav_position(),
                target: world.target_position(),
                reward: out.reward,
                branch: out.branch,
            });
        }
    }
    world.tally().metrics(policy.counters())
}

/// Evaluate `policy` for `episodes` episodes whose seeds derive from `seed`.
/// `progress` is called after each episode with the number done.
pub fn evaluate(
    world: &mut World,
    policy: &mut dyn Policy,
    episodes: u64,
    seed: u64,
    mut progress: impl FnMut(u64),
) -> Vec<EpisodeMetrics> {
    (0..episodes)
        .map(|k| {
            let m = run_episode(world, policy, eval_episode_seed(seed, k), None);
            progress(k + 1);
            m
        })
        .collect()
}
