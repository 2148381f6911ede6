//! One world and its observation encoder: a Gymnasium episode in Rust.
//!
//! [`Episode`] owns a [`World`] and a runtime [`Pilot`] with the shield on
//! and the sweep off. Each tick the world's `Sensed` becomes a runtime
//! `Perception` through `perception::perceive` (the conversion the trainer,
//! `tfdqn eval` and the SITL bridge use), and [`Pilot::prepare`] remembers
//! it, encodes it and masks the moves: the observation is exactly the vector
//! the runtime hands a network, and the action mask is the shield's allowed
//! moves, the ones a blob flying this world may choose from. The sweep,
//! which flies instead of the network once the target is long lost, is the
//! flown agent's business (`tfdqn.Policy.decide`), not the environment's.
//! The environment observes through an observation contract: v1 (the
//! first [`OBS_LEN`] features) by default, or v2, for which it keeps what
//! a v2 blob flies with: its own motion (the pilot's memory of the moves
//! flown) and the road-map belief of the target (`perception::EpisodeBelief`,
//! with the settings of the envelope the scenario exports, as the
//! trainer's v2 environments do).

use perception::{perceive, EpisodeBelief};
use runtime::{ActionMask, Contract, Observation, Pilot};
use world::reward::RewardBranch;
use world::scenario::CollisionMode;
use world::{Action, Scenario, World};

/// Features of the environment's observation by default: contract v1's.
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

/// Tells episodes apart: each reset takes the next number, so a
/// `tfdqn.Policy` flying an environment knows when a new episode began.
static EPISODES: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// A world, the decide path's memory of it, the current observation and
/// the shield's allowed moves.
#[derive(Clone, Debug)]
pub struct Episode {
    world: World,
    contract: Contract,
    /// The road-map belief, for contract v2.
    belief: Option<EpisodeBelief>,
    pilot: Pilot,
    obs: Observation,
    allowed: ActionMask,
    actions: &'static [Action],
    end_on_collision: bool,
    /// This episode's number among every reset in the process.
    id: u64,
}

impl Episode {
    /// A world on `scenario` observed through contract v1, reset with seed 0.
    pub fn new(scenario: Scenario) -> Episode {
        Episode::with_contract(scenario, Contract::V1)
    }

    /// A world on `scenario` observed through `contract`, reset with seed 0.
    pub fn with_contract(scenario: Scenario, contract: Contract) -> Episode {
        let belief = (contract == Contract::V2).then(|| trainer::envs::belief_for(&scenario));
        let actions = scenario.uav.actions();
        let end_on_collision = scenario.on_collision == CollisionMode::End;
        let mut pilot = Pilot::new(scenario.uav.action_set());
        pilot.set_sweep(false);
        let mut e = Episode {
            world: World::new(scenario),
            contract,
            belief,
            pilot,
            obs: Observation([0.0; runtime::OBS_LEN]),
            allowed: ActionMask::NONE,
            actions,
            end_on_collision,
            id: 0,
        };
        e.reset(0);
        e
    }

    /// Starts the episode of `seed`: the one `tfdqn eval` flies for that
    /// episode seed (`world::eval::run_episode`).
    pub fn reset(&mut self, seed: u64) {
        self.world.reset(seed);
        self.pilot.reset();
        if let Some(b) = &mut self.belief {
            b.reset();
        }
        self.id = EPISODES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        self.observe();
    }

    /// Takes move `action` (an index into the scenario's moves).
    pub fn step(&mut self, action: i64) -> Result<StepReport, StepError> {
        let action = self.action(action)?;
        if self.world.done() {
            return Err(StepError::EpisodeOver);
        }
        self.pilot.flown(action);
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
        let sensed = self.world.sense();
        let p = perceive(&sensed);
        if let Some(b) = &mut self.belief {
            // A v2 blob's order: the belief, then the decision.
            let summary = b.update(&sensed, &p, true);
            self.pilot.set_belief(summary);
        }
        let prepared = self.pilot.prepare(&p);
        self.obs = prepared.obs;
        self.allowed = prepared.allowed;
    }

    /// Whether move `i` (an index into the scenario's moves) is one the
    /// shield allows now: the moves a blob flying this world chooses from.
    pub fn allowed(&self, i: usize) -> bool {
        self.actions
            .get(i)
            .is_some_and(|a| self.allowed.contains(a.index()))
    }

    /// This episode's number among every reset in the process.
    pub fn id(&self) -> u64 {
        self.id
    }

    /// The current observation: its contract's features.
    pub fn obs(&self) -> &[f32] {
        &self.obs.0[..self.contract.len()]
    }

    /// Its observation contract.
    pub fn contract(&self) -> Contract {
        self.contract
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
