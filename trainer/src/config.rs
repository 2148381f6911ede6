//! The one training configuration (CleanRL style): every knob in one struct,
//! one doc line per field, derived values computed in one place.
//!
//! A run directory stores the resolved config as `config.toml`; `--resume`
//! reads it back, so a resumed run cannot silently change its settings.

use anyhow::Context as _;
use serde::{Deserialize, Serialize};

/// Most episodes one command flies or evaluates (`--episodes`,
/// `eval_episodes`): a million paper episodes are a day of `lookahead` and
/// about 100 MB of per-episode figures; a count past it is a typo, not a plan
/// (`--episodes 18446744073709551615` used to abort allocating).
pub const MAX_EPISODES: u64 = 1_000_000;

/// Most environment steps a run trains for (`total_steps`, `--steps`): ten
/// billion is months at the few thousand steps a second a run makes here.
pub const MAX_TOTAL_STEPS: u64 = 10_000_000_000;

/// Most observations the int8 export calibrates on (`calibration_states`,
/// `export --calibration-states`): they are held in memory (a few hundred
/// bytes each) and each is flown to collect it; 100 000 are 50 times the
/// default and about 30 MB.
pub const MAX_CALIBRATION_STATES: usize = 100_000;

/// Most teachers one distillation averages (`teachers`): each costs a
/// forward pass per gradient step.
pub const MAX_TEACHERS: usize = 8;

/// Largest config file read (`--config`, a run folder's `config.toml`),
/// bytes; a whole config is about 2 KiB.
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;

/// The TD loss.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Loss {
    /// The paper's squared TD error, `0.5 δ²`.
    Squared,
    /// Huber with threshold 1 (SB3's default): squared inside, linear outside.
    Huber,
}

/// What the learner is paid for.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Objective {
    /// Visible steps: Algorithm 1's reward scaled and clipped to
    /// `reward_clip`, which every visible step of the shipped scenarios
    /// reaches (its visible term is at least about 125 there, over 100
    /// after the default scale), so each is worth the same.
    #[default]
    Visible,
    /// Algorithm 1's reward itself, scaled but never clipped: being close
    /// and low pays (`3500/dist + 2000/z` per visible step), as in the paper.
    Paper,
}

/// The observation contract the network reads (`runtime::Contract`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ObsContract {
    /// The paper world's 41 features.
    #[default]
    V1,
    /// v1, the vehicle's own motion, the road-map belief and the
    /// obstacles' nearest wall points: 60 features.
    V2,
}

impl ObsContract {
    /// The runtime's contract.
    pub fn contract(self) -> runtime::Contract {
        match self {
            ObsContract::V1 => runtime::Contract::V1,
            ObsContract::V2 => runtime::Contract::V2,
        }
    }
}

/// A group of contract v2's features that a run may leave out
/// (`drop_features`), to measure what it pays.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FeatureGroup {
    /// The vehicle's own motion: `own_*` and `lag_*`.
    Motion,
    /// The road-map belief: `belief_*`.
    Belief,
    /// The obstacles' nearest wall points: `obs*_wall_*`.
    Walls,
}

impl FeatureGroup {
    /// Its features' indices in the observation.
    pub fn features(self) -> std::ops::Range<usize> {
        use runtime::observation::{BELIEF_BASE, MOTION_BASE, V2_LEN, WALL_POINT_BASE};
        match self {
            FeatureGroup::Motion => MOTION_BASE..BELIEF_BASE,
            FeatureGroup::Belief => BELIEF_BASE..WALL_POINT_BASE,
            FeatureGroup::Walls => WALL_POINT_BASE..V2_LEN,
        }
    }
}

/// Every setting of a training run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Preset the run started from (`default` or `paper`): `--preset`, or
    /// `preset` in a `--config` file, which then starts from it.
    pub preset: String,
    /// Scenario name or TOML path the agent trains on.
    pub scenario: String,
    /// Master seed: weights, exploration, replay sampling and training episodes derive from it.
    pub seed: u64,
    /// Environment steps to train for (all environments together).
    pub total_steps: u64,
    /// Environments stepped together, with one batched forward pass for their actions.
    pub n_envs: usize,
    /// Hidden-layer widths of the MLP.
    pub hidden: Vec<usize>,
    /// Discount factor gamma (the paper: 0.1).
    pub gamma: f64,
    /// Adam learning rate at the start (the paper: 0.01).
    pub lr: f64,
    /// Floor the learning rate decays to and then keeps ("lifelong": learning never stops).
    pub lr_floor: f64,
    /// Environment steps over which the learning rate decays linearly from `lr` to `lr_floor`.
    pub lr_decay_steps: u64,
    /// Adam beta1.
    pub adam_beta1: f64,
    /// Adam beta2.
    pub adam_beta2: f64,
    /// Adam epsilon.
    pub adam_eps: f64,
    /// Minibatch size of one gradient step.
    pub batch_size: usize,
    /// Replay buffer capacity, transitions.
    pub buffer_size: usize,
    /// Environment steps collected before the first gradient step.
    pub learning_starts: u64,
    /// Environment steps per gradient step.
    pub train_every: u64,
    /// Hard target update: copy the online network every this many gradient steps (ignored when `polyak` > 0).
    pub target_update_every: u64,
    /// Polyak target update coefficient per gradient step (0 selects the hard copy).
    pub polyak: f64,
    /// TD loss: `squared` (the paper) or `huber`.
    pub loss: Loss,
    /// Global gradient-norm clip (0 turns it off).
    pub max_grad_norm: f64,
    /// Learning-side reward scale: the learner sees `reward * reward_scale`; metrics always report the world's reward.
    pub reward_scale: f64,
    /// Learning-side clip of the scaled reward to `[-reward_clip, reward_clip]` (0 turns it off), as DQN clips Atari rewards.
    pub reward_clip: f64,
    /// What the learner is paid for: `visible` (visible steps, through the
    /// clip) or `paper` (Algorithm 1's reward unclipped, so `reward_clip`
    /// must be 0). It also picks what the snapshot selection ranks by.
    /// Missing from a config written before it existed: `visible`, as those
    /// runs trained.
    #[serde(default)]
    pub objective: Objective,
    /// The observation contract the network reads: `v1` or `v2`
    /// (docs/observation.md). Missing from a config written before it
    /// existed: `v1`, as those runs trained.
    #[serde(default)]
    pub observation: ObsContract,
    /// Contract v2's feature groups the network never sees (`motion`,
    /// `belief`, `walls`): zeros in training, so the exported network
    /// gives them no weight and ignores them in flight. An ablation's
    /// switch; empty by default.
    #[serde(default)]
    pub drop_features: Vec<FeatureGroup>,
    /// The flying world (`[domain]`, `crate::domain`): each training
    /// episode's dynamics drawn from ranges, or the hop; `None` flies the
    /// scenario's own dynamics in every episode.
    #[serde(default)]
    pub domain: Option<crate::domain::Domain>,
    /// What senses the target in training, validation and calibration
    /// (`[camera]`, docs/camera.md): `None`, the scenario's `[sensor]` (the
    /// target's true offset, with its noise and misses); set, the camera's
    /// frames through a detector blob, as `eval --sensor camera` flies.
    /// Missing from a config written before it existed, and left out of
    /// one written without it: the truth, as those runs trained.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<CameraSensing>,
    /// Double DQN (TF-DDQN): the online network picks the next action, the target network values it.
    pub double: bool,
    /// Dueling head `Q = V + A - mean(A)` (folded into one dense layer at export).
    pub dueling: bool,
    /// n-step returns (1 is plain one-step TD).
    pub n_step: usize,
    /// Prioritized replay (proportional, sum tree).
    pub prioritized: bool,
    /// Prioritized replay exponent alpha.
    pub per_alpha: f64,
    /// Prioritized replay importance-sampling exponent at the start; it grows linearly to 1 by the end.
    pub per_beta0: f64,
    /// Exploration, per episode k: random action with probability `(1 - p_sat) e^(-alpha k) + p_sat`.
    pub explore_alpha: f64,
    /// Exploration probability of the first episode (the paper: 1; lower for fine-tuning).
    pub explore_start: f64,
    /// Exploration floor `p_sat`.
    pub explore_p_sat: f64,
    /// Search-Space: once `t_nv >= search_t_nv`, a random action with probability `search_p` (0 turns it off).
    pub search_p: f64,
    /// Search-Space threshold `t_nv^thr`, ticks.
    pub search_t_nv: u32,
    /// Apply the runtime's action shield while training (the flown agent applies it).
    pub shield: bool,
    /// Let the runtime's lost-target sweep fly in training episodes,
    /// validation and calibration once the target has been lost for
    /// `runtime::sweep::SWEEP_AFTER_TICKS`. The exported blob flies with it
    /// either way; off measured as well or better (docs/experiments.md, "The
    /// sweep, and why").
    #[serde(default)]
    pub sweep: bool,
    /// Of each round's `n_envs` environments, how many the clairvoyant
    /// oracle (`world::policy::Oracle`) flies instead of the network: its
    /// transitions go into the replay like any other (learning from a
    /// privileged teacher's demonstrations; the network still sees only the
    /// runtime's observation). Their `metrics.csv` rows are the oracle's
    /// flights. 0: none.
    #[serde(default)]
    pub demo_envs: usize,
    /// Run folders (or checkpoints) of trained networks, up to
    /// [`MAX_TEACHERS`]: when given, the run distils them instead of
    /// learning from rewards. Each gradient step regresses the network's
    /// Q-values, every move, on the mean of the teachers' best validated
    /// snapshots, on states of the network's own flights (docs/training.md,
    /// "Distilling an ensemble"). Recorded as given; `--resume` loads them
    /// again from the same paths.
    #[serde(default)]
    pub teachers: Vec<String>,
    /// With teachers, the weight of their loss in each gradient step, the
    /// rest going to the TD loss (1: distillation alone).
    #[serde(default = "default_distill_weight")]
    pub distill_weight: f64,
    /// Checkpoint every this many environment steps (rounded up to whole rounds of episodes).
    pub checkpoint_every: u64,
    /// Save the replay buffer in checkpoints, so that `--resume` ends where
    /// an uninterrupted run would (about 34 MB per checkpoint at the default
    /// 100 000 transitions; three checkpoints are kept).
    pub save_replay: bool,
    /// Evaluation episodes run at the end of training through the exported blob.
    pub eval_episodes: u64,
    /// Observations collected from greedy evaluation rollouts to calibrate the int8 export.
    pub calibration_states: usize,
    /// Environment steps at the end of `total_steps` trained
    /// quantisation-aware: the forward pass is the int8 network export will
    /// write (weights on its grid, activations on fixed ranges), with
    /// straight-through gradients. 0: none; more than `total_steps`: from
    /// the first round that has a replay buffer. Missing from a config
    /// written before it existed: 0, as those runs trained.
    #[serde(default)]
    pub qat_steps: u64,
    /// During quantisation-aware training, validate the online network
    /// every this many environment steps (and at the end) and export the
    /// best snapshot rather than the last. 0: export the last.
    #[serde(default)]
    pub select_every: u64,
    /// Greedy episodes per validation (the same ones each time).
    #[serde(default = "default_select_episodes")]
    pub select_episodes: u64,
}

/// A run's camera sensor (`Config::camera`): `perception::CameraSensor`
/// on the detector blob at `detector`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSensing {
    /// The detector blob (`.tfdet`), as given (relative to where the run
    /// starts, or absolute).
    pub detector: String,
    /// Look-alike cars on the roads (at most `world::camera::MAX_TRAFFIC`);
    /// `None`: the scenario's `[camera] traffic`.
    #[serde(default)]
    pub traffic: Option<u32>,
}

impl CameraSensing {
    /// A world sensor on the detector: the blob is read and checked once a
    /// process (`Config::validate` does it first, so a bad file is an error
    /// before training starts) and then kept, since every camera sensor
    /// borrows its weights for the process's lifetime.
    pub fn sensor(&self) -> anyhow::Result<Box<dyn world::TargetSensor>> {
        use std::collections::HashMap;
        use std::sync::{Mutex, OnceLock};
        static BLOBS: OnceLock<Mutex<HashMap<String, &'static [u8]>>> = OnceLock::new();
        let mut blobs = BLOBS
            .get_or_init(Mutex::default)
            .lock()
            .map_err(|_| anyhow::anyhow!("the detector cache was poisoned by a panic"))?;
        let bytes = match blobs.get(&self.detector) {
            Some(&b) => b,
            None => {
                let path = std::path::Path::new(&self.detector);
                let b =
                    base::input_file::read(path, runtime::host::policy_blob::MAX_BLOB_FILE_BYTES)
                        .map_err(|e| anyhow::anyhow!("config camera.detector: {e}"))?;
                let b: &'static [u8] = Box::leak(b.into_boxed_slice());
                blobs.insert(self.detector.clone(), b);
                b
            }
        };
        let detector = runtime::detector::Detector::load(bytes)
            .map_err(|e| anyhow::anyhow!("config camera.detector {}: {e}", self.detector))?;
        Ok(Box::new(perception::CameraSensor::new(
            detector,
            self.traffic,
        )))
    }
}

fn default_distill_weight() -> f64 {
    1.0
}

fn default_select_episodes() -> u64 {
    50
}

impl Config {
    /// The measured defaults.
    pub fn default_preset() -> Config {
        Config {
            preset: "default".into(),
            scenario: "paper-n3".into(),
            seed: 0,
            total_steps: 1_200_000,
            n_envs: 8,
            hidden: vec![64, 64],
            gamma: 0.95,
            lr: 5e-4,
            lr_floor: 1e-4,
            lr_decay_steps: 1_200_000,
            adam_beta1: 0.9,
            adam_beta2: 0.999,
            adam_eps: 1e-8,
            batch_size: 64,
            buffer_size: 100_000,
            learning_starts: 5_000,
            train_every: 4,
            target_update_every: 500,
            polyak: 0.0,
            loss: Loss::Huber,
            max_grad_norm: 10.0,
            reward_scale: 1e-3,
            reward_clip: 0.1,
            objective: Objective::Visible,
            observation: ObsContract::V1,
            drop_features: Vec::new(),
            domain: None,
            camera: None,
            double: true,
            dueling: true,
            n_step: 3,
            prioritized: false,
            per_alpha: 0.6,
            per_beta0: 0.4,
            explore_alpha: 0.005,
            explore_start: 1.0,
            explore_p_sat: 0.02,
            search_p: 0.0,
            search_t_nv: 5,
            shield: true,
            sweep: false,
            demo_envs: 0,
            teachers: Vec::new(),
            distill_weight: 1.0,
            checkpoint_every: 50_000,
            save_replay: true,
            eval_episodes: 100,
            calibration_states: 2_000,
            qat_steps: 100_000,
            select_every: 20_000,
            select_episodes: 50,
        }
    }

    /// The fields a config may leave unset (`None` writes nothing): a file
    /// or `--set` may still name them.
    pub const OPTIONAL_FIELDS: &'static [&'static str] = &["domain"];

    /// The paper's settings as closely as its text allows: gamma 0.1, lr 0.01,
    /// squared loss, plain DQN, its exploration with Search-Space, and the
    /// middle of Table I's ranges (alpha 0.1, p_sat 0.1, p_SS 0.9, t_nv^thr 5).
    /// The paper gives no batch, buffer or target period: ours are kept.
    pub fn paper_preset() -> Config {
        Config {
            preset: "paper".into(),
            gamma: 0.1,
            lr: 0.01,
            lr_floor: 0.001,
            reward_clip: 0.0,
            objective: Objective::Paper,
            loss: Loss::Squared,
            double: false,
            dueling: false,
            n_step: 1,
            prioritized: false,
            explore_alpha: 0.1,
            explore_p_sat: 0.1,
            search_p: 0.9,
            search_t_nv: 5,
            ..Config::default_preset()
        }
    }

    /// The preset called `name`.
    pub fn preset(name: &str) -> anyhow::Result<Config> {
        match name {
            "default" => Ok(Config::default_preset()),
            "paper" => Ok(Config::paper_preset()),
            other => anyhow::bail!("unknown preset `{other}`: give `default` or `paper`"),
        }
    }

    /// Checks every value; the error names the field and why.
    pub fn validate(&self) -> anyhow::Result<()> {
        use anyhow::ensure;
        let unit = |x: f64| (0.0..=1.0).contains(&x);
        if let Some(d) = &self.domain {
            d.validate()?;
        }
        if let Some(c) = &self.camera {
            ensure!(
                c.traffic.is_none_or(|n| n <= world::camera::MAX_TRAFFIC),
                "config camera.traffic = {:?}: at most {} look-alike cars",
                c.traffic,
                world::camera::MAX_TRAFFIC
            );
            c.sensor()?;
        }
        ensure!(
            self.drop_features.is_empty() || self.observation == ObsContract::V2,
            "config drop_features = {:?} names contract v2's features: set observation = \"v2\"",
            self.drop_features
        );
        ensure!(
            (1..=MAX_TOTAL_STEPS).contains(&self.total_steps),
            "config total_steps must be in 1..={MAX_TOTAL_STEPS}, not {}",
            self.total_steps
        );
        ensure!(
            (1..=MAX_EPISODES).contains(&self.eval_episodes),
            "config eval_episodes must be in 1..={MAX_EPISODES}, not {}",
            self.eval_episodes
        );
        ensure!(
            self.select_every == 0 || (1..=10_000).contains(&self.select_episodes),
            "config select_episodes must be in 1..=10000 when select_every is set, not {}",
            self.select_episodes
        );
        ensure!(
            (1..=256).contains(&self.n_envs),
            "config n_envs must be in 1..=256, not {}",
            self.n_envs
        );
        ensure!(
            !self.hidden.is_empty(),
            "config hidden must list at least one layer width"
        );
        ensure!(
            self.hidden.len() < runtime::MAX_LAYERS,
            "config hidden has {} layers: the runtime takes at most {} dense layers in all",
            self.hidden.len(),
            runtime::MAX_LAYERS
        );
        for &w in &self.hidden {
            ensure!(
                (1..=runtime::MAX_WIDTH).contains(&w),
                "config hidden width {w} is outside 1..={} (runtime MAX_WIDTH)",
                runtime::MAX_WIDTH
            );
        }
        ensure!(
            self.gamma.is_finite() && (0.0..1.0).contains(&self.gamma),
            "config gamma must be in [0, 1), not {}",
            self.gamma
        );
        ensure!(
            self.lr.is_finite() && self.lr > 0.0,
            "config lr must be positive, not {}",
            self.lr
        );
        ensure!(
            self.lr_floor.is_finite() && self.lr_floor > 0.0 && self.lr_floor <= self.lr,
            "config lr_floor must be positive and at most lr, not {}",
            self.lr_floor
        );
        ensure!(
            unit(self.adam_beta1) && self.adam_beta1 < 1.0,
            "config adam_beta1 must be in [0, 1)"
        );
        ensure!(
            unit(self.adam_beta2) && self.adam_beta2 < 1.0,
            "config adam_beta2 must be in [0, 1)"
        );
        ensure!(
            self.adam_eps.is_finite() && self.adam_eps > 0.0,
            "config adam_eps must be positive"
        );
        ensure!(
            self.batch_size >= 1 && self.batch_size <= 4096,
            "config batch_size must be in 1..=4096, not {}",
            self.batch_size
        );
        ensure!(
            self.buffer_size >= self.batch_size && self.buffer_size <= 10_000_000,
            "config buffer_size must be at least batch_size and at most 10,000,000, not {}",
            self.buffer_size
        );
        ensure!(
            self.train_every >= 1,
            "config train_every must be at least 1"
        );
        ensure!(
            self.target_update_every >= 1,
            "config target_update_every must be at least 1"
        );
        ensure!(
            unit(self.polyak),
            "config polyak must be in [0, 1], not {}",
            self.polyak
        );
        ensure!(
            self.max_grad_norm.is_finite() && self.max_grad_norm >= 0.0,
            "config max_grad_norm must be >= 0"
        );
        ensure!(
            self.reward_scale.is_finite() && self.reward_scale > 0.0,
            "config reward_scale must be positive, not {}",
            self.reward_scale
        );
        ensure!(
            self.reward_clip.is_finite() && self.reward_clip >= 0.0,
            "config reward_clip must be >= 0, not {}",
            self.reward_clip
        );
        ensure!(
            self.objective != Objective::Paper || self.reward_clip == 0.0,
            "config objective = \"paper\" learns Algorithm 1's reward unclipped: set reward_clip = 0, not {}",
            self.reward_clip
        );
        ensure!(
            (1..=32).contains(&self.n_step),
            "config n_step must be in 1..=32, not {}",
            self.n_step
        );
        ensure!(unit(self.per_alpha), "config per_alpha must be in [0, 1]");
        ensure!(unit(self.per_beta0), "config per_beta0 must be in [0, 1]");
        ensure!(
            self.explore_alpha.is_finite() && self.explore_alpha >= 0.0,
            "config explore_alpha must be >= 0"
        );
        ensure!(
            unit(self.explore_start),
            "config explore_start must be in [0, 1], not {}",
            self.explore_start
        );
        ensure!(
            unit(self.explore_p_sat),
            "config explore_p_sat must be in [0, 1], not {}",
            self.explore_p_sat
        );
        ensure!(
            unit(self.search_p),
            "config search_p must be in [0, 1], not {}",
            self.search_p
        );
        ensure!(
            self.teachers.len() <= MAX_TEACHERS,
            "config teachers lists {} networks, at most {MAX_TEACHERS}",
            self.teachers.len()
        );
        ensure!(
            unit(self.distill_weight),
            "config distill_weight must be in [0, 1], not {}",
            self.distill_weight
        );
        ensure!(
            self.demo_envs <= self.n_envs,
            "config demo_envs must be at most n_envs ({}), not {}",
            self.n_envs,
            self.demo_envs
        );
        ensure!(
            self.checkpoint_every >= 1,
            "config checkpoint_every must be at least 1"
        );
        ensure!(
            (1..=MAX_CALIBRATION_STATES).contains(&self.calibration_states),
            "config calibration_states must be in 1..={MAX_CALIBRATION_STATES}, not {}",
            self.calibration_states
        );
        Ok(())
    }

    /// Network widths `[obs, hidden..., actions]`.
    pub fn shape(&self, n_actions: usize) -> Vec<usize> {
        let mut s = vec![self.observation.contract().len()];
        s.extend_from_slice(&self.hidden);
        s.push(n_actions);
        s
    }

    /// The learning rate after `env_steps`: linear from `lr` to `lr_floor`, then flat.
    pub fn lr_at(&self, env_steps: u64) -> f64 {
        let f = (env_steps as f64 / self.lr_decay_steps.max(1) as f64).min(1.0);
        self.lr + (self.lr_floor - self.lr) * f
    }

    /// The paper's exploration probability for episode `k`: `(start - p_sat) e^(-alpha k) + p_sat`, `start` = 1 in the paper.
    pub fn epsilon(&self, k: u64) -> f64 {
        let start = self.explore_start.max(self.explore_p_sat);
        (start - self.explore_p_sat) * (-self.explore_alpha * k as f64).exp() + self.explore_p_sat
    }

    /// Prioritized replay's importance exponent after `env_steps`.
    pub fn per_beta(&self, env_steps: u64) -> f64 {
        let f = (env_steps as f64 / self.total_steps.max(1) as f64).min(1.0);
        self.per_beta0 + (1.0 - self.per_beta0) * f
    }

    /// The reward the learner sees for the world's reward `r` (for
    /// `objective = "paper"` the clip is 0, so off).
    pub fn learning_reward(&self, r: f64) -> f32 {
        let x = r * self.reward_scale;
        (if self.reward_clip > 0.0 {
            x.clamp(-self.reward_clip, self.reward_clip)
        } else {
            x
        }) as f32
    }

    /// The conventional run name `scenario__algo__seed`.
    pub fn run_name(&self) -> String {
        let scenario = std::path::Path::new(&self.scenario)
            .file_stem()
            .map_or_else(
                || self.scenario.clone(),
                |s| s.to_string_lossy().into_owned(),
            );
        if !self.teachers.is_empty() {
            let duel = if self.dueling { "-duel" } else { "" };
            return format!(
                "{scenario}__distil{}{duel}__{}",
                self.teachers.len(),
                self.seed
            );
        }
        let mut algo = String::from(if self.double { "ddqn" } else { "dqn" });
        if self.dueling {
            algo += "-duel";
        }
        if self.n_step > 1 {
            algo += &format!("-n{}", self.n_step);
        }
        if self.prioritized {
            algo += "-per";
        }
        format!("{scenario}__{algo}__{}", self.seed)
    }

    /// The config as TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a config always serialises")
    }

    /// A config from TOML, validated.
    pub fn from_toml(text: &str) -> anyhow::Result<Config> {
        let c: Config = toml::from_str(text).context("bad config")?;
        c.validate()?;
        Ok(c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_validate_and_round_trip() {
        for name in ["default", "paper"] {
            let c = Config::preset(name).unwrap();
            c.validate().unwrap();
            assert_eq!(Config::from_toml(&c.to_toml()).unwrap(), c);
        }
        assert!(Config::preset("atari")
            .unwrap_err()
            .to_string()
            .contains("unknown preset `atari`"));
    }

    #[test]
    fn bad_values_name_the_field() {
        let mut c = Config::default_preset();
        c.gamma = 1.5;
        assert!(c.validate().unwrap_err().to_string().contains("gamma"));
        let mut c = Config::default_preset();
        c.hidden = vec![64, 200];
        assert!(c
            .validate()
            .unwrap_err()
            .to_string()
            .contains("hidden width 200"));
        let mut c = Config::default_preset();
        c.n_step = 0;
        assert!(c.validate().unwrap_err().to_string().contains("n_step"));
        // The paper's objective is its reward as it is: a clip would hide it.
        let mut c = Config::default_preset();
        c.objective = Objective::Paper;
        let e = c.validate().unwrap_err().to_string();
        assert!(
            e.contains("objective") && e.contains("reward_clip = 0"),
            "{e}"
        );
        c.reward_clip = 0.0;
        c.validate().unwrap();
        Config::paper_preset().validate().unwrap();
        let mut c = Config::default_preset();
        c.teachers = vec!["runs/a".into(); MAX_TEACHERS + 1];
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("teachers lists 9 networks, at most 8"), "{e}");
        let mut c = Config::default_preset();
        c.distill_weight = 1.5;
        assert!(c
            .validate()
            .unwrap_err()
            .to_string()
            .contains("distill_weight"));
    }

    /// A distillation's default run folder says so, with its teacher count.
    #[test]
    fn run_names_tell_distillation_from_dqn() {
        let mut c = Config::default_preset();
        assert_eq!(c.run_name(), "paper-n3__ddqn-duel-n3__0");
        c.teachers = vec!["runs/a".into(), "runs/b".into()];
        assert_eq!(c.run_name(), "paper-n3__distil2-duel__0");
    }

    #[test]
    fn schedules() {
        let c = Config::paper_preset();
        assert!((c.epsilon(0) - 1.0).abs() < 1e-12);
        assert!((c.epsilon(1_000_000) - c.explore_p_sat).abs() < 1e-12);
        let d = Config::default_preset();
        assert_eq!(d.lr_at(0), d.lr);
        assert!((d.lr_at(d.lr_decay_steps * 10) - d.lr_floor).abs() < 1e-15);
    }
}
