//! The DQN learner and its acting loop.
//!
//! The learner regresses on Double DQN's n-step TD targets or, when the
//! config names teachers, on their mean Q-values (a distillation; the
//! acting loop is the same either way).
//!
//! Episodes run in *rounds*: `n_envs` worlds reset together on consecutive
//! training seeds and step in lockstep, one batched forward pass choosing all
//! their moves, until each has finished. Checkpoints are taken between
//! rounds, where no episode is half done, which is what makes a resumed run
//! end with exactly the weights of one that never stopped.

use runtime::{ActionMask, ActionSet, OBS_LEN};
use world::eval::training_episode_seed;
use world::policy::ShieldCounters;
use world::rng::Rng;
use world::Scenario;

use crate::config::{Config, Loss, Objective};
use crate::envs::{masked_argmax, random_in, Env};
use crate::metrics::EpisodeRow;
use crate::net::{clip_grads, Adam, Cache, QNet};
use crate::replay_buffer::{Batch, NStep, Replay, Transition};

/// Replay states quantisation-aware training fixes its activation ranges on.
pub const QAT_CALIBRATION: usize = 20_000;

/// Why training stopped early.
#[derive(Debug, Clone, PartialEq)]
pub enum TrainError {
    /// The TD loss or an updated weight was NaN or infinite; the update was not applied.
    NonFinite {
        /// Gradient step at which it happened.
        train_step: u64,
        /// The loss value.
        loss: f64,
    },
}

impl std::fmt::Display for TrainError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TrainError::NonFinite { train_step, loss } => write!(
                f,
                "non-finite loss ({loss}) at gradient step {train_step}: training diverged (lower lr, or use loss = huber and max_grad_norm); \
                 the last good weights are checkpointed"
            ),
        }
    }
}

impl std::error::Error for TrainError {}

/// Everything a training run holds.
#[derive(Clone, Debug)]
pub struct Trainer {
    /// The resolved config.
    pub cfg: Config,
    /// The scenario trained on.
    pub scenario: Scenario,
    /// Actions the network scores.
    pub set: ActionSet,
    /// The online Q-network.
    pub online: QNet,
    /// The target network.
    pub target: QNet,
    /// Its optimiser.
    pub adam: Adam,
    /// Replay.
    pub replay: Replay,
    /// Exploration draws.
    pub explore_rng: Rng,
    /// Minibatch draws.
    pub sample_rng: Rng,
    /// Environment steps so far.
    pub env_steps: u64,
    /// Gradient steps so far.
    pub train_steps: u64,
    /// Training episodes finished (always a whole number of rounds between rounds).
    pub episodes: u64,
    /// The best network validated so far (see [`Trainer::validate`]).
    pub best: Option<Best>,
    /// The validation of the last round, if it validated, and whether it
    /// became the best.
    pub validated: Option<(Validation, bool)>,
    /// Networks whose mean Q-values the online network learns instead of
    /// TD targets (`Config::teachers`, loaded by [`crate::run`]); empty for DQN.
    pub teachers: Vec<QNet>,
    envs: Vec<Env>,
    nsteps: Vec<NStep>,
}

/// A validated snapshot of the online network.
#[derive(Clone, Debug, PartialEq)]
pub struct Best {
    /// Its parameters (in the order of [`QNet::params`]).
    pub params: Vec<Vec<f32>>,
    /// Environment steps when it was taken.
    pub env_steps: u64,
    /// Its validation score.
    pub score: Validation,
}

/// A network's score on the validation episodes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Validation {
    /// Episodes with a collision.
    pub collision_episodes: u64,
    /// Mean visible steps per episode.
    pub visible_steps: f64,
    /// Mean world's reward (Algorithm 1) per episode.
    pub reward: f64,
}

impl Validation {
    /// Whether `self` beats `other` on `objective`: fewer collision
    /// episodes, then more visible steps or more reward.
    pub fn beats(&self, other: &Validation, objective: Objective) -> bool {
        match self.collision_episodes.cmp(&other.collision_episodes) {
            std::cmp::Ordering::Less => true,
            std::cmp::Ordering::Equal => match objective {
                Objective::Visible => self.visible_steps > other.visible_steps,
                Objective::Paper => self.reward > other.reward,
            },
            std::cmp::Ordering::Greater => false,
        }
    }
}

/// Master seed of the validation episodes: the evaluation stream, like
/// `tfdqn eval`'s, but a master seed of its own, so never the episodes
/// that are reported (seeds 0, 1, ...).
pub const VALIDATION_SEED: u64 = 0x7A11_DA7E_0000;

/// Seed streams derived from the master seed.
mod stream {
    pub const WEIGHTS: u64 = 0x11;
    pub const EXPLORE: u64 = 0x22;
    pub const SAMPLE: u64 = 0x33;
}

impl Trainer {
    /// A fresh run: seeded weights, empty replay.
    pub fn new(cfg: Config, scenario: Scenario) -> anyhow::Result<Trainer> {
        cfg.validate()?;
        let set = scenario.uav.action_set();
        let online = QNet::new(
            &cfg.shape(set.len()),
            cfg.dueling,
            world::rng::derive_seed(cfg.seed, stream::WEIGHTS),
        );
        let target = online.clone();
        let adam = Adam::new(&online);
        let envs = (0..cfg.n_envs)
            .map(|j| {
                let env = Env::for_run(&scenario, &cfg);
                if j < cfg.demo_envs {
                    env.with_oracle()
                } else {
                    env
                }
            })
            .collect();
        Ok(Trainer {
            replay: Replay::new(cfg.buffer_size, cfg.prioritized),
            explore_rng: Rng::new(world::rng::derive_seed(cfg.seed, stream::EXPLORE)),
            sample_rng: Rng::new(world::rng::derive_seed(cfg.seed, stream::SAMPLE)),
            nsteps: vec![NStep::new(); cfg.n_envs],
            env_steps: 0,
            train_steps: 0,
            episodes: 0,
            best: None,
            validated: None,
            teachers: Vec::new(),
            online,
            target,
            adam,
            envs,
            set,
            cfg,
            scenario,
        })
    }

    /// Learn from `teachers` (networks of this run's shape in and out)
    /// instead of TD targets.
    pub fn set_teachers(&mut self, teachers: Vec<QNet>) -> anyhow::Result<()> {
        for (k, t) in teachers.iter().enumerate() {
            anyhow::ensure!(
                t.shape.first() == self.online.shape.first() && t.n_actions() == self.set.len(),
                "teacher {k} has widths {:?} but this run needs {} inputs and {} moves",
                t.shape,
                self.obs_len(),
                self.set.len()
            );
        }
        self.teachers = teachers;
        Ok(())
    }

    /// Features the network reads: its contract's (the first of each
    /// stored [`OBS_LEN`]-wide observation).
    pub fn obs_len(&self) -> usize {
        self.cfg.observation.contract().len()
    }

    /// Whether the step budget is spent.
    pub fn finished(&self) -> bool {
        self.env_steps >= self.cfg.total_steps
    }

    /// Start from another network's weights (fine-tuning); the target
    /// network follows. A quantisation-aware network gives the weights it
    /// flew with ([`QNet::snapped`]), in float: this run's own `qat_steps`
    /// decide when it quantises again.
    pub fn init_from(&mut self, net: &QNet) -> anyhow::Result<()> {
        anyhow::ensure!(
            net.shape == self.online.shape && net.dueling == self.online.dueling,
            "--init network has widths {:?}{} but this run's config asks for {:?}{}",
            net.shape,
            if net.dueling { " (dueling)" } else { "" },
            self.online.shape,
            if self.online.dueling {
                " (dueling)"
            } else {
                ""
            }
        );
        self.online.copy_from(&net.snapped());
        self.target.copy_from(&self.online);
        Ok(())
    }

    /// Whether quantisation-aware training should begin now: the last
    /// `qat_steps` of the run, once there is a replay buffer to calibrate on.
    fn qat_due(&self) -> bool {
        self.cfg.qat_steps > 0
            && self.online.fake_quant.is_none()
            && self.env_steps >= self.cfg.total_steps.saturating_sub(self.cfg.qat_steps)
            && self.replay.len > 0
    }

    /// Fix the int8 activation ranges on up to [`QAT_CALIBRATION`] states
    /// spread over the replay buffer and train the quantised network from
    /// here on, the target network included (a float target for a
    /// quantised online network drifts apart from it: measured, it diverged).
    fn start_qat(&mut self) {
        let len = self.replay.len;
        let stride = len.div_ceil(QAT_CALIBRATION).max(1);
        let w = self.obs_len();
        let x: Vec<f32> = (0..len)
            .step_by(stride)
            .flat_map(|i| {
                self.replay.obs[i * OBS_LEN..i * OBS_LEN + w]
                    .iter()
                    .copied()
            })
            .collect();
        let k = x.len() / w;
        self.online.start_qat(&x, k);
        self.target.copy_from(&self.online);
        tracing::info!(
            env_steps = self.env_steps,
            states = k,
            "quantisation-aware training starts"
        );
    }

    /// The online network's score on `select_episodes` greedy, shielded
    /// episodes, the same ones every time ([`VALIDATION_SEED`]), so that
    /// two snapshots are compared on the same target paths and layouts.
    /// Touches no training state (environments, RNGs, replay).
    pub fn validate(&self) -> Validation {
        let n = self.cfg.select_episodes as usize;
        let n_actions = self.set.len();
        let mut envs: Vec<Env> = (0..n)
            .map(|_| Env::for_run(&self.scenario, &self.cfg))
            .collect();
        for (k, env) in envs.iter_mut().enumerate() {
            env.reset(
                world::eval::eval_episode_seed(VALIDATION_SEED, k as u64),
                true,
            );
        }
        let mut active: Vec<usize> = (0..n).collect();
        let w = self.obs_len();
        let mut x = Vec::with_capacity(n * w);
        while !active.is_empty() {
            x.clear();
            for &j in &active {
                x.extend_from_slice(&envs[j].obs[..w]);
            }
            let q = self.online.q_values(&x, active.len());
            for (row, &j) in active.iter().enumerate() {
                let env = &mut envs[j];
                let mask = env.mask;
                let a =
                    env.flown(|| masked_argmax(&q[row * n_actions..(row + 1) * n_actions], mask));
                env.step(a, true)
                    .expect("masked choices are moves of the set");
            }
            active.retain(|&j| !envs[j].world.done());
        }
        let metrics: Vec<_> = envs
            .iter()
            .map(|e| e.world.tally().metrics(ShieldCounters::default()))
            .collect();
        Validation {
            collision_episodes: metrics.iter().filter(|m| m.collision_steps > 0).count() as u64,
            visible_steps: metrics.iter().map(|m| m.visible_steps as f64).sum::<f64>()
                / n.max(1) as f64,
            reward: metrics.iter().map(|m| m.reward).sum::<f64>() / n.max(1) as f64,
        }
    }

    /// One round: `n_envs` episodes in lockstep, learning as they go. Returns their rows.
    pub fn run_round(&mut self) -> Result<Vec<EpisodeRow>, TrainError> {
        let n = self.cfg.n_envs;
        let n_actions = self.set.len();
        let shield = self.cfg.shield;
        let base = self.episodes;
        if self.qat_due() {
            self.start_qat();
        }
        let round_start = self.env_steps;
        self.validated = None;
        let eps: Vec<f64> = (0..n as u64).map(|i| self.cfg.epsilon(base + i)).collect();
        for (i, env) in self.envs.iter_mut().enumerate() {
            env.reset(
                training_episode_seed(self.cfg.seed, base + i as u64),
                shield,
            );
        }
        let mut active: Vec<usize> = (0..n).collect();
        let w = self.obs_len();
        let mut x = Vec::with_capacity(n * w);
        let mut out = Vec::new();
        let (mut loss_sum, mut loss_n) = (0.0f64, 0u64);
        let gamma = self.cfg.gamma as f32;
        let t_max = self.scenario.t_max;
        while !active.is_empty() {
            x.clear();
            for &j in &active {
                x.extend_from_slice(&self.envs[j].obs[..w]);
            }
            let q = self.online.q_values(&x, active.len());
            let before = self.env_steps;
            let mut still = Vec::with_capacity(active.len());
            for (row, &j) in active.iter().enumerate() {
                let env = &mut self.envs[j];
                let u = self.explore_rng.next_f64();
                let p_random =
                    if self.cfg.search_p > 0.0 && env.world.t_nv() >= self.cfg.search_t_nv {
                        self.cfg.search_p
                    } else {
                        eps[j]
                    };
                let a = if u < p_random {
                    random_in(env.mask, n_actions, self.explore_rng.next_u64())
                } else {
                    masked_argmax(&q[row * n_actions..(row + 1) * n_actions], env.mask)
                };
                // Exploration draws the same numbers either way, so turning
                // the sweep off changes nothing else.
                let a = env.flown(|| a);
                let prev = env.obs;
                let o = env
                    .step(a, shield)
                    .expect("masked choices are moves of the set");
                let terminal = o.done && env.world.tick() < t_max;
                self.nsteps[j].push(
                    self.cfg.n_step,
                    gamma,
                    (prev, a as u8, self.cfg.learning_reward(o.reward)),
                    &env.obs,
                    env.mask.bits(),
                    terminal,
                    o.done,
                    &mut out,
                );
                for t in out.drain(..) {
                    self.replay.push(&t, self.cfg.per_alpha);
                }
                self.env_steps += 1;
                if !o.done {
                    still.push(j);
                }
            }
            active = still;
            if self.env_steps >= self.cfg.learning_starts && self.replay.len >= self.cfg.batch_size
            {
                let k = self.cfg.train_every;
                let todo =
                    self.env_steps / k - before.max(self.cfg.learning_starts.saturating_sub(1)) / k;
                for _ in 0..todo {
                    let l = self.train_step()?;
                    loss_sum += l;
                    loss_n += 1;
                }
            }
        }
        self.episodes += n as u64;
        let every = self.cfg.select_every;
        let due = every > 0 && (self.env_steps / every > round_start / every || self.finished());
        if due && self.online.fake_quant.is_some() {
            let score = self.validate();
            tracing::info!(
                env_steps = self.env_steps,
                visible = score.visible_steps,
                reward = score.reward,
                collisions = score.collision_episodes,
                "validated"
            );
            let objective = self.cfg.objective;
            let better = self
                .best
                .as_ref()
                .is_none_or(|b| score.beats(&b.score, objective));
            if better {
                self.best = Some(Best {
                    params: self.online.params.clone(),
                    env_steps: self.env_steps,
                    score,
                });
            }
            self.validated = Some((score, better));
        }
        let loss = (loss_n > 0).then(|| loss_sum / loss_n as f64);
        Ok(self
            .envs
            .iter()
            .enumerate()
            .map(|(i, env)| {
                let m = env.world.tally().metrics(ShieldCounters::default());
                EpisodeRow {
                    episode: base + i as u64,
                    steps: self.env_steps,
                    epsilon: eps[i],
                    avg_distance_m: m.avg_distance_m,
                    visible_steps: m.visible_steps,
                    reward: m.reward,
                    collisions: m.collision_steps,
                    loss,
                }
            })
            .collect())
    }

    /// One gradient step on a minibatch; returns the loss. A non-finite loss
    /// or update leaves the weights and moments as they were. With teachers
    /// the step regresses on their mean Q-values, else on Double DQN's
    /// n-step TD targets.
    pub fn train_step(&mut self) -> Result<f64, TrainError> {
        let b = self.cfg.batch_size;
        let batch = self
            .replay
            .sample(b, self.cfg.per_beta(self.env_steps), &mut self.sample_rng);
        let w = self.obs_len();
        let mut x = Vec::with_capacity(b * w);
        for &i in &batch.idx {
            x.extend_from_slice(&self.replay.obs[i * OBS_LEN..i * OBS_LEN + w]);
        }
        let cache = self.online.forward(&x, b);
        let w = self.cfg.distill_weight as f32;
        let (loss, dq, td) = if self.teachers.is_empty() || w <= 0.0 {
            self.td_loss(&batch, &cache)
        } else if w >= 1.0 {
            self.distill_loss(&batch, &x, &cache)
        } else {
            // Both, weighted: the teachers guide and the rewards may improve on them.
            let (l_td, dq_td, td) = self.td_loss(&batch, &cache);
            let (l_d, dq_d, _) = self.distill_loss(&batch, &x, &cache);
            let dq = dq_td
                .iter()
                .zip(&dq_d)
                .map(|(a, b)| (1.0 - w) * a + w * b)
                .collect();
            (f64::from(1.0 - w) * l_td + f64::from(w) * l_d, dq, td)
        };
        if !loss.is_finite() {
            return Err(TrainError::NonFinite {
                train_step: self.train_steps,
                loss,
            });
        }
        let mut grads = self.online.backward(&cache, &dq);
        clip_grads(&mut grads, self.cfg.max_grad_norm);
        let saved = (self.online.params.clone(), self.adam.clone());
        let lr = self.cfg.lr_at(self.env_steps);
        self.adam.step(
            &mut self.online,
            &grads,
            lr,
            self.cfg.adam_beta1,
            self.cfg.adam_beta2,
            self.cfg.adam_eps,
        );
        if !self.online.params.iter().flatten().all(|p| p.is_finite()) {
            self.online.params = saved.0;
            self.online.sync();
            self.adam = saved.1;
            return Err(TrainError::NonFinite {
                train_step: self.train_steps,
                loss: f64::INFINITY,
            });
        }
        self.replay
            .update_priorities(&batch.idx, &td, self.cfg.per_alpha);
        self.train_steps += 1;
        if self.cfg.polyak > 0.0 {
            self.target
                .polyak_from(&self.online, self.cfg.polyak as f32);
        } else if self
            .train_steps
            .is_multiple_of(self.cfg.target_update_every)
        {
            self.target.copy_from(&self.online);
        }
        Ok(loss)
    }

    /// Double DQN's loss on `batch` (the online network's forward pass in
    /// `cache`): the loss, `dL/dQ` and the TD errors (for priorities).
    fn td_loss(&self, batch: &Batch, cache: &Cache) -> (f64, Vec<f32>, Vec<f32>) {
        let b = batch.idx.len();
        let a_n = self.set.len();
        let w = self.obs_len();
        let mut nx = Vec::with_capacity(b * w);
        for &i in &batch.idx {
            nx.extend_from_slice(&self.replay.next_obs[i * OBS_LEN..i * OBS_LEN + w]);
        }
        let qt = self.target.q_values(&nx, b);
        let qn = if self.cfg.double {
            Some(self.online.q_values(&nx, b))
        } else {
            None
        };
        let all = ActionMask::of_set(self.set);
        let mut dq = vec![0.0f32; b * a_n];
        let mut td = vec![0.0f32; b];
        let mut loss = 0.0f64;
        for (k, &i) in batch.idx.iter().enumerate() {
            let mut mask =
                ActionMask::first(a_n).intersect(ActionMask::from_bits(self.replay.next_mask[i]));
            if mask.is_empty() {
                mask = all;
            }
            let row = k * a_n..(k + 1) * a_n;
            let pick = masked_argmax(
                qn.as_ref().map_or(&qt[row.clone()], |q| &q[row.clone()]),
                mask,
            );
            let y = self.replay.reward[i] + self.replay.discount[i] * qt[k * a_n + pick];
            let a = usize::from(self.replay.action[i]);
            let d = cache.q[k * a_n + a] - y;
            td[k] = d;
            let (l, g) = match self.cfg.loss {
                Loss::Squared => (0.5 * d * d, d),
                Loss::Huber if d.abs() <= 1.0 => (0.5 * d * d, d),
                Loss::Huber => (d.abs() - 0.5, d.signum()),
            };
            let w = batch.weight[k];
            loss += f64::from(w * l);
            dq[k * a_n + a] = w * g / b as f32;
        }
        loss /= b as f64;
        (loss, dq, td)
    }

    /// Distillation's loss on `batch` (observations `x`): the squared
    /// distance of the online network's Q-values, every move, from the mean
    /// of the teachers' on the same observations. The teachers are the
    /// networks their blobs were exported from (quantisation-aware ones
    /// with their rounding), so the student learns what the blobs fly.
    fn distill_loss(&self, batch: &Batch, x: &[f32], cache: &Cache) -> (f64, Vec<f32>, Vec<f32>) {
        let b = batch.idx.len();
        let a_n = self.set.len();
        let mut y = vec![0.0f32; b * a_n];
        let share = 1.0 / self.teachers.len() as f32;
        for teacher in &self.teachers {
            for (y, q) in y.iter_mut().zip(teacher.q_values(x, b)) {
                *y += share * q;
            }
        }
        let mut dq = vec![0.0f32; b * a_n];
        let mut td = vec![0.0f32; b];
        let mut loss = 0.0f64;
        for (k, (td, &w)) in td.iter_mut().zip(&batch.weight).enumerate() {
            for a in k * a_n..(k + 1) * a_n {
                let d = cache.q[a] - y[a];
                loss += f64::from(w * 0.5 * d * d);
                dq[a] = w * d / b as f32;
                *td = td.max(d.abs());
            }
        }
        (loss / b as f64, dq, td)
    }

    /// The exploration probability the next episode will use.
    pub fn next_epsilon(&self) -> f64 {
        self.cfg.epsilon(self.episodes)
    }
}

/// Feed a hand-made transition (tests and tools).
pub fn push_transition(t: &mut Trainer, tr: &Transition) {
    t.replay.push(tr, t.cfg.per_alpha);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny(mut cfg: Config) -> Trainer {
        cfg.total_steps = 2_000;
        cfg.n_envs = 2;
        cfg.hidden = vec![16];
        cfg.learning_starts = 200;
        cfg.buffer_size = 5_000;
        cfg.batch_size = 16;
        Trainer::new(cfg, Scenario::load("paper-n3").unwrap()).unwrap()
    }

    /// The same seed and config give the same weights bit for bit.
    #[test]
    fn deterministic_training() {
        let run = || {
            let mut t = tiny(Config::default_preset());
            let rows = t.run_round().unwrap();
            (t.online.params, rows)
        };
        let (a, ra) = run();
        let (b, rb) = run();
        assert_eq!(a, b);
        assert_eq!(ra, rb);
        assert!(ra.iter().all(|r| r.loss.is_some()));
    }

    /// Every option trains a round and stays finite: double, dueling, n-step, prioritized, polyak, squared.
    #[test]
    fn options_train() {
        for f in [
            |c: &mut Config| c.double = false,
            |c: &mut Config| c.dueling = !c.dueling,
            |c: &mut Config| c.n_step = 5,
            |c: &mut Config| c.prioritized = true,
            |c: &mut Config| c.polyak = 0.01,
            |c: &mut Config| c.loss = Loss::Squared,
        ] {
            let mut c = Config::default_preset();
            f(&mut c);
            let mut t = tiny(c);
            let before = t.online.params.clone();
            t.run_round().unwrap();
            assert_ne!(t.online.params, before);
            assert!(t.online.params.iter().flatten().all(|p| p.is_finite()));
        }
    }

    /// Double DQN bootstraps from the online network's choice valued by the target.
    #[test]
    fn double_dqn_target_uses_online_choice() {
        let mut c = Config::default_preset();
        c.dueling = false;
        c.batch_size = 1;
        c.loss = Loss::Squared;
        c.max_grad_norm = 0.0;
        let mut t = tiny(c.clone());
        t.cfg.batch_size = 1;
        // Online prefers action 1, target values action 0 highest: plain DQN takes 0's value, double takes 1's.
        let n = t.online.shape.len() - 1;
        let set_bias = |net: &mut QNet, b: [f32; 6]| {
            for l in 0..n {
                net.params[2 * l].iter_mut().for_each(|w| *w = 0.0);
            }
            net.params[2 * n - 1].copy_from_slice(&b);
            net.sync();
        };
        set_bias(&mut t.online, [0.0, 1.0, 0.0, 0.0, 0.0, 0.0]);
        set_bias(&mut t.target, [5.0, 2.0, 0.0, 0.0, 0.0, 0.0]);
        let tr = Transition {
            obs: [0.0; OBS_LEN],
            action: 2,
            reward: 0.0,
            next_obs: [0.0; OBS_LEN],
            discount: 1.0,
            next_mask: 0x3f,
        };
        push_transition(&mut t, &tr);
        let loss_double = {
            let mut d = t.clone();
            d.cfg.double = true;
            d.train_step().unwrap()
        };
        let loss_plain = {
            let mut p = t.clone();
            p.cfg.double = false;
            p.train_step().unwrap()
        };
        // Q(s, 2) = 0: the loss is 0.5 y^2, y = 2 (double) or 5 (plain).
        assert!((loss_double - 2.0).abs() < 1e-6, "{loss_double}");
        assert!((loss_plain - 12.5).abs() < 1e-6, "{loss_plain}");
    }

    /// With `demo_envs = 1` the first environment of a round flies the
    /// oracle's plan, move for move (so it scores what the oracle scores on
    /// that seed), and its transitions reach the replay; the other
    /// environment is the network's.
    #[test]
    fn demo_environments_fly_the_oracle() {
        let mut c = Config::default_preset();
        c.demo_envs = 1;
        let mut t = tiny(c);
        let rows = t.run_round().unwrap();
        let scenario = Scenario::load("paper-n3").unwrap();
        let seed = training_episode_seed(t.cfg.seed, 0);
        let mut oracle = world::policy::Oracle::new(scenario.clone());
        let flown =
            world::eval::run_episode(&mut world::World::new(scenario), &mut oracle, seed, None);
        assert_eq!(rows[0].visible_steps, flown.visible_steps);
        assert_eq!(rows[0].visible_steps, oracle.planned_visible());
        assert!(
            rows[1].visible_steps < rows[0].visible_steps,
            "an untrained network scores below the oracle: {rows:?}"
        );
        // Both environments push one transition a tick, the first environment first.
        for k in 0..3 {
            assert_eq!(
                usize::from(t.replay.action[2 * k]),
                oracle.plan()[k].index(),
                "tick {k}"
            );
        }

        let mut c = Config::default_preset();
        c.demo_envs = 9;
        c.n_envs = 8;
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("demo_envs"), "{e}");
    }

    /// With teachers, the network learns their mean Q-values: its distance
    /// from them on the states it flew shrinks as it trains, and a teacher
    /// of another shape is refused.
    #[test]
    fn distillation_learns_the_teachers_q_values() {
        let a = tiny(Config::default_preset()).online;
        let seeded = |seed| {
            tiny(Config {
                seed,
                ..Config::default_preset()
            })
        };
        let b = seeded(5).online;
        let mut t = seeded(9);
        t.set_teachers(vec![a.clone(), b.clone()]).unwrap();
        let gap = |t: &Trainer| {
            let k = t.replay.len.min(500);
            let w = t.obs_len();
            let x: Vec<f32> = t.replay.obs[..k * OBS_LEN]
                .chunks_exact(OBS_LEN)
                .flat_map(|row| row[..w].iter().copied())
                .collect();
            let x = &x[..];
            let (q, qa, qb) = (t.online.q_values(x, k), a.q_values(x, k), b.q_values(x, k));
            q.iter()
                .zip(qa.iter().zip(&qb))
                .map(|(q, (qa, qb))| f64::from((q - 0.5 * (qa + qb)).powi(2)))
                .sum::<f64>()
                / q.len() as f64
        };
        t.run_round().unwrap();
        let mut student = t.clone();
        student.online = seeded(9).online;
        let before = gap(&student);
        let after = gap(&t);
        assert!(after < 0.2 * before, "gap {before} -> {after}");

        let three_moves = QNet::new(&[runtime::V1_LEN, 8, 3], false, 0);
        let e = t.set_teachers(vec![three_moves]).unwrap_err().to_string();
        assert!(e.contains("teacher 0"), "{e}");
    }

    /// `distill_weight` below 1 mixes the two losses: on one minibatch, the
    /// mixed step's loss is the weighted sum of the TD step's and the pure
    /// distillation's.
    #[test]
    fn distill_weight_mixes_the_td_and_distillation_losses() {
        let mut t = tiny(Config::default_preset());
        t.run_round().unwrap();
        let teacher = tiny(Config {
            seed: 3,
            ..Config::default_preset()
        })
        .online;
        let loss_with = |teachers: Vec<QNet>, w: f64| {
            let mut u = t.clone();
            u.cfg.distill_weight = w;
            u.set_teachers(teachers).unwrap();
            u.train_step().unwrap()
        };
        let td = loss_with(vec![], 1.0);
        let distil = loss_with(vec![teacher.clone()], 1.0);
        let mixed = loss_with(vec![teacher], 0.25);
        assert!((td - distil).abs() > 1e-6, "{td} {distil}");
        let expected = 0.75 * td + 0.25 * distil;
        assert!(
            (mixed - expected).abs() < 1e-9 * expected.abs().max(1.0),
            "{mixed} {expected}"
        );
    }

    /// A non-finite loss stops with an error and leaves the weights untouched.
    #[test]
    fn non_finite_loss_stops() {
        let mut t = tiny(Config::default_preset());
        let tr = Transition {
            obs: [0.0; OBS_LEN],
            action: 0,
            reward: f32::NAN,
            next_obs: [0.0; OBS_LEN],
            discount: 1.0,
            next_mask: 0x3f,
        };
        for _ in 0..32 {
            push_transition(&mut t, &tr);
        }
        let before = t.online.params.clone();
        let e = t.train_step().unwrap_err();
        assert!(e.to_string().contains("non-finite loss"), "{e}");
        assert_eq!(t.online.params, before);
    }

    /// Quantisation-aware training starts in the last `qat_steps` and
    /// quantises both networks; snapshots are validated only from then on
    /// and the best is kept: fewer collisions first, then more visible steps.
    #[test]
    fn qat_starts_late_and_the_best_snapshot_is_kept() {
        let mut c = Config::default_preset();
        c.qat_steps = 1_000;
        c.select_every = 300;
        c.select_episodes = 3;
        let mut t = tiny(c);
        t.run_round().unwrap();
        assert!(t.online.fake_quant.is_none() && t.best.is_none());
        t.run_round().unwrap();
        assert!(t.env_steps >= 1_000);
        assert!(t.online.fake_quant.is_some());
        assert_eq!(t.online.fake_quant, t.target.fake_quant);
        let best = t
            .best
            .clone()
            .expect("validated during quantisation-aware training");
        assert_eq!(best.score, {
            let mut u = t.online.clone();
            u.params.clone_from(&best.params);
            u.sync();
            let mut v = tiny(Config::default_preset());
            v.online = u;
            v.cfg.select_episodes = 3;
            v.validate()
        });

        let score = |collision_episodes, visible_steps, reward| Validation {
            collision_episodes,
            visible_steps,
            reward,
        };
        let (visible, paper) = (Objective::Visible, Objective::Paper);
        assert!(score(0, 400.0, 0.0).beats(&score(0, 399.0, 1e6), visible));
        assert!(score(0, 300.0, 0.0).beats(&score(1, 450.0, 1e6), visible));
        assert!(!score(0, 400.0, 0.0).beats(&score(0, 400.0, 0.0), visible));
        assert!(!score(2, 480.0, 1e6).beats(&score(1, 300.0, 0.0), visible));
        // The paper's objective ranks by reward, after collisions.
        assert!(score(0, 300.0, 2e5).beats(&score(0, 450.0, 1e5), paper));
        assert!(!score(0, 450.0, 1e5).beats(&score(0, 300.0, 2e5), paper));
        assert!(score(0, 300.0, 0.0).beats(&score(1, 450.0, 1e6), paper));
    }
}
