//! `tfdqn train-detector`: the camera's car detector, trained on frames
//! the world renders, exported as an int8 `.tfdet` blob.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context as _;
use runtime::detector::format::DetectorMetadata;
use runtime::detector::Detector;
use serde_json::json;
use trainer::detector::{self as det, FrameOptions, TrainSettings};
use world::rng::derive_seed;
use world::Scenario;

use crate::output;

/// Arguments of `tfdqn train-detector`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Scenarios whose episodes give the frames, in turn (repeat the flag).
    #[arg(long = "scenario", default_values_t = ["city-family".to_string(), "random-n5".to_string(), "helsinki-windows".to_string()])]
    pub scenarios: Vec<String>,
    /// Training frames (the defaults are the shipped detector's recipe).
    #[arg(long, default_value_t = 60_000, value_parser = clap::value_parser!(u64).range(16..=200_000))]
    pub frames: u64,
    /// Validation frames, from episodes of their own (they pick the threshold).
    #[arg(long, default_value_t = 1500, value_parser = clap::value_parser!(u64).range(16..=50_000))]
    pub validation_frames: u64,
    /// Gradient steps.
    #[arg(long, default_value_t = 40_000, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    pub steps: u64,
    /// Frames a gradient step.
    #[arg(long, default_value_t = 16, value_parser = clap::value_parser!(u64).range(1..=256))]
    pub batch: u64,
    /// Adam's learning rate (it falls linearly to a tenth over the run).
    #[arg(long, default_value_t = 3e-3)]
    pub lr: f32,
    /// Look-alike cars on the roads, drawn per episode from 0 to this.
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u32).range(0..=world::camera::MAX_TRAFFIC as i64))]
    pub traffic_max: u32,
    /// Ticks between frames.
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub every: u32,
    /// Ground metres a network pixel (frames are resampled to it).
    #[arg(long, default_value_t = 0.5)]
    pub gsd: f32,
    /// Seed of the episodes, the weights and the batches.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The blob to write; it must not exist yet.
    #[arg(long, value_name = "FILE.tfdet")]
    pub out: PathBuf,
    /// Also write the run's figures as JSON to FILE, or to standard output with `-`.
    #[arg(long, value_name = "FILE|-")]
    pub json: Option<String>,
}

/// Run `tfdqn train-detector`.
pub fn run(args: &Args) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.lr.is_finite() && args.lr > 0.0 && args.lr < 1.0,
        "--lr {} is not a learning rate in (0, 1)",
        args.lr
    );
    anyhow::ensure!(
        args.gsd.is_finite() && args.gsd >= 0.05 && args.gsd <= 10.0,
        "--gsd {} m is outside 0.05-10 m a pixel",
        args.gsd
    );
    anyhow::ensure!(
        !args.out.exists(),
        "{} already exists: give another --out",
        args.out.display()
    );
    let scenarios = args
        .scenarios
        .iter()
        .map(|s| Scenario::load(s))
        .collect::<Result<Vec<_>, _>>()?;
    let max_side = scenarios
        .iter()
        .map(|s| s.camera.pixels as usize)
        .max()
        .unwrap_or(96);
    let start = Instant::now();
    let options = FrameOptions {
        every: args.every,
        traffic: (0, args.traffic_max),
        random_share: 0.3,
        eval_stream: false,
        drawn_poses: true,
        look_per_frame: true,
    };
    let frames = det::collect_frames(&scenarios, args.frames as usize, args.seed, &options);
    let n_frames = frames.len();
    // Validation keeps each episode's look, as the flights the threshold
    // serves do.
    let validation = det::collect_frames(
        &scenarios,
        args.validation_frames as usize,
        derive_seed(args.seed, 1),
        &FrameOptions {
            look_per_frame: false,
            ..options
        },
    );
    let rendered_s = start.elapsed().as_secs_f64();
    let mut net = det::new_detector(args.gsd, max_side, args.seed);
    // The samples alone are kept: the frames would double the memory.
    let samples: Vec<det::Sample> = frames.into_iter().map(|f| det::sample(&net, &f)).collect();
    let settings = TrainSettings {
        steps: args.steps as usize,
        batch: args.batch as usize,
        lr: args.lr,
        pos_weight: 4.0,
        seed: args.seed,
    };
    let log = det::train(&mut net, &samples, &settings);
    let trained_s = start.elapsed().as_secs_f64() - rendered_s;
    let name = scenarios
        .iter()
        .map(|s| s.name.as_str())
        .collect::<Vec<_>>()
        .join("+");
    let tool = format!("tfdqn {}", env!("CARGO_PKG_VERSION"));
    let metadata = DetectorMetadata {
        scenario: &name,
        frames: u32::try_from(n_frames).unwrap_or(u32::MAX),
        tool_version: &tool,
    };
    // Calibrate on a spread of the training frames (every side occurs).
    let calibration: Vec<det::Sample> = samples
        .iter()
        .step_by(samples.len().div_ceil(300))
        .cloned()
        .collect();
    let (bytes, exported) = det::export(&net, &calibration, &validation, metadata)?;
    let (threshold, score, float_score) =
        (exported.threshold, exported.score, exported.float_score);
    output::write_atomic(&args.out, &bytes)
        .with_context(|| format!("writing {}", args.out.display()))?;
    let loaded = Detector::load(&bytes).map_err(|e| anyhow::anyhow!("{e}"))?;
    let v = json!({
        "command": "train-detector",
        "scenarios": args.scenarios,
        "frames": n_frames,
        "validation_frames": validation.len(),
        "steps": args.steps,
        "batch": args.batch,
        "seed": args.seed,
        "gsd_m": args.gsd,
        "max_side": max_side,
        "loss": log.loss,
        "threshold": threshold,
        "validation": {
            "recall": score.recall(),
            "recall_whole": score.recall_whole(),
            "precision": score.precision(),
            "false_alarms_per_frame": score.false_alarms_per_frame(),
            "score": score,
        },
        "float_validation": {
            "recall": float_score.recall(),
            "precision": float_score.precision(),
            "false_alarms_per_frame": float_score.false_alarms_per_frame(),
        },
        "blob_bytes": bytes.len(),
        "scratch_bytes": loaded.scratch_len(),
        "macs_at_max_side": loaded.macs(max_side),
        "render_seconds": rendered_s,
        "train_seconds": trained_s,
    });
    let table = || {
        format!(
            "trained a detector on {} frames of {name} ({} steps, {:.0} s rendering, {:.0} s training)\n\
             validation ({} frames, threshold {threshold}): recall {:.4}, precision {:.4}, false alarms a frame out of view {:.4} (float network: recall {:.4})\n\
             wrote {} ({} bytes, {} bytes of scratch, {} MACs a {max_side}-pixel frame)",
            n_frames,
            args.steps,
            rendered_s,
            trained_s,
            validation.len(),
            score.recall(),
            score.precision(),
            score.false_alarms_per_frame(),
            float_score.recall(),
            args.out.display(),
            bytes.len(),
            loaded.scratch_len(),
            loaded.macs(max_side),
        )
    };
    output::table_and_json(args.json.as_deref(), table, &v)
}
