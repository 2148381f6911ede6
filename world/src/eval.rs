//! Running policies for whole episodes, optionally recording a trace, on one
//! thread or several.

use std::sync::atomic::{AtomicU64, Ordering};

use nalgebra::Vector3;

use crate::env::{TargetSensor, World};
use crate::metrics::EpisodeMetrics;
use crate::policy::Policy;
use crate::reward::RewardBranch;
use crate::rng::derive_seed;
use crate::scenario::Scenario;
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

/// [`evaluate`] on `jobs` worker threads, each flying its own policy from
/// `make_policy` in its own world: episode `k` still has seed
/// `eval_episode_seed(seed, k)`, and every policy forgets everything at
/// reset, so each episode's metrics are the same whichever thread flies it.
/// They come back in episode order, bit for bit what [`evaluate`] returns,
/// for every `jobs`. `progress` is called with the number of episodes done.
pub fn evaluate_jobs(
    scenario: &Scenario,
    make_policy: &(dyn Fn() -> Box<dyn Policy> + Sync),
    episodes: u64,
    seed: u64,
    jobs: usize,
    progress: &(dyn Fn(u64) + Sync),
) -> Vec<EpisodeMetrics> {
    evaluate_jobs_sensed(
        scenario,
        make_policy,
        &|| None,
        episodes,
        seed,
        jobs,
        progress,
    )
}

/// [`evaluate_jobs`] with each worker's world sensing the target with the
/// sensor `make_sensor` makes ([`World::set_sensor`]; `None`: the
/// scenario's own).
pub fn evaluate_jobs_sensed(
    scenario: &Scenario,
    make_policy: &(dyn Fn() -> Box<dyn Policy> + Sync),
    make_sensor: &(dyn Fn() -> Option<Box<dyn TargetSensor>> + Sync),
    episodes: u64,
    seed: u64,
    jobs: usize,
    progress: &(dyn Fn(u64) + Sync),
) -> Vec<EpisodeMetrics> {
    let new_world = || {
        let mut world = World::new(scenario.clone());
        world.set_sensor(make_sensor());
        world
    };
    let workers = jobs.clamp(1, usize::try_from(episodes).unwrap_or(usize::MAX).max(1));
    if workers == 1 {
        let mut world = new_world();
        return evaluate(&mut world, make_policy().as_mut(), episodes, seed, progress);
    }
    // Workers take the next episode as they finish one, so a slow episode
    // holds up one thread only; results are put back in order by index.
    let next = AtomicU64::new(0);
    let done = AtomicU64::new(0);
    let mut flown: Vec<(u64, EpisodeMetrics)> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..workers)
            .map(|_| {
                scope.spawn(|| {
                    let mut world = new_world();
                    let mut policy = make_policy();
                    let mut mine = Vec::new();
                    loop {
                        let k = next.fetch_add(1, Ordering::Relaxed);
                        if k >= episodes {
                            return mine;
                        }
                        let seed_k = eval_episode_seed(seed, k);
                        mine.push((k, run_episode(&mut world, policy.as_mut(), seed_k, None)));
                        progress(done.fetch_add(1, Ordering::Relaxed) + 1);
                    }
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| match h.join() {
                Ok(mine) => mine,
                // A worker only runs the world and a policy, as a serial
                // evaluation would; pass its panic on unchanged.
                Err(panic) => std::panic::resume_unwind(panic),
            })
            .collect()
    });
    flown.sort_by_key(|&(k, _)| k);
    flown.into_iter().map(|(_, m)| m).collect()
}
