//! `tfdqn train`: learn a Q-network on a scenario, export it, evaluate the blob.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use trainer::config::Config;
use trainer::run::{self, Start};

use crate::cmd::{eval, export};
use crate::output;

/// Arguments of `tfdqn train`. Every config field can also be set with `--set FIELD=VALUE`
/// (see docs/training.md for the fields).
#[derive(clap::Args, Debug, Default)]
pub struct Args {
    /// Scenario to train on (name or TOML path).
    #[arg(long)]
    pub scenario: Option<String>,
    /// Starting point of the config: `default` (the measured defaults) or `paper` (the paper's settings).
    #[arg(long, default_value = "default")]
    pub preset: String,
    /// A TOML file of config fields laid over the preset.
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// Run folder (default `runs/<scenario>__<algo>__<seed>`); must not hold a run yet.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Start from the weights of an earlier run or checkpoint (fine-tuning).
    #[arg(long, value_name = "RUN_OR_CHECKPOINT")]
    pub init: Option<PathBuf>,
    /// Distil this trained run (or checkpoint) instead of learning from
    /// rewards; repeatable, the network learns the teachers' mean Q-values
    /// (config `teachers`, recorded as absolute paths).
    #[arg(long, value_name = "RUN_OR_CHECKPOINT")]
    pub teacher: Vec<PathBuf>,
    /// Continue the run in this folder from its latest checkpoint, with its own config.
    #[arg(long, value_name = "RUN")]
    pub resume: Option<PathBuf>,
    /// Master seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Environment steps to train for.
    #[arg(long, value_parser = crate::cmd::steps_parser())]
    pub steps: Option<u64>,
    /// Environments stepped together.
    #[arg(long)]
    pub n_envs: Option<usize>,
    /// Hidden widths, comma-separated (`64,64`).
    #[arg(long, value_delimiter = ',')]
    pub hidden: Option<Vec<usize>>,
    /// Learning rate at the start.
    #[arg(long)]
    pub lr: Option<f64>,
    /// Discount factor.
    #[arg(long)]
    pub gamma: Option<f64>,
    /// Double DQN (TF-DDQN): `true` or `false`.
    #[arg(long)]
    pub double: Option<bool>,
    /// Dueling head: `true` or `false`.
    #[arg(long)]
    pub dueling: Option<bool>,
    /// n-step returns.
    #[arg(long)]
    pub n_step: Option<usize>,
    /// Prioritized replay: `true` or `false`.
    #[arg(long)]
    pub prioritized: Option<bool>,
    /// TD loss: `squared` or `huber`.
    #[arg(long)]
    pub loss: Option<String>,
    /// What senses the target in training: `truth` (the scenario's
    /// `[sensor]`) or `camera` (the camera's frames through `--detector`,
    /// config `[camera]`; docs/camera.md). Training on the camera renders
    /// every tick's frame, several times slower.
    #[arg(long)]
    pub sensor: Option<String>,
    /// The detector blob `--sensor camera` trains on (default
    /// `policies/detector.tfdet`; recorded in the config as an absolute
    /// path).
    #[arg(long, value_name = "FILE.tfdet")]
    pub detector: Option<PathBuf>,
    /// Look-alike cars on the roads under `--sensor camera` (default: the
    /// scenario's `[camera] traffic`).
    #[arg(long)]
    pub traffic: Option<u32>,
    /// Any config field, `FIELD=VALUE` (VALUE in TOML syntax); repeatable.
    #[arg(long = "set", value_name = "FIELD=VALUE")]
    pub set: Vec<String>,
    /// Stop with a checkpoint after the round that passes this many steps (a planned interruption).
    #[arg(long, hide = true)]
    pub stop_after_steps: Option<u64>,
    /// Skip the export and evaluation at the end.
    #[arg(long)]
    pub no_export: bool,
    /// With `--resume`: continue from a checkpoint saved without its replay
    /// buffer (`save_replay = false`), knowing the run will not end where an
    /// uninterrupted one would.
    #[arg(long, requires = "resume")]
    pub inexact_resume: bool,
    /// Keep the blob even when int8 agreement is below 98 %.
    #[arg(long)]
    pub allow_low_agreement: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Lay `overlay` (a TOML table of config fields) over `cfg`; unknown fields are errors.
pub fn overlay(cfg: &Config, overlay: &toml::Table, origin: &str) -> anyhow::Result<Config> {
    let mut table = toml::Table::try_from(cfg).context("config to TOML")?;
    for (k, v) in overlay {
        // An optional field left unset is not in the table.
        if !table.contains_key(k) && !Config::OPTIONAL_FIELDS.contains(&k.as_str()) {
            bail!("{origin}: unknown config field `{k}` (see docs/training.md for the fields)");
        }
        table.insert(k.clone(), v.clone());
    }
    let text = toml::to_string(&table)?;
    let c: Config = toml::from_str(&text)
        .map_err(|e| anyhow::anyhow!("{origin}: bad config value: {}", e.message()))?;
    Ok(c)
}

/// The config the arguments ask for.
pub fn resolve_config(a: &Args) -> anyhow::Result<Config> {
    let mut cfg = Config::preset(&a.preset)?;
    if let Some(path) = &a.config {
        let text = base::input_file::read_to_string(path, trainer::config::MAX_CONFIG_BYTES)
            .context("--config")?;
        let mut t: toml::Table = toml::from_str(&text)
            .map_err(|e| anyhow::anyhow!("--config {}: {}", path.display(), e.message()))?;
        // A preset named in the file is where the file starts from, as
        // --preset would be: applied (or refused), never only recorded.
        if let Some(p) = t.remove("preset") {
            let origin = format!("--config {}", path.display());
            let name = p
                .as_str()
                .with_context(|| format!("{origin}: `preset` must be `default` or `paper`"))?;
            anyhow::ensure!(
                a.preset == "default" || a.preset == name,
                "{origin} starts from preset `{name}` but --preset asks for `{}`: give one",
                a.preset
            );
            cfg = Config::preset(name).with_context(|| origin.clone())?;
        }
        cfg = overlay(&cfg, &t, &format!("--config {}", path.display()))?;
    }
    for s in &a.set {
        let (k, v) = s
            .split_once('=')
            .with_context(|| format!("--set {s}: expected FIELD=VALUE"))?;
        let value: toml::Value = toml::from_str::<toml::Table>(&format!("v = {v}"))
            .ok()
            .and_then(|mut t| t.remove("v"))
            .unwrap_or_else(|| toml::Value::String(v.to_owned()));
        anyhow::ensure!(
            k.trim() != "preset",
            "--set {s}: the preset is where a config starts, not a field to lay over it: use --preset"
        );
        let mut t = toml::Table::new();
        t.insert(k.trim().to_owned(), value);
        cfg = overlay(&cfg, &t, &format!("--set {s}"))?;
    }
    if let Some(s) = &a.scenario {
        cfg.scenario.clone_from(s);
    }
    if !a.teacher.is_empty() {
        cfg.teachers = a
            .teacher
            .iter()
            .map(|p| {
                let abs = std::fs::canonicalize(p)
                    .with_context(|| format!("--teacher {}", p.display()))?;
                Ok(abs.to_string_lossy().into_owned())
            })
            .collect::<anyhow::Result<_>>()?;
    }
    macro_rules! take {
        ($($f:ident => $field:ident),*) => {$( if let Some(v) = &a.$f { cfg.$field = v.clone(); } )*};
    }
    take!(seed => seed, steps => total_steps, n_envs => n_envs, hidden => hidden, lr => lr, gamma => gamma,
          double => double, dueling => dueling, n_step => n_step, prioritized => prioritized);
    if a.steps.is_some() && a.set.iter().all(|s| !s.starts_with("lr_decay_steps")) {
        cfg.lr_decay_steps = cfg.total_steps;
    }
    if cfg.lr_floor > cfg.lr {
        cfg.lr_floor = cfg.lr;
    }
    cfg.camera = camera_sensing(a, cfg.camera.take())?;
    if let Some(l) = &a.loss {
        let mut t = toml::Table::new();
        t.insert("loss".into(), toml::Value::String(l.clone()));
        cfg = overlay(&cfg, &t, "--loss")?;
    }
    cfg.validate()?;
    world::Scenario::load(&cfg.scenario)?;
    Ok(cfg)
}

/// The run's camera sensor from `--sensor`, `--detector` and `--traffic`
/// over what the config gave (`given`).
fn camera_sensing(
    a: &Args,
    given: Option<trainer::config::CameraSensing>,
) -> anyhow::Result<Option<trainer::config::CameraSensing>> {
    let flags = a.detector.is_some() || a.traffic.is_some();
    match a.sensor.as_deref() {
        Some("truth") => {
            anyhow::ensure!(
                !flags,
                "--detector and --traffic set the camera: they need --sensor camera, not truth"
            );
            Ok(None)
        }
        Some("camera") | None => {
            if a.sensor.is_none() && given.is_none() {
                anyhow::ensure!(
                    !flags,
                    "--detector and --traffic set the camera: they need --sensor camera"
                );
                return Ok(None);
            }
            // A detector named here (or the default) is recorded as an
            // absolute path, as teachers are: `--resume` finds it again
            // from anywhere.
            let named = match (&a.detector, &given) {
                (Some(p), _) => Some(p.clone()),
                (None, None) => Some(PathBuf::from("policies/detector.tfdet")),
                (None, Some(_)) => None,
            };
            let detector = match named {
                Some(p) => std::fs::canonicalize(&p)
                    .with_context(|| format!("--detector {}", p.display()))?
                    .to_string_lossy()
                    .into_owned(),
                None => given
                    .as_ref()
                    .map(|c| c.detector.clone())
                    .unwrap_or_default(),
            };
            Ok(Some(trainer::config::CameraSensing {
                detector,
                traffic: a.traffic.or(given.and_then(|c| c.traffic)),
            }))
        }
        Some(other) => bail!("--sensor {other}: one of `truth` or `camera`"),
    }
}

/// What a finished `train` produced.
pub struct Trained {
    /// The run folder.
    pub dir: PathBuf,
    /// Wall time of the training itself, seconds.
    pub train_s: f64,
    /// Environment steps.
    pub env_steps: u64,
    /// The blob, if exported.
    pub blob: Option<PathBuf>,
    /// Its evaluation, if exported.
    pub eval: Option<eval::Evaluation>,
}

/// Start the `tracing` subscriber once (`RUST_LOG` picks the level; warnings by default).
pub fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

/// Train as the arguments say; export and evaluate unless `no_export`.
pub fn train(a: &Args) -> anyhow::Result<Trained> {
    init_tracing();
    // One learner thread: the gemm calls are too small to gain from two (docs/training.md).
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        std::env::set_var("RAYON_NUM_THREADS", "1");
    }
    let (dir, start, cfg) = if let Some(dir) = &a.resume {
        // Every flag that would change the config, named when given.
        let given: Vec<&str> = [
            ("--scenario", a.scenario.is_some()),
            ("--preset", a.preset != "default"),
            ("--config", a.config.is_some()),
            ("--set", !a.set.is_empty()),
            ("--init", a.init.is_some()),
            ("--teacher", !a.teacher.is_empty()),
            ("--steps", a.steps.is_some()),
            ("--seed", a.seed.is_some()),
            ("--n-envs", a.n_envs.is_some()),
            ("--hidden", a.hidden.is_some()),
            ("--lr", a.lr.is_some()),
            ("--gamma", a.gamma.is_some()),
            ("--double", a.double.is_some()),
            ("--dueling", a.dueling.is_some()),
            ("--n-step", a.n_step.is_some()),
            ("--prioritized", a.prioritized.is_some()),
            ("--loss", a.loss.is_some()),
            ("--sensor", a.sensor.is_some()),
            ("--detector", a.detector.is_some()),
            ("--traffic", a.traffic.is_some()),
        ]
        .into_iter()
        .filter_map(|(flag, on)| on.then_some(flag))
        .collect();
        if !given.is_empty() {
            bail!(
                "--resume continues a run with its own config.toml, which {} would change: drop {} (or start a new run with --out)",
                given.join(", "),
                if given.len() == 1 { "it" } else { "them" }
            );
        }
        let cfg = run::read_config(dir)?;
        (
            dir.clone(),
            Start {
                resume: true,
                init: None,
                stop_after_steps: a.stop_after_steps,
                inexact_resume: a.inexact_resume,
            },
            cfg,
        )
    } else {
        let cfg = resolve_config(a)?;
        let dir = a
            .out
            .clone()
            .unwrap_or_else(|| Path::new("runs").join(cfg.run_name()));
        (
            dir,
            Start {
                resume: false,
                init: a.init.clone(),
                stop_after_steps: a.stop_after_steps,
                inexact_resume: false,
            },
            cfg,
        )
    };
    // Held until this function returns, the export included.
    let mut lock = run::RunLock::acquire(&dir)?;
    let mut t = run::prepare(&dir, cfg, &start)?;
    lock.keep();
    if !start.resume {
        let cmdline: Vec<String> = std::env::args().collect();
        output::write_atomic(
            &dir.join("command.txt"),
            (shell_words(&cmdline) + "\n").as_bytes(),
        )?;
    }
    let bar = output::progress(
        t.cfg.total_steps,
        a.quiet,
        &format!("train {}", t.cfg.run_name()),
    );
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix} [{bar:25}] {pos}/{len} steps ({per_sec}, eta {eta}) {msg}",
        )
        .expect("a valid template")
        .progress_chars("=> "),
    );
    bar.set_prefix(format!("train {}", t.cfg.run_name()));
    bar.set_position(t.env_steps);
    let t0 = std::time::Instant::now();
    let steps0 = t.env_steps;
    run::train(&mut t, &dir, &start, |t, rows| {
        let vis =
            rows.iter().map(|r| f64::from(r.visible_steps)).sum::<f64>() / rows.len().max(1) as f64;
        let loss = rows
            .first()
            .and_then(|r| r.loss)
            .map_or("-".into(), |l| format!("{l:.3e}"));
        bar.set_position(t.env_steps.min(t.cfg.total_steps));
        bar.set_message(format!(
            "ep {} eps {:.3} visible {:.1} loss {loss}",
            t.episodes, rows[0].epsilon, vis
        ));
        if a.quiet && t.episodes % (t.cfg.n_envs as u64 * 25) == 0 {
            tracing::info!(
                episodes = t.episodes,
                env_steps = t.env_steps,
                visible = vis,
                "progress"
            );
        }
    })?;
    bar.finish_and_clear();
    let train_s = t0.elapsed().as_secs_f64();
    let env_steps = t.env_steps;
    let config = t.cfg.clone();
    eprintln!(
        "trained {} to {} env steps in {:.1} s ({:.0} steps/s) -> {}",
        config.run_name(),
        env_steps,
        train_s,
        (env_steps - steps0) as f64 / train_s.max(1e-9),
        dir.display()
    );
    if a.stop_after_steps.is_some_and(|s| env_steps >= s) && env_steps < config.total_steps
        || a.no_export
    {
        return Ok(Trained {
            dir,
            train_s,
            env_steps,
            blob: None,
            eval: None,
        });
    }
    let blob = dir.join("policy.tfdqn");
    export::export(
        &dir,
        &blob,
        &dir.join("export.json"),
        None,
        None,
        a.allow_low_agreement,
    )?;
    // The blob flies as the firmware flies it, with the sweep, however it
    // trained, on the sensor it trained on.
    let sensor = match &config.camera {
        Some(c) => ::eval::policies::Sensor::camera(Path::new(&c.detector), c.traffic)?,
        None => ::eval::policies::Sensor::Truth,
    };
    let e = eval::evaluate_with(
        world::Scenario::load(&config.scenario)?,
        &blob.display().to_string(),
        config.eval_episodes,
        0,
        a.quiet,
        ::eval::policies::Flight {
            sensor,
            ..Default::default()
        },
        false,
        crate::cmd::default_jobs(),
    )?;
    output::write_json(&dir.join("eval.json").display().to_string(), &e.to_json())?;
    Ok(Trained {
        dir,
        train_s,
        env_steps,
        blob: Some(blob),
        eval: Some(e),
    })
}

/// A command line quoted for a POSIX shell.
pub fn shell_words(args: &[String]) -> String {
    args.iter()
        .map(|a| {
            if !a.is_empty()
                && a.chars()
                    .all(|c| c.is_ascii_alphanumeric() || "-_./=,:".contains(c))
            {
                a.clone()
            } else {
                format!("'{}'", a.replace('\'', "'\\''"))
            }
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// Run `tfdqn train`.
pub fn run(a: &Args) -> anyhow::Result<()> {
    let t = train(a)?;
    if let Some(e) = &t.eval {
        crate::out!("{}", e.table())?;
        crate::outln!("run folder: {}", t.dir.display())?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with_config(preset: &str, text: &str) -> anyhow::Result<Config> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.toml");
        std::fs::write(&path, text).unwrap();
        resolve_config(&Args {
            preset: preset.into(),
            config: Some(path),
            ..Args::default()
        })
    }

    /// `preset` in a config file is applied as --preset would be, and a
    /// preset that does not exist, or one that contradicts --preset, is
    /// refused by name (issue 34: it was recorded and not applied, and
    /// `preset = "bogus"` was accepted).
    #[test]
    fn a_preset_in_a_config_file_is_applied_or_refused() {
        let paper = with_config("default", "preset = \"paper\"\nseed = 7\n").unwrap();
        assert_eq!(
            paper,
            Config {
                seed: 7,
                ..Config::paper_preset()
            }
        );
        let err = with_config("default", "preset = \"bogus\"\n").unwrap_err();
        assert!(
            format!("{err:#}").contains("unknown preset `bogus`"),
            "{err:#}"
        );
        let err = with_config("paper", "preset = \"default\"\n").unwrap_err();
        assert!(format!("{err:#}").contains("give one"), "{err:#}");
        let err = with_config("default", "preset = 3\n").unwrap_err();
        assert!(format!("{err:#}").contains("`preset` must be"), "{err:#}");
        let set = resolve_config(&Args {
            preset: "default".into(),
            set: vec!["preset=\"paper\"".into()],
            ..Args::default()
        })
        .unwrap_err();
        assert!(format!("{set:#}").contains("use --preset"), "{set:#}");
    }
}
