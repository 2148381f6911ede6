//! A training run in its folder.
//!
//! ```text
//! RUN/config.toml        the resolved config
//! RUN/metrics.csv        one row per training episode (metrics::EpisodeRow)
//! RUN/validation.csv     one row per validation of a snapshot (metrics::ValidationRow)
//! RUN/checkpoints/       step-<N>/ folders and `latest` (see checkpoint)
//! RUN/policy.tfdqn       the exported blob (written by the CLI at the end)
//! RUN/export.json        its agreement report
//! RUN/eval.json          its evaluation through the runtime's integer path
//! ```
//!
//! A fresh run refuses a folder that already holds a run (one with a
//! checkpoint: a run killed before its first is started again), so nothing is
//! overwritten; `--resume` continues one from its latest checkpoint and
//! truncates `metrics.csv` back to it.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{bail, ensure, Context};
use world::Scenario;

use crate::checkpoint;
use crate::config::Config;
use crate::dqn::{TrainError, Trainer};
use crate::metrics::{header_csv, to_csv, EpisodeRow, ValidationRow};

/// How to start.
#[derive(Clone, Debug, Default)]
pub struct Start {
    /// Continue the run in the folder from its latest checkpoint.
    pub resume: bool,
    /// Start from the weights of this run or checkpoint (fine-tuning): its
    /// best validated snapshot if it has one, else its online network.
    pub init: Option<PathBuf>,
    /// Stop (with a checkpoint) after the round that passes this many env steps: a planned interruption.
    pub stop_after_steps: Option<u64>,
    /// Resume even from a checkpoint without its replay buffer
    /// (`save_replay = false`), which restarts learning from an empty buffer
    /// and so does not end where an uninterrupted run would.
    pub inexact_resume: bool,
}

/// The lock file inside a run folder.
pub const LOCK_FILE: &str = ".lock";

/// One writer's exclusive hold on a run folder, released when dropped.
///
/// `tfdqn train` (a fresh run or `--resume`) holds it from before it reads
/// the checkpoint until after the blob is exported, so a second run into the
/// same folder is refused instead of interleaving rows and checkpoints. It
/// is an advisory `flock`-style lock on `RUN/.lock` (std's `File::try_lock`),
/// so the operating system releases it when the process dies, even by
/// `kill -9`: a stale lock cannot block a restart.
///
/// A folder the lock created is removed again when the lock is dropped
/// before [`RunLock::keep`]: a run refused at its start (a bad `--init`,
/// say) leaves nothing behind.
#[derive(Debug)]
pub struct RunLock {
    file: Option<std::fs::File>,
    /// The folder, while it is one this lock created and nobody kept.
    created: Option<PathBuf>,
}

impl RunLock {
    /// Creates `dir` if needed and takes its lock, or says who holds it.
    pub fn acquire(dir: &Path) -> anyhow::Result<RunLock> {
        let created = (!dir.exists()).then(|| dir.to_owned());
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let path = dir.join(LOCK_FILE);
        let file = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .with_context(|| format!("cannot open {}", path.display()))?;
        match file.try_lock() {
            Ok(()) => Ok(RunLock {
                file: Some(file),
                created,
            }),
            Err(std::fs::TryLockError::WouldBlock) => bail!(
                "{} is in use by another tfdqn run (it holds {}): wait for it, or give another --out",
                dir.display(),
                path.display()
            ),
            Err(std::fs::TryLockError::Error(e)) => {
                Err(e).with_context(|| format!("cannot lock {}", path.display()))
            }
        }
    }

    /// The run has started: keep its folder whatever happens next.
    pub fn keep(&mut self) {
        self.created = None;
    }
}

impl Drop for RunLock {
    fn drop(&mut self) {
        // Unlock (by closing) before removing, then remove only a folder
        // that holds nothing but the lock file (`remove_dir` refuses others).
        drop(self.file.take());
        if let Some(dir) = self.created.take() {
            let _ = std::fs::remove_file(dir.join(LOCK_FILE));
            let _ = std::fs::remove_dir(&dir);
        }
    }
}

/// Keep the header and the rows of a CSV file whose first column passes `keep`.
fn truncate_csv(path: &Path, keep: impl Fn(u64) -> bool) -> anyhow::Result<()> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut kept = String::new();
    for (i, line) in text.lines().enumerate() {
        let first = line.split(',').next().and_then(|e| e.parse::<u64>().ok());
        if i == 0 || first.is_some_and(&keep) {
            kept += line;
            kept.push('\n');
        }
    }
    checkpoint::write_atomic(path, kept.as_bytes())
}

/// The run folder's config file.
pub fn config_path(dir: &Path) -> PathBuf {
    dir.join("config.toml")
}

/// Read a run folder's config.
pub fn read_config(dir: &Path) -> anyhow::Result<Config> {
    let p = config_path(dir);
    let text = base::input_file::read_to_string(&p, crate::config::MAX_CONFIG_BYTES)
        .with_context(|| format!("{} is not a run folder", dir.display()))?;
    Config::from_toml(&text).with_context(|| format!("in {}", p.display()))
}

/// The networks `cfg.teachers` names: each run folder's best validated
/// snapshot, as its blob was exported from (`checkpoint::load` refuses one
/// of another observation contract).
fn load_teachers(cfg: &Config) -> anyhow::Result<Vec<crate::net::QNet>> {
    cfg.teachers
        .iter()
        .map(|path| {
            let loaded = checkpoint::load(Path::new(path))
                .with_context(|| format!("config teachers: {path}"))?;
            Ok(loaded.policy())
        })
        .collect()
}

/// Prepare the trainer for `dir`: a fresh run (`cfg`), a fine-tune, or a resume.
pub fn prepare(dir: &Path, cfg: Config, start: &Start) -> anyhow::Result<Trainer> {
    if start.resume {
        checkpoint::remove_stale_temporaries(dir);
        let cfg = read_config(dir)?;
        let scenario = Scenario::load(&cfg.scenario)?;
        let loaded = checkpoint::load(dir).with_context(|| {
            format!(
                "{} has no checkpoint to resume (a run killed before its first): start it \
                 again with the same --out",
                dir.display()
            )
        })?;
        ensure!(
            loaded.config == cfg,
            "checkpoint {} was written with another config than {}",
            loaded.dir.display(),
            config_path(dir).display()
        );
        ensure!(
            loaded.state.replay_saved || loaded.state.replay_len == 0 || start.inexact_resume,
            "checkpoint {} has no replay buffer (the run has save_replay = false): resuming would \
             refill {} transitions from scratch and end elsewhere than an uninterrupted run; \
             pass --inexact-resume to continue anyway, or train with --set save_replay=true",
            loaded.dir.display(),
            loaded.state.replay_len
        );
        let teachers = load_teachers(&cfg)?;
        let mut t = Trainer::new(cfg, scenario)?;
        t.set_teachers(teachers)?;
        checkpoint::restore(&mut t, &loaded)?;
        // Rows after the checkpoint will be written again.
        truncate_csv(&dir.join("metrics.csv"), |episode| episode < t.episodes)?;
        let validation = dir.join("validation.csv");
        if validation.exists() {
            truncate_csv(&validation, |steps| steps <= t.env_steps)?;
        } else {
            checkpoint::write_atomic(&validation, &header_csv(&ValidationRow::COLUMNS))?;
        }
        tracing::info!(checkpoint = %loaded.dir.display(), env_steps = t.env_steps, "resumed");
        return Ok(t);
    }
    cfg.validate()?;
    if config_path(dir).exists() || dir.join("metrics.csv").exists() {
        // A run killed before its first checkpoint (the start's, written
        // last here) has nothing to resume: it is started again.
        ensure!(
            checkpoint::resolve(dir).is_err(),
            "{} already holds a run: give another --out, or --resume it",
            dir.display()
        );
        tracing::warn!(
            run = %dir.display(),
            "the folder holds a run killed before its first checkpoint: starting it again"
        );
    }
    let scenario = Scenario::load(&cfg.scenario)?;
    let teachers = load_teachers(&cfg)?;
    let mut t = Trainer::new(cfg, scenario)?;
    t.set_teachers(teachers)?;
    if let Some(init) = &start.init {
        let loaded =
            checkpoint::load(init).with_context(|| format!("--init {}", init.display()))?;
        t.init_from(&loaded.policy())
            .with_context(|| format!("--init {}", init.display()))?;
        tracing::info!(from = %loaded.dir.display(), "initialised from earlier weights");
    }
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    checkpoint::write_atomic(&config_path(dir), t.cfg.to_toml().as_bytes())?;
    checkpoint::write_atomic(&dir.join("metrics.csv"), &header_csv(&EpisodeRow::COLUMNS))?;
    checkpoint::write_atomic(
        &dir.join("validation.csv"),
        &header_csv(&ValidationRow::COLUMNS),
    )?;
    // A checkpoint of the start (the `--init` weights included), so a run
    // killed before its first regular checkpoint can still be resumed.
    checkpoint::save(&t, dir, 2)?;
    Ok(t)
}

/// Train to the end of the budget (or `stop_after_steps`), appending metrics
/// and checkpointing. `on_round` sees the trainer after each round.
/// A non-finite loss checkpoints the last good state and returns the error.
pub fn train(
    t: &mut Trainer,
    dir: &Path,
    start: &Start,
    mut on_round: impl FnMut(&Trainer, &[EpisodeRow]),
) -> anyhow::Result<()> {
    let metrics_path = dir.join("metrics.csv");
    let mut next_ckpt = (t.env_steps / t.cfg.checkpoint_every + 1) * t.cfg.checkpoint_every;
    while !t.finished() {
        let rows = match t.run_round() {
            Ok(rows) => rows,
            Err(e @ TrainError::NonFinite { .. }) => {
                let ck = checkpoint::save(t, dir, 3)?;
                tracing::error!(checkpoint = %ck.display(), "{e}");
                return Err(anyhow::Error::new(e)
                    .context(format!("training stopped; checkpoint {}", ck.display())));
            }
        };
        let mut f = std::fs::OpenOptions::new()
            .append(true)
            .open(&metrics_path)
            .with_context(|| format!("cannot append to {}", metrics_path.display()))?;
        f.write_all(&to_csv(&rows))?;
        if let Some((v, best)) = t.validated {
            let path = dir.join("validation.csv");
            let mut f = std::fs::OpenOptions::new()
                .append(true)
                .open(&path)
                .with_context(|| format!("cannot append to {}", path.display()))?;
            f.write_all(&to_csv(&[ValidationRow {
                env_steps: t.env_steps,
                visible_steps: v.visible_steps,
                collision_episodes: v.collision_episodes,
                best,
                reward: v.reward,
            }]))?;
        }
        on_round(t, &rows);
        let stop = start.stop_after_steps.is_some_and(|s| t.env_steps >= s);
        if t.env_steps >= next_ckpt || t.finished() || stop {
            let ck = checkpoint::save(t, dir, 2)?;
            tracing::debug!(checkpoint = %ck.display(), "checkpoint");
            next_ckpt = (t.env_steps / t.cfg.checkpoint_every + 1) * t.cfg.checkpoint_every;
        }
        if stop {
            tracing::info!(env_steps = t.env_steps, "stopped as asked");
            break;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_resume_without_the_replay_buffer_is_refused_unless_asked() {
        let mut c = cfg();
        c.save_replay = false;
        let dir = tmp("no-replay");
        let stop = Start {
            stop_after_steps: Some(1_000),
            ..Start::default()
        };
        let mut s = prepare(&dir, c, &stop).unwrap();
        train(&mut s, &dir, &stop, |_, _| {}).unwrap();
        drop(s);
        let resume = Start {
            resume: true,
            ..Start::default()
        };
        let e = format!("{:#}", prepare(&dir, cfg(), &resume).unwrap_err());
        assert!(
            e.contains("no replay buffer") && e.contains("--inexact-resume"),
            "{e}"
        );
        let inexact = Start {
            inexact_resume: true,
            ..resume
        };
        let t = prepare(&dir, cfg(), &inexact).unwrap();
        assert!(t.env_steps >= 1_000);
    }

    #[test]
    fn a_run_folder_has_one_writer_at_a_time() {
        let dir = std::env::temp_dir().join(format!("tfdqn-run-lock-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let first = RunLock::acquire(&dir).unwrap();
        let err = format!("{:#}", RunLock::acquire(&dir).unwrap_err());
        assert!(err.contains("in use by another tfdqn run"), "{err}");
        drop(first);
        // Released with its holder, and the folder it made and nobody kept
        // is gone with it.
        assert!(!dir.exists());
        let mut again = RunLock::acquire(&dir).unwrap();
        again.keep();
        drop(again);
        assert!(dir.join(LOCK_FILE).exists(), "a kept folder stays");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    fn cfg() -> Config {
        let mut c = Config::default_preset();
        c.total_steps = 3_000;
        c.n_envs = 2;
        c.hidden = vec![16, 16];
        c.learning_starts = 300;
        c.buffer_size = 4_000;
        c.batch_size = 16;
        c.checkpoint_every = 1_000;
        c.save_replay = true;
        c.prioritized = true;
        c
    }

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("tfdqn-run-test-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    /// A distillation loads its teachers from their run folders, and again
    /// on `--resume`: stopped and resumed, it ends with the weights of one
    /// that never stopped, and they are not the weights DQN learns from the
    /// same config without teachers.
    #[test]
    fn a_distillation_resumes_with_its_teachers() {
        let teacher = tmp("teacher");
        let mut c = cfg();
        c.total_steps = 1_000;
        let mut t = prepare(&teacher, c, &Start::default()).unwrap();
        train(&mut t, &teacher, &Start::default(), |_, _| {}).unwrap();

        let mut c = cfg();
        c.qat_steps = 0;
        let dqn = {
            let d = tmp("dqn");
            let mut t = prepare(&d, c.clone(), &Start::default()).unwrap();
            train(&mut t, &d, &Start::default(), |_, _| {}).unwrap();
            t.online.params
        };
        c.teachers = vec![teacher.display().to_string()];
        let a = tmp("distilled");
        let mut t = prepare(&a, c.clone(), &Start::default()).unwrap();
        assert_eq!(t.teachers.len(), 1);
        train(&mut t, &a, &Start::default(), |_, _| {}).unwrap();
        assert_ne!(t.online.params, dqn);

        let b = tmp("distilled-stopped");
        let stop = Start {
            stop_after_steps: Some(1_000),
            ..Start::default()
        };
        let mut s = prepare(&b, c, &stop).unwrap();
        train(&mut s, &b, &stop, |_, _| {}).unwrap();
        drop(s);
        let resume = Start {
            resume: true,
            ..Start::default()
        };
        let mut r = prepare(&b, Config::default_preset(), &resume).unwrap();
        assert_eq!(
            r.teachers.len(),
            1,
            "the teachers come back with the config"
        );
        train(&mut r, &b, &resume, |_, _| {}).unwrap();
        assert_eq!(r.online.params, t.online.params);
    }

    /// A run stopped and resumed ends with the same weights and the same
    /// best snapshot as one that never stopped, whether it stopped before
    /// quantisation-aware training began (at 2,000 steps) or during it,
    /// after a validation.
    #[test]
    fn resume_is_exact() {
        let mut c = cfg();
        c.qat_steps = 1_000;
        c.select_every = 400;
        c.select_episodes = 2;
        c.n_envs = 1; // rounds of one episode, so a stop can fall between 2,000 and 3,000
        let a = tmp("straight");
        let mut t = prepare(&a, c.clone(), &Start::default()).unwrap();
        train(&mut t, &a, &Start::default(), |_, _| {}).unwrap();
        assert!(t.online.fake_quant.is_some());
        assert!(t.best.as_ref().is_some_and(|b| b.env_steps > 2_000));
        let mut b = PathBuf::new();
        for stop_at in [1_000, 2_500] {
            b = tmp(&format!("stopped-{stop_at}"));
            let stop = Start {
                stop_after_steps: Some(stop_at),
                ..Start::default()
            };
            let mut s = prepare(&b, c.clone(), &stop).unwrap();
            train(&mut s, &b, &stop, |_, _| {}).unwrap();
            assert!(s.env_steps < 3_000);
            assert_eq!(s.online.fake_quant.is_some(), stop_at > 2_000);
            assert_eq!(s.best.is_some(), stop_at > 2_000);
            drop(s);
            let resume = Start {
                resume: true,
                ..Start::default()
            };
            let mut r = prepare(&b, Config::default_preset(), &resume).unwrap();
            train(&mut r, &b, &resume, |_, _| {}).unwrap();
            assert_eq!(r.online.params, t.online.params, "stopped at {stop_at}");
            assert_eq!(r.target.params, t.target.params);
            assert_eq!(r.online.fake_quant, t.online.fake_quant);
            assert_eq!(r.best, t.best);
            let ma = std::fs::read_to_string(a.join("metrics.csv")).unwrap();
            let mb = std::fs::read_to_string(b.join("metrics.csv")).unwrap();
            assert_eq!(ma, mb);
            let va = std::fs::read_to_string(a.join("validation.csv")).unwrap();
            let vb = std::fs::read_to_string(b.join("validation.csv")).unwrap();
            assert_eq!(va, vb);
            // A header and one row per validation, the best of them flagged.
            assert!(va.lines().count() >= 2, "{va}");
            assert!(va.lines().skip(1).any(|l| l.ends_with(",true")), "{va}");
        }
        let resume = Start {
            resume: true,
            ..Start::default()
        };

        // Killed before the first regular checkpoint: the start's checkpoint
        // resumes it, to the same end.
        let k = tmp("killed-at-start");
        drop(prepare(&k, c.clone(), &Start::default()).unwrap());
        let mut r = prepare(&k, Config::default_preset(), &resume).unwrap();
        train(&mut r, &k, &resume, |_, _| {}).unwrap();
        assert_eq!(r.online.params, t.online.params, "resumed from step 0");
        assert_eq!(
            std::fs::read_to_string(k.join("metrics.csv")).unwrap(),
            std::fs::read_to_string(a.join("metrics.csv")).unwrap()
        );

        // Killed between a checkpoint's rename and `latest`'s, with a stale
        // temporary folder beside it: the newest complete checkpoint is used
        // and the temporary folder goes.
        let j = tmp("killed-before-latest");
        let stop = Start {
            stop_after_steps: Some(1_000),
            ..Start::default()
        };
        let mut s = prepare(&j, c.clone(), &stop).unwrap();
        train(&mut s, &j, &stop, |_, _| {}).unwrap();
        drop(s);
        std::fs::remove_file(j.join("checkpoints/latest")).unwrap();
        // What kills at the other steps of a save leave: a checkpoint folder
        // half written, a `latest` and a `metrics.csv` half replaced (their
        // temporary files), an old checkpoint half pruned.
        let stale = [
            j.join("checkpoints/.tmp-step-0000009999-1"),
            j.join("checkpoints/.tfdqn-latest1.tmp"),
            j.join(".tfdqn-metrics2.tmp"),
        ];
        std::fs::create_dir_all(&stale[0]).unwrap();
        std::fs::write(stale[0].join("weights.safetensors"), b"half").unwrap();
        std::fs::write(&stale[1], b"step-00").unwrap();
        std::fs::write(&stale[2], b"episode,").unwrap();
        let oldest = checkpoint::step_dirs(&j.join("checkpoints")).unwrap()[0].clone();
        std::fs::remove_file(oldest.join("state.json")).unwrap();
        let mut r = prepare(&j, Config::default_preset(), &resume).unwrap();
        for s in &stale {
            assert!(!s.exists(), "{} is removed on resume", s.display());
        }
        train(&mut r, &j, &resume, |_, _| {}).unwrap();
        assert_eq!(r.online.params, t.online.params, "resumed without latest");
        assert_eq!(
            std::fs::read_to_string(j.join("metrics.csv")).unwrap(),
            std::fs::read_to_string(a.join("metrics.csv")).unwrap()
        );

        // Killed after a checkpoint's rename, with `latest` still naming the
        // one before: that one resumes, to the same end.
        let l = tmp("latest-behind");
        let mut s = prepare(&l, c.clone(), &stop).unwrap();
        train(&mut s, &l, &stop, |_, _| {}).unwrap();
        drop(s);
        let steps = checkpoint::step_dirs(&l.join("checkpoints")).unwrap();
        assert!(steps.len() >= 2, "{steps:?}");
        let behind = steps[steps.len() - 2]
            .file_name()
            .unwrap()
            .to_string_lossy()
            .into_owned();
        std::fs::write(l.join("checkpoints/latest"), format!("{behind}\n")).unwrap();
        let mut r = prepare(&l, Config::default_preset(), &resume).unwrap();
        train(&mut r, &l, &resume, |_, _| {}).unwrap();
        assert_eq!(r.online.params, t.online.params, "resumed from {behind}");
        assert_eq!(
            std::fs::read_to_string(l.join("metrics.csv")).unwrap(),
            std::fs::read_to_string(a.join("metrics.csv")).unwrap()
        );

        // A corrupt checkpoint is an error that names it, and a fresh run never overwrites.
        let ck = checkpoint::resolve(&b).unwrap();
        let state_path = ck.join("state.json");
        let good = std::fs::read_to_string(&state_path).unwrap();
        let mut state: serde_json::Value = serde_json::from_str(&good).unwrap();
        state["qat_ranges"]["hidden"] = serde_json::json!([[1.0, 0.0]]);
        std::fs::write(&state_path, state.to_string()).unwrap();
        let e = format!("{:#}", prepare(&b, cfg(), &resume).unwrap_err());
        assert!(
            e.contains("corrupt") && e.contains("quantisation-aware ranges"),
            "{e}"
        );
        // Another observation contract is named as such, not as corruption.
        state = serde_json::from_str(&good).unwrap();
        state["obs_spec_id"] = serde_json::json!(runtime::Contract::V1.id() ^ 1);
        std::fs::write(&state_path, state.to_string()).unwrap();
        let e = format!("{:#}", prepare(&b, cfg(), &resume).unwrap_err());
        assert!(
            e.contains("observation contract") && !e.contains("corrupt"),
            "{e}"
        );
        std::fs::write(&state_path, good).unwrap();
        let w = ck.join("weights.safetensors");
        let mut bytes = std::fs::read(&w).unwrap();
        let last = bytes.len() - 1;
        bytes[last] ^= 0x55;
        std::fs::write(&w, &bytes).unwrap();
        let e = format!("{:#}", prepare(&b, cfg(), &resume).unwrap_err());
        assert!(
            e.contains("corrupt") && e.contains("weights.safetensors"),
            "{e}"
        );
        let e = format!("{:#}", prepare(&b, cfg(), &Start::default()).unwrap_err());
        assert!(e.contains("already holds a run"), "{e}");
        let _ = std::fs::remove_dir_all(tmp("stopped-1000"));
        for d in [a, b, k, j, l] {
            let _ = std::fs::remove_dir_all(d);
        }
    }

    /// A run killed before its first checkpoint (its files written, the
    /// start's checkpoint not yet) is started again by a fresh run into the
    /// same folder, and `--resume` says so (issue 34: neither accepted it).
    #[test]
    fn a_run_killed_before_its_first_checkpoint_can_be_started_again() {
        let dir = tmp("killed-early");
        prepare(&dir, cfg(), &Start::default()).unwrap();
        std::fs::remove_dir_all(dir.join("checkpoints")).unwrap();
        let resume = Start {
            resume: true,
            ..Start::default()
        };
        let e = format!("{:#}", prepare(&dir, cfg(), &resume).unwrap_err());
        assert!(
            e.contains("no checkpoint to resume") && e.contains("start it"),
            "{e}"
        );
        prepare(&dir, cfg(), &Start::default()).unwrap();
        assert!(checkpoint::resolve(&dir).is_ok());
        let e = format!("{:#}", prepare(&dir, cfg(), &Start::default()).unwrap_err());
        assert!(e.contains("already holds a run"), "{e}");
        let _ = std::fs::remove_dir_all(dir);
    }

    /// `--init` with another network shape is refused with both shapes
    /// named; with the same shape it starts from the weights the source
    /// flew with (its int8 grid), in float.
    #[test]
    fn init_with_another_shape_is_refused() {
        let a = tmp("init-src");
        let mut c = cfg();
        c.total_steps = 2_000;
        c.qat_steps = 1_000;
        let mut t = prepare(&a, c.clone(), &Start::default()).unwrap();
        train(&mut t, &a, &Start::default(), |_, _| {}).unwrap();
        assert!(t.online.fake_quant.is_some());
        c.qat_steps = 0;
        let b = tmp("init-dst");
        let mut other = c.clone();
        other.hidden = vec![32, 16];
        let e = format!(
            "{:#}",
            prepare(
                &b,
                other,
                &Start {
                    init: Some(a.clone()),
                    ..Start::default()
                }
            )
            .unwrap_err()
        );
        assert!(e.contains("widths") && e.contains("32"), "{e}");
        assert!(!b.exists(), "nothing written for a refused --init");
        let ok = prepare(
            &b,
            c,
            &Start {
                init: Some(a.clone()),
                ..Start::default()
            },
        )
        .unwrap();
        assert_eq!(ok.online.params, t.online.snapped().params);
        assert_ne!(ok.online.params, t.online.params);
        assert!(ok.online.fake_quant.is_none() && ok.target.fake_quant.is_none());
        for d in [a, b] {
            let _ = std::fs::remove_dir_all(d);
        }
    }
}
