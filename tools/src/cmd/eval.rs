//! `tfdqn eval`: the paper's metrics for one policy on one scenario.

use world::Scenario;

use crate::output;
use crate::policies;

/// Arguments of `tfdqn eval`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// A shipped scenario name (see `tfdqn scenarios`) or a path to a TOML file.
    #[arg(long)]
    pub scenario: String,
    /// `random`, `greedy`, `lookahead`, `belief` (the causal ceiling: a
    /// planner over a road-map belief), `oracle` (the clairvoyant ceiling),
    /// or a path to a `.tfdqn` policy blob.
    #[arg(long)]
    pub policy: String,
    /// Number of evaluation episodes.
    #[arg(long, default_value_t = 100, value_parser = crate::cmd::episodes_parser())]
    pub episodes: u64,
    /// Seed; episode seeds derive from it, disjoint from training seeds.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Also write the results as JSON to FILE, or to standard output with `-`.
    #[arg(long, value_name = "FILE|-")]
    pub json: Option<String>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Fly a `.tfdqn` policy without the runtime's lost-target sweep (for
    /// comparison, or for a run trained with `sweep = false`).
    #[arg(long)]
    pub no_sweep: bool,
    /// Fly a `.tfdqn` policy's sweep to where a road-map belief of the
    /// target puts it (`runtime::belief`), instead of along its grid, as
    /// the firmware does with a road map (`sitl run --belief-sweep`).
    #[arg(long, conflicts_with = "no_sweep")]
    pub belief_sweep: bool,
    /// Fly a `.tfdqn` policy on a vehicle other than the one it was trained
    /// for (another move length, height levels, footprint or camera angle),
    /// with a warning; recorded as `envelope.forced` in the JSON.
    #[arg(long)]
    pub force: bool,
    /// Episodes flown at once, on as many threads (default: every core);
    /// the results are the same, bit for bit, for every N.
    #[arg(long, short = 'j', value_name = "N", value_parser = crate::cmd::jobs_parser())]
    pub jobs: Option<usize>,
    /// How the UAV flies between decisions: `discrete` (the paper's hop),
    /// `multicopter` (PX4's limits) or `windy` (the same in wind, with a
    /// position-estimate error and a late camera); default: the scenario's
    /// own `[dynamics]` (see docs/scenarios.md).
    #[arg(long, value_name = "MODEL", value_parser = crate::cmd::dynamics_parser())]
    pub dynamics: Option<String>,
    /// The decision period `--dynamics` flies, milliseconds (default: the
    /// scenario's own, 100 for the hop); `bench generalise --dynamics`
    /// records the one each of its rows flew as `tick_ms`, so a row can be
    /// flown again here.
    #[arg(long, value_name = "MS", requires = "dynamics",
          value_parser = clap::value_parser!(u32).range(1..=60_000))]
    pub tick_ms: Option<u32>,
    #[command(flatten)]
    pub sensor: SensorArgs,
    /// The belief planner's budget per decision (`--policy belief` only).
    #[command(flatten)]
    pub planner: PlannerArgs,
}

/// What senses the target (`--sensor`, `--detector`, `--traffic`): the
/// flags `eval` and `sitl run` share.
#[derive(clap::Args, Debug, Clone)]
pub struct SensorArgs {
    /// What senses the target: `truth` (the scenario's `[sensor]`; in SITL
    /// the camera's LANDING_TARGET reports the world's detection) or
    /// `camera` (the camera's frames through `--detector`, with look-alike
    /// traffic; docs/camera.md; in SITL the frames go over MAVLink's image
    /// transmission protocol and the firmware detects, with the road map
    /// flashed for the association: `eval --sensor camera --belief-sweep`
    /// flies the same episodes).
    #[arg(long, default_value = "truth", value_parser = ["truth", "camera"])]
    pub sensor: String,
    /// The detector blob `--sensor camera` flies.
    #[arg(
        long,
        default_value = "policies/detector.tfdet",
        value_name = "FILE.tfdet"
    )]
    pub detector: std::path::PathBuf,
    /// Look-alike cars on the roads under `--sensor camera` (default: the
    /// scenario's `[camera] traffic`).
    #[arg(long, value_parser = clap::value_parser!(u32).range(0..=world::camera::MAX_TRAFFIC as i64))]
    pub traffic: Option<u32>,
}

impl SensorArgs {
    /// The sensor these flags name, the detector read and checked;
    /// `--traffic` without `--sensor camera` is refused.
    pub fn sensor(&self) -> anyhow::Result<policies::Sensor> {
        if self.sensor == "camera" {
            return policies::Sensor::camera(&self.detector, self.traffic);
        }
        anyhow::ensure!(
            self.traffic.is_none(),
            "--traffic puts look-alike cars in the camera's frames: it needs --sensor camera"
        );
        Ok(policies::Sensor::Truth)
    }
}

/// `--policy belief`'s budget per decision (perception::PlannerConfig).
#[derive(clap::Args, Debug)]
pub struct PlannerArgs {
    /// Sampled futures of the target each candidate flight is scored against.
    #[arg(long, value_name = "N", default_value_t = perception::PlannerConfig::default().hypotheses as u32,
          value_parser = clap::value_parser!(u32).range(1..=perception::planner::MAX_HYPOTHESES as i64))]
    pub planner_hypotheses: u32,
    /// Ticks each candidate flight looks ahead.
    #[arg(long, value_name = "TICKS", default_value_t = perception::PlannerConfig::default().horizon,
          value_parser = clap::value_parser!(u32).range(1..=200))]
    pub planner_horizon: u32,
    /// Sampled futures chased by a candidate flight of their own.
    #[arg(long, value_name = "N", default_value_t = perception::PlannerConfig::default().chases as u32,
          value_parser = clap::value_parser!(u32).range(1..=64))]
    pub planner_chases: u32,
}

impl PlannerArgs {
    /// The budget these flags give.
    pub fn config(&self) -> perception::PlannerConfig {
        perception::PlannerConfig {
            hypotheses: self.planner_hypotheses as usize,
            horizon: self.planner_horizon,
            chases: self.planner_chases as usize,
        }
    }
}

pub use ::eval::Evaluation;

/// Evaluate a policy argument on a scenario argument, on every core.
pub fn evaluate(
    scenario_arg: &str,
    policy_arg: &str,
    episodes: u64,
    seed: u64,
    quiet: bool,
) -> anyhow::Result<Evaluation> {
    let jobs = crate::cmd::default_jobs();
    evaluate_with(
        Scenario::load(scenario_arg)?,
        policy_arg,
        episodes,
        seed,
        quiet,
        policies::Flight::default(),
        false,
        jobs,
    )
}

/// [`::eval::evaluate_with`] behind a progress bar (none if `quiet`).
#[allow(clippy::too_many_arguments, reason = "one per `eval` flag")]
pub fn evaluate_with(
    scenario: Scenario,
    policy_arg: &str,
    episodes: u64,
    seed: u64,
    quiet: bool,
    flight: policies::Flight,
    force: bool,
    jobs: usize,
) -> anyhow::Result<Evaluation> {
    let bar = output::progress(
        episodes,
        quiet,
        &format!("eval {policy_arg} on {}", scenario.name),
    );
    let e = ::eval::evaluate_with(
        scenario,
        policy_arg,
        episodes,
        seed,
        flight,
        force,
        jobs,
        &|k| bar.set_position(k),
    );
    bar.finish_and_clear();
    e
}

/// Run `tfdqn eval`.
pub fn run(args: &Args) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.policy == "belief" || args.planner.config() == perception::PlannerConfig::default(),
        "--planner-hypotheses, --planner-horizon and --planner-chases set the belief planner's \
         budget: they need --policy belief, not `{}`",
        args.policy
    );
    let scenario = Scenario::load(&args.scenario)?;
    let tick_ms = args
        .tick_ms
        .unwrap_or_else(|| crate::cmd::own_tick_ms(&scenario));
    let scenario = crate::cmd::with_dynamics(scenario, args.dynamics.as_deref(), tick_ms)?;
    let e = evaluate_with(
        scenario,
        &args.policy,
        args.episodes,
        args.seed,
        args.quiet,
        policies::Flight {
            search: match (args.no_sweep, args.belief_sweep) {
                (true, _) => perception::Search::Off,
                (false, true) => perception::Search::Belief,
                (false, false) => perception::Search::Grid,
            },
            planner: args.planner.config(),
            sensor: args.sensor.sensor()?,
        },
        args.force,
        args.jobs.unwrap_or_else(crate::cmd::default_jobs),
    )?;
    output::table_and_json(args.json.as_deref(), || e.table(), &e.to_json())
}
