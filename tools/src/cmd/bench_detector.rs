//! `tfdqn bench detector`: a detector blob on held-out frames, scored like
//! a detector (recall of the target, precision, false alarms a frame), by
//! whether the target is in view.

use std::path::PathBuf;

use runtime::detector::Detector;
use serde_json::json;
use trainer::detector::{self as det, FrameOptions};
use world::Scenario;

use crate::output;

/// Arguments of `tfdqn bench detector`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The detector blob.
    #[arg(
        long,
        default_value = "policies/detector.tfdet",
        value_name = "FILE.tfdet"
    )]
    pub detector: PathBuf,
    /// The scenario whose evaluation episodes give the frames.
    #[arg(long)]
    pub scenario: String,
    /// Frames to judge.
    #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u64).range(1..=200_000))]
    pub frames: u64,
    /// Seed of the episodes (the evaluation stream's, as `tfdqn eval --seed`).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Look-alike cars on the roads.
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u32).range(0..=world::camera::MAX_TRAFFIC as i64))]
    pub traffic: u32,
    /// Ticks between frames.
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub every: u32,
    /// Write the figures as JSON to FILE, or to standard output with `-`.
    #[arg(long, value_name = "FILE|-")]
    pub json: Option<String>,
}

/// Run `tfdqn bench detector`.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let bytes = eval::policies::read_detector_file(&args.detector)?;
    let detector =
        Detector::load(&bytes).map_err(|e| anyhow::anyhow!("{}: {e}", args.detector.display()))?;
    let scenario = Scenario::load(&args.scenario)?;
    let options = FrameOptions {
        every: args.every,
        traffic: (args.traffic, args.traffic),
        random_share: 0.3,
        eval_stream: true,
        drawn_poses: false,
        look_per_frame: false,
    };
    let frames = det::collect_frames(
        std::slice::from_ref(&scenario),
        args.frames as usize,
        args.seed,
        &options,
    );
    // Each frame detected and judged once; the totals, and the same by
    // the footprint's side (the altitude) in bands of 10 m.
    let mut score = det::DetectorScore::default();
    let mut bands: std::collections::BTreeMap<u32, det::DetectorScore> = Default::default();
    for (f, s) in frames.iter().zip(det::score_each(&detector, &frames)?) {
        score += s;
        *bands.entry((f.footprint_m / 10.0) as u32).or_default() += s;
    }
    let by_footprint: Vec<_> = bands
        .iter()
        .map(|(band, s)| {
            json!({
                "footprint_m": [band * 10, band * 10 + 10],
                "frames": s.frames,
                "frames_in_view": s.frames_in_view,
                "recall": s.recall(),
                "precision": s.precision(),
                "false_alarms_per_frame": s.false_alarms_per_frame(),
            })
        })
        .collect();
    let out_of_view = score.frames - score.frames_in_view;
    let v = json!({
        "bench": "detector",
        "detector": args.detector.display().to_string(),
        "scenario": scenario.name,
        "seed": args.seed,
        "traffic": args.traffic,
        "every": args.every,
        "frames": score.frames,
        "frames_in_view": score.frames_in_view,
        "frames_out_of_view": out_of_view,
        "recall": score.recall(),
        "recall_whole": score.recall_whole(),
        "precision": score.precision(),
        "false_alarms_per_frame": score.false_alarms_per_frame(),
        "traffic_detections_per_frame": score.on_traffic as f64 / score.frames.max(1) as f64,
        "counts": score,
        "by_footprint": by_footprint,
    });
    let table = || {
        format!(
            "bench detector on {} ({} frames, traffic {}, seed {}): in view ({} frames) recall {:.4}; \
             out of view ({out_of_view} frames) {:.4} false alarms a frame; precision {:.4} over {} detections ({} on traffic)",
            scenario.name,
            score.frames,
            args.traffic,
            args.seed,
            score.frames_in_view,
            score.recall(),
            score.false_alarms_per_frame(),
            score.precision(),
            score.detections,
            score.on_traffic,
        )
    };
    output::table_and_json(args.json.as_deref(), table, &v)
}
