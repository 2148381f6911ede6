//! `tfdqn`: train, evaluate, inspect and fly TF-DQN tracking policies.
//!
//! One binary, one subcommand per job. Each subcommand lives in its own file
//! under `cmd/`; shared pieces (policy lookup, output files, tables) have
//! their own modules.

mod cmd;
mod docs;
mod output;
mod viz;

// `crate::policies`: the policy arguments, shared with the Python package.
use eval::policies;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// TF-DQN UAV target tracking: world model, trainer, integer runtime and SITL.
#[derive(Parser, Debug)]
#[command(name = "tfdqn", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Evaluate the baselines (and any shipped policies) on paper-n3 and say what comes next.
    Demo(cmd::demo::Args),
    /// Evaluate a policy on a scenario: the paper's metrics with 95 % intervals.
    Eval(cmd::eval::Args),
    /// List the shipped scenarios.
    Scenarios(cmd::scenarios::Args),
    /// Print a policy blob's header, layers, quantisation and CRC.
    Inspect(cmd::inspect::Args),
    /// Train a Q-network on a scenario (from scratch, `--init` to fine-tune, `--resume` to continue), export and evaluate it.
    Train(Box<cmd::train::Args>),
    /// Export a run or checkpoint to a flash-ready int8 `.tfdqn` blob, with its agreement report.
    Export(cmd::export::Args),
    /// Train and evaluate all six rows of the paper's Table II; write table.md and table.json.
    Reproduce(cmd::reproduce::Args),
    /// Benchmarks that print figures.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// MAVLink SITL: the runtime flying the simulated vehicle over UDP (vehicle, firmware, or both).
    #[command(subcommand)]
    Sitl(cmd::sitl::Command),
    /// Training curves and trajectory plots, as PNG or SVG.
    #[command(subcommand)]
    Plot(cmd::plot::Command),
    /// A window of an OpenStreetMap extract (`.osm.pbf`) as a scenario: its drivable roads and its buildings as polygons with heights.
    #[command(name = "import-osm")]
    ImportOsm(cmd::import_osm::Args),
    /// Write one self-contained HTML page that plays an episode.
    Replay(cmd::replay::Args),
    /// The downward camera's frames of one episode as PNG, with labels.csv (what each shows).
    Render(cmd::render::Args),
    /// Train the camera's int8 car detector on rendered frames and export it as a `.tfdet` blob.
    #[command(name = "train-detector")]
    TrainDetector(cmd::train_detector::Args),
    /// Recipes x seeds as Ray tasks on this machine or a cluster, with the field's statistics (the Python package's `tfdqn-sweep`).
    Sweep(cmd::sweep::Args),
    /// Check (`--check`) or rewrite (`--write`) the docs' figures from the JSON files that measured them.
    Docs(cmd::docs::Args),
}

#[derive(Subcommand, Debug)]
enum BenchCommand {
    /// Environment steps per second on one core (reset, step, reward, visibility, sense).
    World(cmd::bench_world::Args),
    /// Integer-inference decisions per second and MACs per decision for the default network.
    Runtime(cmd::bench_runtime::Args),
    /// Lockstep SITL ticks per second over loopback UDP (vehicle, MAVLink, firmware, decision).
    Sitl(cmd::bench_sitl::Args),
    /// Training throughput: environment steps per second with learning on, default config.
    Train(cmd::bench_train::Args),
    /// A recipe's blobs (one per training seed, sweep on its grid and steered by the belief), greedy, lookahead, the belief planner and the oracle on every shipped scenario's held-out episodes.
    Generalise(cmd::bench_generalise::Args),
    /// Blobs with and without their lost-target sweep on the same held-out episodes: the network alone's gap, paired episode by episode.
    Sweep(cmd::bench_sweep::Args),
    /// The belief planner's wall time per decision on one core at a budget, beside the oracle on the same episodes.
    Planner(cmd::bench_planner::Args),
    /// A detector blob on held-out rendered frames: recall, precision and false alarms a frame.
    Detector(cmd::bench_detector::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Demo(a) => cmd::demo::run(a),
        Command::Eval(a) => cmd::eval::run(a),
        Command::Scenarios(a) => cmd::scenarios::run(a),
        Command::Inspect(a) => cmd::inspect::run(a),
        Command::Bench(BenchCommand::World(a)) => cmd::bench_world::run(a),
        Command::Bench(BenchCommand::Runtime(a)) => cmd::bench_runtime::run(a),
        Command::Bench(BenchCommand::Sitl(a)) => cmd::bench_sitl::run(a),
        Command::Sitl(c) => cmd::sitl::run(c),
        Command::Train(a) => cmd::train::run(a),
        Command::Export(a) => cmd::export::run(a),
        Command::Reproduce(a) => cmd::reproduce::run(a),
        Command::Bench(BenchCommand::Train(a)) => cmd::bench_train::run(a),
        Command::Bench(BenchCommand::Generalise(a)) => cmd::bench_generalise::run(a),
        Command::Bench(BenchCommand::Sweep(a)) => cmd::bench_sweep::run(a),
        Command::Bench(BenchCommand::Planner(a)) => cmd::bench_planner::run(a),
        Command::Plot(p) => cmd::plot::run(p),
        Command::Replay(a) => cmd::replay::run(a),
        Command::Render(a) => cmd::render::run(a),
        Command::TrainDetector(a) => cmd::train_detector::run(a),
        Command::Bench(BenchCommand::Detector(a)) => cmd::bench_detector::run(a),
        Command::ImportOsm(a) => cmd::import_osm::run(a),
        Command::Docs(a) => cmd::docs::run(a),
        // The runner's own exit status, which says more than success or not.
        Command::Sweep(a) => match cmd::sweep::run(a) {
            Ok(status) => return status,
            Err(e) => Err(e),
        },
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // The reader of our standard output has gone: nothing left to say.
        Err(e) if output::is_broken_pipe(&e) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
