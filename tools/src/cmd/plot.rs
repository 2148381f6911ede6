//! `tfdqn plot`: the paper's training curves and trajectory plots, as PNG or SVG.

use std::path::PathBuf;

use crate::output;
use crate::viz::curves::{default_window, Curves};
use crate::viz::trajectory::Trajectory;
use crate::viz::{self, metrics_csv, ImageFormat};

use super::replay::EpisodeArgs;

/// The plots.
#[derive(clap::Subcommand, Debug)]
pub enum Command {
    /// Training curves of one or more runs: avg distance, visible steps and reward per episode, with epsilon.
    Curves(CurvesArgs),
    /// An episode's top view, 3D view and altitude over time (the paper's figures 7 to 9).
    Trajectory(TrajectoryArgs),
}

/// Arguments of `tfdqn plot curves`.
#[derive(clap::Args, Debug)]
pub struct CurvesArgs {
    /// Run directories (each holding `metrics.csv`) or `metrics.csv` files; several are overlaid.
    #[arg(required = true, value_name = "RUN")]
    pub runs: Vec<PathBuf>,
    /// The picture to write: `.png` or `.svg`.
    #[arg(long, value_name = "FILE.png|FILE.svg", default_value = "curves.png")]
    pub out: PathBuf,
    /// Smoothing window in episodes (trailing mean); default: a 25th of the longest run, 5 to 200.
    #[arg(long, value_name = "EPISODES")]
    pub smooth: Option<usize>,
}

/// Arguments of `tfdqn plot trajectory`.
#[derive(clap::Args, Debug)]
pub struct TrajectoryArgs {
    #[command(flatten)]
    pub episode: EpisodeArgs,
    /// The picture to write: `.png` or `.svg`.
    #[arg(
        long,
        value_name = "FILE.png|FILE.svg",
        default_value = "trajectory.png"
    )]
    pub out: PathBuf,
}

/// Run `tfdqn plot ...`.
pub fn run(command: &Command) -> anyhow::Result<()> {
    match command {
        Command::Curves(a) => curves(a),
        Command::Trajectory(a) => trajectory(a),
    }
}

fn curves(args: &CurvesArgs) -> anyhow::Result<()> {
    let format = ImageFormat::from_path(&args.out)?;
    viz::check_out_dir(&args.out)?;
    anyhow::ensure!(
        args.smooth != Some(0),
        "--smooth must be at least 1 episode"
    );
    let runs = args
        .runs
        .iter()
        .map(|p| metrics_csv::load_run(p))
        .collect::<anyhow::Result<Vec<_>>>()?;
    for run in runs.iter().filter(|r| r.skipped_partial_line) {
        eprintln!(
            "note: {}: skipped a half-written last line (is the trainer still running?)",
            run.path.display()
        );
    }
    let longest = runs.iter().map(|r| r.rows.len()).max().unwrap_or(1);
    let window = args.smooth.unwrap_or_else(|| default_window(longest));
    let bytes = viz::render(
        &Curves {
            runs: &runs,
            window,
        },
        format,
    )?;
    output::write_atomic(&args.out, &bytes)?;
    let episodes: Vec<String> = runs
        .iter()
        .map(|r| format!("{} ({} episodes)", r.name, r.rows.len()))
        .collect();
    crate::outln!("wrote {}: {}", args.out.display(), episodes.join(", "))?;
    Ok(())
}

fn trajectory(args: &TrajectoryArgs) -> anyhow::Result<()> {
    let format = ImageFormat::from_path(&args.out)?;
    viz::check_out_dir(&args.out)?;
    let log = args.episode.episode()?;
    let bytes = viz::render(&Trajectory { log: &log }, format)?;
    output::write_atomic(&args.out, &bytes)?;
    crate::outln!("{}", viz::wrote_episode(&args.out, &log))?;
    Ok(())
}
