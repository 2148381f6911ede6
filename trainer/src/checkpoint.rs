//! Checkpoints: everything needed to continue a run exactly.
//!
//! A checkpoint is a folder `checkpoints/step-<env steps>/` holding
//!
//! - `weights.safetensors`: the online and target networks, Adam's two
//!   moments and, once a run has validated, its best snapshot
//!   (`online.<i>`, `target.<i>`, `adam_m.<i>`, `adam_v.<i>`, `best.<i>`);
//! - `replay.bin` (when `save_replay`): the replay buffer's columns;
//! - `state.json`: counters, RNG states, shapes, the observation contract id,
//!   the config, quantisation-aware training's fixed ranges and the best
//!   snapshot's score if any, and a hash of each other file.
//!
//! It is written in full under a temporary name and then renamed, and
//! `checkpoints/latest` (itself replaced by a rename) names the newest; a
//! kill at any moment therefore leaves the last good checkpoint. Loading
//! verifies every hash and shape, so a corrupt file is an error that names it.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, ensure, Context};
use candle_core::{Device, Tensor};
use serde::{Deserialize, Serialize};

use crate::config::Config;
use crate::dqn::{Best, Trainer, Validation};
use crate::net::{Adam, QNet};
use crate::replay_buffer::{Replay, SumTree};

/// Format tag of `state.json`.
pub const FORMAT: &str = "tfdqn-checkpoint-v1";

/// The counters and small state of a checkpoint (`state.json`).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct State {
    /// Always [`FORMAT`].
    pub format: String,
    /// The observation contract the network reads (`runtime::Contract::id`).
    pub obs_spec_id: u32,
    /// Network widths.
    pub shape: Vec<usize>,
    /// Dueling head.
    pub dueling: bool,
    /// Environment steps.
    pub env_steps: u64,
    /// Gradient steps.
    pub train_steps: u64,
    /// Training episodes finished.
    pub episodes: u64,
    /// Adam's update count.
    pub adam_t: u64,
    /// Exploration probability of the next episode.
    pub epsilon: f64,
    /// Exploration RNG state.
    pub explore_rng: [u64; 4],
    /// Minibatch RNG state.
    pub sample_rng: [u64; 4],
    /// Whether `replay.bin` is present.
    pub replay_saved: bool,
    /// Replay fill and write position.
    pub replay_len: usize,
    /// Replay write position.
    pub replay_pos: usize,
    /// Largest priority seen.
    pub replay_max_priority: f64,
    /// FNV-1a 64 of `weights.safetensors`.
    pub weights_hash: String,
    /// FNV-1a 64 of `replay.bin`, if saved.
    pub replay_hash: Option<String>,
    /// The run's config, TOML.
    pub config: String,
    /// Quantisation-aware training's fixed activation ranges, once it has
    /// begun (the online and target networks share them).
    #[serde(default)]
    pub qat_ranges: Option<QatRanges>,
    /// The best validated snapshot's score (its weights: `best.<i>`).
    #[serde(default)]
    pub best: Option<BestState>,
}

/// What `state.json` holds of [`Best`].
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct BestState {
    /// Environment steps when it was taken.
    pub env_steps: u64,
    /// Validation episodes with a collision.
    pub collision_episodes: u64,
    /// Mean visible steps on the validation episodes.
    pub visible_steps: f64,
    /// Mean world's reward on the validation episodes (missing from a state
    /// written before it existed: 0, which only `objective = "paper"`, newer
    /// still, would read).
    #[serde(default)]
    pub reward: f64,
}

/// [`runtime::host::Ranges`] as `state.json` holds it.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct QatRanges {
    /// Per observation feature, `(min, max)`.
    pub input: Vec<(f32, f32)>,
    /// Per hidden layer, `(min, max)`.
    pub hidden: Vec<(f32, f32)>,
}

/// FNV-1a, 64 bits, as hex.
pub fn hash(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

pub use crate::output_file::write_atomic;

fn tensors(prefix: &str, vs: &[Vec<f32>], out: &mut HashMap<String, Tensor>) -> anyhow::Result<()> {
    for (i, v) in vs.iter().enumerate() {
        out.insert(
            format!("{prefix}.{i}"),
            Tensor::from_slice(v, v.len(), &Device::Cpu)?,
        );
    }
    Ok(())
}

fn safetensors_bytes(map: &HashMap<String, Tensor>) -> anyhow::Result<Vec<u8>> {
    // In memory, then through `write_atomic` like every other file of a
    // checkpoint: candle's own `save` writes a path directly, which left
    // scratch files in the system temp folder when a run was killed.
    Ok(safetensors::tensor::serialize(map, None)?)
}

/// The replay buffer's bytes, each observation as its first `width`
/// features (the run's contract's: the rest are never read).
fn replay_bytes(r: &Replay, width: usize) -> Vec<u8> {
    let mut b = Vec::with_capacity(r.len * (2 * width * 4 + 10));
    let f32s = |b: &mut Vec<u8>, xs: &[f32]| {
        xs.iter()
            .for_each(|x| b.extend_from_slice(&x.to_le_bytes()))
    };
    let rows = |b: &mut Vec<u8>, xs: &[f32]| {
        for row in xs.chunks_exact(runtime::OBS_LEN) {
            f32s(b, &row[..width]);
        }
    };
    let n = r.len;
    rows(&mut b, &r.obs[..n * runtime::OBS_LEN]);
    rows(&mut b, &r.next_obs[..n * runtime::OBS_LEN]);
    b.extend_from_slice(&r.action[..n]);
    f32s(&mut b, &r.reward[..n]);
    f32s(&mut b, &r.discount[..n]);
    b.extend_from_slice(&r.next_mask[..n]);
    if let Some(t) = &r.tree {
        for i in 0..n {
            b.extend_from_slice(&t.get(i).to_le_bytes());
        }
    }
    b
}

fn restore_replay(
    r: &mut Replay,
    bytes: &[u8],
    len: usize,
    pos: usize,
    max_priority: f64,
    width: usize,
) -> anyhow::Result<()> {
    let o = width;
    let want = len * (2 * o * 4 + 1 + 4 + 4 + 1) + if r.tree.is_some() { len * 8 } else { 0 };
    ensure!(
        len <= r.capacity && pos < r.capacity.max(1),
        "replay.bin holds {len} transitions but the buffer takes {}",
        r.capacity
    );
    ensure!(
        bytes.len() == want,
        "replay.bin has {} bytes, expected {want}",
        bytes.len()
    );
    let mut at = 0usize;
    let mut take = |n: usize| {
        let s = &bytes[at..at + n];
        at += n;
        s
    };
    let f32s = |s: &[u8], dst: &mut [f32]| {
        for (d, c) in dst.iter_mut().zip(s.chunks_exact(4)) {
            *d = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
        }
    };
    let rows = |s: &[u8], dst: &mut [f32]| {
        for (d, c) in dst
            .chunks_exact_mut(runtime::OBS_LEN)
            .zip(s.chunks_exact(o * 4))
        {
            f32s(c, &mut d[..o]);
        }
    };
    rows(take(len * o * 4), &mut r.obs[..len * runtime::OBS_LEN]);
    rows(take(len * o * 4), &mut r.next_obs[..len * runtime::OBS_LEN]);
    r.action[..len].copy_from_slice(take(len));
    f32s(take(len * 4), &mut r.reward[..len]);
    f32s(take(len * 4), &mut r.discount[..len]);
    r.next_mask[..len].copy_from_slice(take(len));
    if let Some(tree) = &mut r.tree {
        *tree = SumTree::new(r.capacity);
        for (i, c) in take(len * 8).chunks_exact(8).enumerate() {
            tree.set(i, f64::from_le_bytes(c.try_into().expect("8 bytes")));
        }
    }
    r.len = len;
    r.pos = pos;
    r.max_priority = max_priority;
    Ok(())
}

/// Write a checkpoint of `t` under `run_dir/checkpoints/`; returns its folder.
/// Keeps the newest `keep` checkpoints.
pub fn save(t: &Trainer, run_dir: &Path, keep: usize) -> anyhow::Result<PathBuf> {
    let root = run_dir.join("checkpoints");
    std::fs::create_dir_all(&root).with_context(|| format!("cannot create {}", root.display()))?;
    let name = format!("step-{:010}", t.env_steps);
    let final_dir = root.join(&name);
    let tmp_dir = root.join(format!(".tmp-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp_dir);
    std::fs::create_dir_all(&tmp_dir)?;

    let mut map = HashMap::new();
    tensors("online", &t.online.params, &mut map)?;
    tensors("target", &t.target.params, &mut map)?;
    tensors("adam_m", &t.adam.m, &mut map)?;
    tensors("adam_v", &t.adam.v, &mut map)?;
    if let Some(b) = &t.best {
        tensors("best", &b.params, &mut map)?;
    }
    let weights = safetensors_bytes(&map)?;
    write_atomic(&tmp_dir.join("weights.safetensors"), &weights)?;
    let replay = t
        .cfg
        .save_replay
        .then(|| replay_bytes(&t.replay, t.obs_len()));
    if let Some(r) = &replay {
        write_atomic(&tmp_dir.join("replay.bin"), r)?;
    }
    let state = State {
        format: FORMAT.into(),
        obs_spec_id: t.cfg.observation.contract().id(),
        shape: t.online.shape.clone(),
        dueling: t.online.dueling,
        env_steps: t.env_steps,
        train_steps: t.train_steps,
        episodes: t.episodes,
        adam_t: t.adam.t,
        epsilon: t.next_epsilon(),
        explore_rng: t.explore_rng.state(),
        sample_rng: t.sample_rng.state(),
        replay_saved: replay.is_some(),
        replay_len: t.replay.len,
        replay_pos: t.replay.pos,
        replay_max_priority: t.replay.max_priority,
        weights_hash: hash(&weights),
        replay_hash: replay.as_deref().map(hash),
        config: t.cfg.to_toml(),
        qat_ranges: t.online.fake_quant.as_ref().map(|r| QatRanges {
            input: r.input.clone(),
            hidden: r.hidden.clone(),
        }),
        best: t.best.as_ref().map(|b| BestState {
            env_steps: b.env_steps,
            collision_episodes: b.score.collision_episodes,
            visible_steps: b.score.visible_steps,
            reward: b.score.reward,
        }),
    };
    write_atomic(
        &tmp_dir.join("state.json"),
        serde_json::to_string_pretty(&state)?.as_bytes(),
    )?;
    if final_dir.exists() {
        std::fs::remove_dir_all(&final_dir)?;
    }
    std::fs::rename(&tmp_dir, &final_dir)
        .with_context(|| format!("cannot rename checkpoint to {}", final_dir.display()))?;
    write_atomic(&root.join("latest"), format!("{name}\n").as_bytes())?;
    // Prune older checkpoints, newest first kept.
    let all = step_dirs(&root)?;
    for old in all.iter().rev().skip(keep.max(1)) {
        let _ = std::fs::remove_dir_all(old);
    }
    Ok(final_dir)
}

/// The `step-*` checkpoint folders under `root`, oldest first (names are
/// zero-padded step counts, so name order is step order).
pub(crate) fn step_dirs(root: &Path) -> std::io::Result<Vec<PathBuf>> {
    let mut steps: Vec<PathBuf> = std::fs::read_dir(root)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("step-"))
        })
        .collect();
    steps.sort();
    Ok(steps)
}

/// The newest complete (`state.json` written) `step-*` checkpoint under `root`.
fn newest_step(root: &Path) -> Option<PathBuf> {
    step_dirs(root)
        .ok()?
        .into_iter()
        .rev()
        .find(|p| p.join("state.json").is_file())
}

/// Removes what an interrupted run left half written: the `.tmp-*` folders
/// of a [`save`] under `run_dir/checkpoints/`, and the temporary files of
/// [`write_atomic`] there and in `run_dir` (a `latest`, a `metrics.csv`
/// rewrite). Only for the run folder's one writer (the caller holds its
/// `RunLock`): another writer's temporaries would go too.
pub fn remove_stale_temporaries(run_dir: &Path) {
    for dir in [run_dir.to_path_buf(), run_dir.join("checkpoints")] {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            let is_dir = e.file_type().is_ok_and(|t| t.is_dir());
            if is_dir && name.starts_with(".tmp-") && dir != run_dir {
                let _ = std::fs::remove_dir_all(e.path());
            } else if !is_dir && crate::output_file::is_temporary(&name) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

/// The checkpoint folder a `RUN_OR_CHECKPOINT` argument names: a checkpoint
/// folder itself, or a run folder's latest.
///
/// When `latest` is missing or names no complete checkpoint (a kill between
/// a checkpoint's rename and `latest`'s), the newest complete `step-*` is
/// used, with a warning.
pub fn resolve(arg: &Path) -> anyhow::Result<PathBuf> {
    if arg.join("state.json").is_file() {
        return Ok(arg.to_path_buf());
    }
    let root = arg.join("checkpoints");
    let latest = root.join("latest");
    let named = std::fs::read_to_string(&latest)
        .ok()
        .map(|name| root.join(name.trim()))
        .filter(|dir| dir.join("state.json").is_file());
    if let Some(dir) = named {
        return Ok(dir);
    }
    if let Some(dir) = newest_step(&root) {
        tracing::warn!(
            checkpoint = %dir.display(),
            "{} is missing or names no complete checkpoint: using the newest one",
            latest.display()
        );
        return Ok(dir);
    }
    if !arg.exists() {
        bail!(
            "{} does not exist (give a run folder or a checkpoint folder)",
            arg.display()
        );
    }
    bail!(
        "{} is neither a checkpoint (no state.json) nor a run folder with checkpoints/latest",
        arg.display()
    )
}

/// A loaded checkpoint.
#[derive(Clone, Debug)]
pub struct Loaded {
    /// Its folder.
    pub dir: PathBuf,
    /// Its state.
    pub state: State,
    /// The config it was written with.
    pub config: Config,
    /// Online network.
    pub online: QNet,
    /// Target network.
    pub target: QNet,
    /// Adam.
    pub adam: Adam,
    /// The best validated snapshot, if the run validated.
    pub best: Option<Best>,
}

impl Loaded {
    /// The network to export or fine-tune from: the best validated snapshot
    /// if there is one, else the online network.
    pub fn policy(&self) -> QNet {
        let mut net = self.online.clone();
        if let Some(b) = &self.best {
            net.params.clone_from(&b.params);
            net.sync();
        }
        net
    }
}

/// Load and verify a checkpoint (a checkpoint or run folder). A network
/// trained on another observation contract than this build's is refused
/// here, before its shapes are read against this build's: it would fly on
/// misread inputs, wherever it were loaded for (resume, `--init`, a
/// teacher, export).
pub fn load(arg: &Path) -> anyhow::Result<Loaded> {
    let dir = resolve(arg)?;
    let corrupt = |what: &str| format!("checkpoint {} is corrupt: {what}", dir.display());
    let state_text = std::fs::read_to_string(dir.join("state.json"))
        .with_context(|| corrupt("cannot read state.json"))?;
    let state: State =
        serde_json::from_str(&state_text).with_context(|| corrupt("state.json does not parse"))?;
    ensure!(
        state.format == FORMAT,
        "{}",
        corrupt(&format!("format `{}`, expected `{FORMAT}`", state.format))
    );
    let config =
        Config::from_toml(&state.config).with_context(|| corrupt("its config is invalid"))?;
    let contract = config.observation.contract();
    ensure!(
        state.obs_spec_id == contract.id(),
        "checkpoint {} was trained on observation contract {:#010x}, its config's {contract} is not it",
        dir.display(),
        state.obs_spec_id,
    );
    let weights = std::fs::read(dir.join("weights.safetensors"))
        .with_context(|| corrupt("cannot read weights.safetensors"))?;
    ensure!(
        hash(&weights) == state.weights_hash,
        "{}",
        corrupt("weights.safetensors does not match its hash in state.json")
    );
    let map = candle_core::safetensors::load_buffer(&weights, &Device::Cpu)
        .with_context(|| corrupt("weights.safetensors does not parse"))?;
    let template = QNet::new(&state.shape, state.dueling, 0);
    let read = |prefix: &str| -> anyhow::Result<Vec<Vec<f32>>> {
        template
            .params
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let key = format!("{prefix}.{i}");
                let t = map
                    .get(&key)
                    .with_context(|| corrupt(&format!("tensor {key} is missing")))?;
                let v: Vec<f32> = t
                    .to_vec1()
                    .with_context(|| corrupt(&format!("tensor {key} is not a 1-d f32 vector")))?;
                ensure!(
                    v.len() == p.len(),
                    "{}",
                    corrupt(&format!(
                        "tensor {key} has {} values, expected {}",
                        v.len(),
                        p.len()
                    ))
                );
                Ok(v)
            })
            .collect()
    };
    let fake_quant = match &state.qat_ranges {
        Some(r) => {
            ensure!(
                Some(&r.input.len()) == state.shape.first()
                    && r.hidden.len() + 2 == state.shape.len()
                    && r.input
                        .iter()
                        .chain(&r.hidden)
                        .all(|&(lo, hi)| { lo.is_finite() && hi.is_finite() && lo <= hi }),
                "{}",
                corrupt("its quantisation-aware ranges do not fit the network")
            );
            Some(runtime::host::Ranges {
                input: r.input.clone(),
                hidden: r.hidden.clone(),
            })
        }
        None => None,
    };
    let mut online = template.clone();
    online.params = read("online")?;
    online.fake_quant.clone_from(&fake_quant);
    online.sync();
    let mut target = template.clone();
    target.params = read("target")?;
    target.fake_quant = fake_quant;
    target.sync();
    let adam = Adam {
        m: read("adam_m")?,
        v: read("adam_v")?,
        t: state.adam_t,
    };
    let best = match &state.best {
        Some(b) => Some(Best {
            params: read("best")?,
            env_steps: b.env_steps,
            score: Validation {
                collision_episodes: b.collision_episodes,
                visible_steps: b.visible_steps,
                reward: b.reward,
            },
        }),
        None => None,
    };
    Ok(Loaded {
        dir,
        state,
        config,
        online,
        target,
        adam,
        best,
    })
}

/// Put a loaded checkpoint into a trainer built from the same config.
pub fn restore(t: &mut Trainer, l: &Loaded) -> anyhow::Result<()> {
    t.init_from(&l.online)?;
    t.online.copy_from(&l.online);
    t.target.copy_from(&l.target);
    t.adam = l.adam.clone();
    t.best.clone_from(&l.best);
    t.env_steps = l.state.env_steps;
    t.train_steps = l.state.train_steps;
    t.episodes = l.state.episodes;
    t.explore_rng = world::rng::Rng::from_state(l.state.explore_rng);
    t.sample_rng = world::rng::Rng::from_state(l.state.sample_rng);
    if l.state.replay_saved {
        let bytes = std::fs::read(l.dir.join("replay.bin")).with_context(|| {
            format!(
                "checkpoint {} is corrupt: cannot read replay.bin",
                l.dir.display()
            )
        })?;
        ensure!(
            Some(hash(&bytes)) == l.state.replay_hash,
            "checkpoint {} is corrupt: replay.bin does not match its hash in state.json",
            l.dir.display()
        );
        let width = t.obs_len();
        restore_replay(
            &mut t.replay,
            &bytes,
            l.state.replay_len,
            l.state.replay_pos,
            l.state.replay_max_priority,
            width,
        )
        .with_context(|| format!("checkpoint {} is corrupt", l.dir.display()))?;
    }
    Ok(())
}
