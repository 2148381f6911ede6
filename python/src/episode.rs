//! One world and its observation encoder: a Gymnasium episode in Rust.
//!
//! [`Episode`] owns a [`World`] and the runtime's [`Tracker`]. Each tick the
//! world's `Sensed` becomes a runtime `Perception` through
//! `perception::perceive` (the conversion the trainer, `tfdqn eval`
//! and the SITL bridge use), the tracker remembers it, and
//! [`runtime::encode`] makes the observation: exactly the vector
//! `runtime::Pilot::prepare` hands a network, without the shield's mask or
//! the lost-target sweep, which are the flown agent's business, not the
//! environment's. The environment observes through contract v1 (its first
//! [`OBS_LEN`] features): v2's own motion and belief need the pilot's
//! memory, which Python does not drive yet.

use perception::perceive;
use runtime::{encode, Context, Contract, Observation, Tracker};
use world::reward::RewardBranch;
use world::scenario::CollisionMode;
use world::{Action, Scenario, World};

/// Features of the environment's observation: contract v1's.
pub const OBS_LEN: usize = Contract::V1.len();

/// What one step did, for Gymnasium's `step` tuple and `info`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepReport {
    /// The world's reward (Algorithm 1).
    pub reward: f64,
    /// The episode ended on a collision (`on_collision = "end"`).
    pub terminated: bool,
    /// The episode reached `t_max` without a collision ending it.
    pub truncated: bool,
    /// Algorithm 1's visible branch: in the footprint, in sight, no collision.
    pub visible: bool,
    /// A building blocks the line of sight.
    pub occluded: bool,
    /// The UAV is inside a building.
    pub collided: bool,
    /// The camera reported the target (visible, and not a sensor miss).
    pub detected: bool,
    /// Horizontal distance from the UAV to the target, metres (ground truth).
    pub distance_m: f64,
    /// Ticks since the reset.
    pub tick: u32,
}

/// Why a step was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StepError {
    /// The action index names no move of the scenario.
    BadAction {
        /// The index given.
        action: i64,
        /// How many moves the scenario offers.
        n_actions: usize,
    },
    /// The episode is over; it needs a reset first.
    EpisodeOver,
}

impl std::fmt::Display for StepError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StepError::BadAction { action, n_actions } => write!(
                f,
                "action {action} is not a move of this scenario (it has {n_actions}: 0..={})",
                n_actions.saturating_sub(1)
            ),
            StepError::EpisodeOver => {
                write!(
                    f,
                    "the episode is over (terminated or truncated): call reset() first"
                )
            }
        }
    }
}

impl std::error::Error for StepError {}

/// A world, its tracker and the current observation.
#[derive(Clone, Debug)]
pub struct Episode {
    world: World,
    tracker: Tracker,
    obs: Observation,
    actions: &'static [Action],
    end_on_collision: bool,
}

impl Episode {
    /// A world on `scenario`, reset with seed 0.
    pub fn new(scenario: Scenario) -> Episode {
        let actions = scenario.uav.actions();
        let end_on_collision = scenario.on_collision == CollisionMode::End;
        let mut e = Episode {
            world: World::new(scenario),
            tracker: Tracker::new(),
            obs: Observation([0.0; runtime::OBS_LEN]),
            actions,
            end_on_collision,
        };
        e.reset(0);
        e
    }

    /// Starts the episode of `seed`: the one `tfdqn eval` flies for that
    /// episode seed (`world::eval::run_episode`).
    pub fn reset(&mut self, seed: u64) {
        self.world.reset(seed);
        self.tracker.reset();
        self.observe();
    }

    /// Takes move `action` (an index into the scenario's moves).
    pub fn step(&mut self, action: i64) -> Result<StepReport, StepError> {
        let action = self.action(action)?;
        if self.world.done() {
            return Err(StepError::EpisodeOver);
        }
        let out = self.world.step(action);
        self.observe();
        let collided = out.branch == RewardBranch::Collision;
        let terminated = out.done && collided && self.end_on_collision;
        Ok(StepReport {
            reward: out.reward,
            terminated,
            truncated: out.done && !terminated,
            visible: out.visible,
            occluded: out.branch == RewardBranch::Occluded,
            collided,
            ..self.report()
        })
    }

    /// The move with index `action`, checked.
    pub fn action(&self, action: i64) -> Result<Action, StepError> {
        usize::try_from(action)
            .ok()
            .and_then(|i| self.actions.get(i).copied())
            .ok_or(StepError::BadAction {
                action,
                n_actions: self.actions.len(),
            })
    }

    /// What is known without a step (after a reset): no Algorithm 1 flags.
    pub fn report(&self) -> StepReport {
        let s = self.world.sense();
        StepReport {
            detected: s.target_from_uav.is_some(),
            distance_m: (self.world.uav_position().xy() - self.world.target_position().xy()).norm(),
            tick: self.world.tick(),
            ..StepReport::default()
        }
    }

    fn observe(&mut self) {
        let p = perceive(&self.world.sense());
        self.tracker.update(&p);
        self.obs = encode(&p, &self.tracker, &Context::default());
    }

    /// The current observation.
    pub fn obs(&self) -> &[f32] {
        &self.obs.0[..OBS_LEN]
    }

    /// The world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The number of moves.
    pub fn n_actions(&self) -> usize {
        self.actions.len()
    }
}
