//! `tfdqn bench generalise`: how far a training recipe carries beyond what
//! it trained on.
//!
//! Per scenario (every shipped one unless named): each blob (with its sweep
//! on the grid, and steered by the road-map belief), greedy, lookahead, the
//! belief planner (the causal ceiling) and the oracle (the clairvoyant one;
//! under a multicopter the hop that bounds it, `oracle_dynamics`) fly the
//! same held-out episodes. The blobs are
//! one recipe trained with different seeds, so the recipe's figure is the
//! mean of their means with a 95 % interval over training seeds (Student's
//! t, as every interval here; one blob has no such interval, and its
//! figure then has none). A blob whose vehicle differs from the scenario's is refused as
//! `eval` refuses it, and its row says why instead of a figure.
//!
//! The JSON keeps every blob's per-episode visible steps (with its own
//! search and steered by the belief), and every baseline's: the field's
//! statistics over seeds and episodes (interquartile means, bootstrap
//! intervals, probabilities of improvement, performance profiles) are
//! computed from them by a library, `python -m tfdqn.bench_stats`
//! (scipy's bootstrap; docs/sweeps.md, "A bench's statistics"), not here.
//!
//! Pick an evaluation seed that was never used while developing: the
//! episodes are then ones no choice was tuned on.

use serde_json::json;
use world::metrics::Stat;
use world::Scenario;

use crate::cmd::eval::{evaluate_with, Evaluation};
use crate::output;

/// Arguments of `tfdqn bench generalise`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// A blob of the recipe; repeat it for the same recipe trained with other
    /// seeds.
    #[arg(long = "policy", required = true)]
    pub policies: Vec<String>,
    /// A scenario to fly (name or TOML path); repeatable. Default: every
    /// shipped one.
    #[arg(long = "scenario")]
    pub scenarios: Vec<String>,
    /// Episodes per scenario, the same for every policy.
    #[arg(long, default_value_t = 100, value_parser = crate::cmd::episodes_parser())]
    pub episodes: u64,
    /// Evaluation seed.
    #[arg(long, default_value_t = 2026)]
    pub seed: u64,
    /// Threads per evaluation (default: every core; the figures do not
    /// depend on it).
    #[arg(long, value_parser = crate::cmd::jobs_parser())]
    pub jobs: Option<usize>,
    /// Also write the figures as JSON: `-` for standard output (then the
    /// table is left out), or a file path.
    #[arg(long)]
    pub json: Option<String>,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
    /// How the UAV flies between decisions in every row, as `eval
    /// --dynamics` does, at each scenario's own decision rate, or slower
    /// where its longest move would ask more than two thirds of the
    /// multicopter's speed limit (the paper's 2 m moves at 4 Hz; each row
    /// records its `tick_ms`). Default: each scenario's own dynamics.
    /// Under a multicopter the oracle is the hop that bounds it.
    #[arg(long, value_name = "MODEL", value_parser = crate::cmd::dynamics_parser())]
    pub dynamics: Option<String>,
}

/// Runs `tfdqn bench generalise`.
pub fn run(args: &Args) -> anyhow::Result<()> {
    crate::policies::require_blobs(&args.policies, "the baselines fly in every row anyway")?;
    let jobs = args.jobs.unwrap_or_else(crate::cmd::default_jobs);
    let names: Vec<String> = match args.scenarios.is_empty() {
        true => world::scenario::BUILTIN
            .iter()
            .map(|(n, _)| n.to_string())
            .collect(),
        false => args.scenarios.clone(),
    };
    let mut rows = Vec::new();
    for name in &names {
        let loaded = Scenario::load(name)?;
        let tick_ms = match args.dynamics {
            Some(_) => crate::cmd::flyable_tick_ms(&loaded),
            None => crate::cmd::own_tick_ms(&loaded),
        };
        let scenario = crate::cmd::with_dynamics(loaded, args.dynamics.as_deref(), tick_ms)?;
        let fly_searching = |policy: &str, search: perception::Search| {
            evaluate_with(
                scenario.clone(),
                policy,
                args.episodes,
                args.seed,
                args.quiet,
                crate::policies::Flight::from(search),
                false,
                jobs,
            )
        };
        let fly = |policy: &str| fly_searching(policy, perception::Search::Grid);
        let visible = |e: &Evaluation| e.summary().visible_steps;
        let (greedy_e, lookahead_e) = (fly("greedy")?, fly("lookahead")?);
        // Under a multicopter the planner flies through it, and the oracle
        // is the hop that bounds it (eval's rule).
        let (belief_e, oracle_e) = (fly("belief")?, fly("oracle")?);
        let (greedy, lookahead) = (visible(&greedy_e), visible(&lookahead_e));
        let (belief, oracle) = (visible(&belief_e), visible(&oracle_e));
        let mut blobs = Vec::new();
        for policy in &args.policies {
            blobs.push(match fly(policy) {
                Ok(e) => {
                    let s = e.summary();
                    // A v2 blob searches its belief already: once is enough.
                    let steered_e = match e.search {
                        Some(perception::Search::Belief) => None,
                        _ => Some(fly_searching(policy, perception::Search::Belief)?),
                    };
                    let steered_by = steered_e.as_ref().unwrap_or(&e);
                    let (steered, steered_episodes) =
                        (steered_by.summary(), per_episode(steered_by));
                    json!({
                        "policy": policy,
                        "visible_steps": s.visible_steps,
                        "collision_episodes": s.collision_episodes,
                        "per_episode": per_episode(&e),
                        "belief_sweep": {
                            "visible_steps": steered.visible_steps,
                            "collision_episodes": steered.collision_episodes,
                            "per_episode": steered_episodes,
                        },
                    })
                }
                Err(e) => json!({ "policy": policy, "refused": format!("{e:#}") }),
            });
        }
        let means: Vec<f64> = blobs
            .iter()
            .filter_map(|b| b["visible_steps"]["mean"].as_f64())
            .collect();
        let recipe = (!means.is_empty()).then(|| Stat::of(means.iter().copied()));
        let steered: Vec<f64> = blobs
            .iter()
            .filter_map(|b| b["belief_sweep"]["visible_steps"]["mean"].as_f64())
            .collect();
        let recipe_steered = (!steered.is_empty()).then(|| Stat::of(steered.iter().copied()));
        let best_baseline = greedy.mean.max(lookahead.mean);
        // One seed says nothing of the spread over seeds.
        let recipe_json = |r: Option<Stat>| {
            r.map(|r| match means.len() {
                1 => json!({ "mean": r.mean, "ci95": null }),
                _ => json!(r),
            })
        };
        rows.push(json!({
            "scenario": scenario.name,
            "dynamics": scenario.dynamics.name(),
            "tick_ms": tick_ms,
            "t_max": scenario.t_max,
            "blobs": blobs,
            "flown": means.len(),
            "recipe": recipe_json(recipe),
            "recipe_belief_sweep": recipe_json(recipe_steered),
            "belief_sweep_gain": recipe_steered.zip(recipe).map(|(b, r)| b.mean / r.mean - 1.0),
            "greedy": greedy,
            "lookahead": lookahead,
            "belief": belief,
            "oracle": oracle,
            // Under a multicopter the oracle is the hop that bounds it.
            "oracle_dynamics": scenario.dynamics.hop_bound().map(|d| d.name()),
            "baselines_per_episode": {
                "greedy": per_episode(&greedy_e),
                "lookahead": per_episode(&lookahead_e),
                "belief": per_episode(&belief_e),
                "oracle": per_episode(&oracle_e),
            },
            "of_oracle": recipe.map(|r| r.mean / oracle.mean),
            "of_belief": recipe.map(|r| r.mean / belief.mean),
            "belief_of_oracle": belief.mean / oracle.mean,
            "of_best_baseline": recipe.map(|r| r.mean / best_baseline),
            "collision_episodes": blobs.iter().filter_map(|b| b["collision_episodes"].as_u64()).sum::<u64>(),
        }));
    }
    let report = json!({
        "policies": args.policies,
        "episodes": args.episodes,
        "seed": args.seed,
        "dynamics": args.dynamics,
        "rows": rows,
    });
    output::table_and_json(args.json.as_deref(), || table(&report), &report)
}

/// An evaluation's per-episode visible steps, in episode order.
fn per_episode(e: &Evaluation) -> serde_json::Value {
    json!({ "visible_steps": e.episodes.iter().map(|m| m.visible_steps).collect::<Vec<_>>() })
}

/// The table `bench generalise` prints.
fn table(report: &serde_json::Value) -> String {
    let pm = |v: &serde_json::Value| match (v["mean"].as_f64(), v["ci95"].as_f64()) {
        (Some(m), Some(c)) => format!("{m:.1} ± {c:.1}"),
        (Some(m), None) => format!("{m:.1}"),
        _ => "-".into(),
    };
    let pct = |v: &serde_json::Value| {
        v.as_f64()
            .map_or("-".into(), |x| format!("{:.1} %", 100.0 * x))
    };
    let mut out = format!(
        "{} blob(s), {} episodes per scenario, seed {}; visible steps\n\
         {:<22} {:>16} {:>16} {:>9} {:>9} {:>9} {:>16} {:>16} {:>9} {:>9} {:>9}  {}\n",
        report["policies"].as_array().map_or(0, Vec::len),
        report["episodes"],
        report["seed"],
        "scenario",
        "recipe",
        "belief sweep",
        "of belief",
        "of oracle",
        "of best",
        "greedy",
        "lookahead",
        "belief",
        "oracle",
        "of oracle",
        "collisions",
    );
    let mean = |v: &serde_json::Value| v["mean"].as_f64().map_or("-".into(), |m| format!("{m:.1}"));
    for r in report["rows"].as_array().into_iter().flatten() {
        out += &format!(
            "{:<22} {:>16} {:>16} {:>9} {:>9} {:>9} {:>16} {:>16} {:>9} {:>9} {:>9}  {}\n",
            r["scenario"].as_str().unwrap_or("?"),
            pm(&r["recipe"]),
            pm(&r["recipe_belief_sweep"]),
            pct(&r["of_belief"]),
            pct(&r["of_oracle"]),
            pct(&r["of_best_baseline"]),
            pm(&r["greedy"]),
            pm(&r["lookahead"]),
            mean(&r["belief"]),
            mean(&r["oracle"]),
            pct(&r["belief_of_oracle"]),
            r["collision_episodes"],
        );
        for b in r["blobs"].as_array().into_iter().flatten() {
            if let Some(why) = b["refused"].as_str() {
                out += &format!("  {} refused: {why}\n", b["policy"].as_str().unwrap_or("?"));
            }
        }
    }
    out += "recipe: the mean of the blobs' means, with a 95 % interval over training seeds \
            (none for one blob); belief sweep: the same blobs, their sweep steered by the \
            road-map belief; of belief, of oracle, of best: the recipe's share of the belief \
            planner (the causal ceiling), of the oracle, and of the better of greedy and \
            lookahead; the last share is the belief planner's of the oracle; IQMs, bootstrap \
            intervals and probabilities of improvement from --json: python -m tfdqn.bench_stats\n";
    out
}
