//! `tfdqn reproduce`: the six rows of the paper's Table II, trained,
//! exported and evaluated through the runtime's integer path, beside the
//! paper's numbers and the greedy and lookahead baselines.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use anyhow::Context;
use serde_json::json;

use crate::cmd::{eval, train};
use crate::docs;
use crate::output;

/// How much to train.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Budget {
    /// A smoke test for CI: 40,000 steps per scratch row, 8,000 per fine-tune, 10 evaluation episodes (seconds here).
    Quick,
    /// The real thing: the default budget per scratch row, a fifth of it per fine-tune, 100 episodes.
    Full,
}

/// Arguments of `tfdqn reproduce`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Training budget.
    #[arg(long, value_enum, default_value_t = Budget::Full)]
    pub budget: Budget,
    /// Output folder (must not exist yet); default `runs/reproduce-<budget>`.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Master seed of every training run.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Evaluation seed (episode seeds derive from it; disjoint from training).
    #[arg(long, default_value_t = 0)]
    pub eval_seed: u64,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
    /// Write and evaluate blobs that fail the int8 export gate (each is
    /// marked in its metadata, and `eval` warns about it); without it a row
    /// whose export fails stops the reproduction. The `quick` budget's
    /// small runs usually need it.
    #[arg(long)]
    pub allow_low_agreement: bool,
    /// Rows trained at once (default: every core). The three from-scratch
    /// rows are independent, and the three fine-tunes only need their
    /// source, so each group trains in parallel; every row has its own
    /// seed and folder, so the results do not depend on N.
    #[arg(long, short = 'j', value_name = "N", value_parser = crate::cmd::jobs_parser())]
    pub jobs: Option<usize>,
}

/// One row of Table II.
struct Row {
    name: &'static str,
    scenario: &'static str,
    init: Option<&'static str>,
    /// The paper's Avg. Distance, Avg. Time (visible steps), Avg. Reward.
    paper: [f64; 3],
}

const ROWS: [Row; 6] = [
    Row {
        name: "paper-n3",
        scenario: "paper-n3",
        init: None,
        paper: [24.6, 205.4, 160.4],
    },
    Row {
        name: "paper-n5",
        scenario: "paper-n5",
        init: None,
        paper: [28.7, 184.0, 112.2],
    },
    Row {
        name: "paper-n7",
        scenario: "paper-n7",
        init: None,
        paper: [34.2, 143.2, 72.2],
    },
    Row {
        name: "paper-n3-to-n5",
        scenario: "paper-n5",
        init: Some("paper-n3"),
        paper: [29.4, 176.8, 106.7],
    },
    Row {
        name: "paper-n5-to-n7",
        scenario: "paper-n7",
        init: Some("paper-n5"),
        paper: [36.5, 137.7, 68.4],
    },
    Row {
        name: "paper-n3-to-n7",
        scenario: "paper-n7",
        init: Some("paper-n3"),
        paper: [43.6, 128.2, 62.8],
    },
];

/// `--set` overrides of a budget (scratch, fine-tune).
fn budget_sets(b: Budget, fine_tune: bool) -> (u64, Vec<String>, u64) {
    let mut sets = Vec::new();
    let (steps, episodes) = match b {
        Budget::Quick => {
            sets.extend(
                [
                    "learning_starts=2000",
                    "calibration_states=300",
                    "checkpoint_every=100000",
                    "n_envs=4",
                ]
                .map(String::from),
            );
            (if fine_tune { 8_000 } else { 40_000 }, 10)
        }
        Budget::Full => {
            let full = trainer::config::Config::default_preset().total_steps;
            (if fine_tune { full / 5 } else { full }, 100)
        }
    };
    if fine_tune {
        // Fine-tuning starts from a policy that already tracks: little exploration, learning at once.
        sets.extend(["explore_start=0.1", "learning_starts=2000"].map(String::from));
    }
    sets.push(format!("eval_episodes={episodes}"));
    (steps, sets, episodes)
}

/// The training run of `row` under `a`'s budget, into `out/<row>`.
fn train_args(row: &Row, a: &Args, out: &Path, quiet: bool) -> train::Args {
    let (steps, sets, _) = budget_sets(a.budget, row.init.is_some());
    train::Args {
        scenario: Some(row.scenario.into()),
        preset: "default".into(),
        out: Some(out.join(row.name)),
        init: row.init.map(|i| out.join(i)),
        seed: Some(a.seed),
        steps: Some(steps),
        set: sets,
        allow_low_agreement: a.allow_low_agreement,
        quiet,
        ..train::Args::default()
    }
}

/// Trains `rows`, which do not depend on one another, `jobs` at a time;
/// the results come back in `rows`' order. With more than one at once the
/// progress bars are off (they would draw over each other) and each row
/// says when it starts and ends instead.
fn train_rows(
    rows: &[&Row],
    a: &Args,
    out: &Path,
    jobs: usize,
) -> anyhow::Result<Vec<train::Trained>> {
    let parallel = jobs > 1 && rows.len() > 1;
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<anyhow::Result<train::Trained>>>> =
        Mutex::new((0..rows.len()).map(|_| None).collect());
    let work = || loop {
        let i = next.fetch_add(1, Ordering::Relaxed);
        let Some(row) = rows.get(i) else {
            return;
        };
        let args = train_args(row, a, out, a.quiet || parallel);
        if !a.quiet {
            eprintln!(
                "reproduce: training {} ({} steps{})",
                row.name,
                args.steps.unwrap_or(0),
                row.init.map_or(String::new(), |i| format!(", from {i}"))
            );
        }
        let t = train::train(&args).with_context(|| format!("row {}", row.name));
        if !a.quiet && parallel {
            eprintln!("reproduce: {} done", row.name);
        }
        results.lock().unwrap_or_else(|e| e.into_inner())[i] = Some(t);
    };
    std::thread::scope(|s| {
        for _ in 1..jobs.min(rows.len()) {
            s.spawn(work);
        }
        work();
    });
    results
        .into_inner()
        .unwrap_or_else(|e| e.into_inner())
        .into_iter()
        .map(|t| t.unwrap_or_else(|| Err(anyhow::anyhow!("a training thread stopped"))))
        .collect()
}

/// Run `tfdqn reproduce`.
pub fn run(a: &Args) -> anyhow::Result<()> {
    let name = match a.budget {
        Budget::Quick => "quick",
        Budget::Full => "full",
    };
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("runs/reproduce-{name}")));
    crate::output::fresh_dir(&out)?;
    let t0 = std::time::Instant::now();
    let jobs = a.jobs.unwrap_or_else(crate::cmd::default_jobs);
    // The fine-tunes start from the scratch rows' folders: those first.
    let (scratch, fine): (Vec<&Row>, Vec<&Row>) = ROWS.iter().partition(|r| r.init.is_none());
    let mut runs: BTreeMap<&str, train::Trained> = BTreeMap::new();
    for group in [scratch, fine] {
        for (row, t) in group.iter().zip(train_rows(&group, a, &out, jobs)?) {
            runs.insert(row.name, t);
        }
    }
    let mut trained: BTreeMap<&str, train::Trained> = BTreeMap::new();
    let mut baselines: BTreeMap<(&str, &str), eval::Evaluation> = BTreeMap::new();
    let mut rows_json = Vec::new();
    for row in &ROWS {
        let (_, _, episodes) = budget_sets(a.budget, row.init.is_some());
        let t = runs.remove(row.name).expect("every row was trained above");
        let e = eval::evaluate(
            row.scenario,
            &t.blob.as_ref().expect("exported").display().to_string(),
            episodes,
            a.eval_seed,
            a.quiet,
        )?;
        for b in ["greedy", "lookahead", "belief", "oracle"] {
            if let std::collections::btree_map::Entry::Vacant(v) =
                baselines.entry((row.scenario, b))
            {
                v.insert(eval::evaluate(
                    row.scenario,
                    b,
                    episodes,
                    a.eval_seed,
                    a.quiet,
                )?);
            }
        }
        let s = e.summary();
        let g = baselines[&(row.scenario, "greedy")].summary();
        let l = baselines[&(row.scenario, "lookahead")].summary();
        let b = baselines[&(row.scenario, "belief")].summary();
        let o = baselines[&(row.scenario, "oracle")].summary();
        let export: serde_json::Value = std::fs::read_to_string(t.dir.join("export.json"))
            .ok()
            .and_then(|x| serde_json::from_str(&x).ok())
            .unwrap_or(serde_json::Value::Null);
        let agreement = export["report"]["agreement"].as_f64().unwrap_or(f64::NAN);
        let direct = row.init.map(|_| {
            trained.get(row.scenario).map(|d| {
                d.eval
                    .as_ref()
                    .expect("evaluated")
                    .summary()
                    .visible_steps
                    .mean
            })
        });
        rows_json.push(json!({
            "row": row.name,
            "scenario": row.scenario,
            "init": row.init,
            "paper": { "avg_distance": row.paper[0], "avg_visible_steps": row.paper[1], "avg_reward": row.paper[2] },
            "ours": { "visible_steps": s.visible_steps, "avg_distance": s.avg_distance_m, "reward": s.reward,
                      "collision_episodes": s.collision_episodes, "episodes": s.episodes, "objectives": objectives(&s) },
            "greedy": { "visible_steps": g.visible_steps, "avg_distance": g.avg_distance_m, "reward": g.reward, "collision_episodes": g.collision_episodes,
                        "objectives": objectives(&g) },
            "lookahead": { "visible_steps": l.visible_steps, "avg_distance": l.avg_distance_m, "reward": l.reward, "collision_episodes": l.collision_episodes,
                           "objectives": objectives(&l) },
            "belief": { "visible_steps": b.visible_steps, "avg_distance": b.avg_distance_m, "reward": b.reward, "collision_episodes": b.collision_episodes,
                        "objectives": objectives(&b) },
            "oracle": { "visible_steps": o.visible_steps, "collision_episodes": o.collision_episodes },
            "int8_agreement": agreement,
            "train_steps": t.env_steps,
            "train_seconds": t.train_s,
            "direct_visible_steps": direct.flatten(),
            "fine_tune_ratio": direct.flatten().map(|d| s.visible_steps.mean / d),
            "blob": t.blob.as_ref().map(|b| b.display().to_string()),
        }));
        if row.init.is_none() {
            trained.insert(row.name, t);
        }
    }
    let total_s = t0.elapsed().as_secs_f64();
    let table = json!({ "budget": name, "seed": a.seed, "eval_seed": a.eval_seed, "seconds": total_s, "rows": rows_json });
    // One renderer for this table.md and docs/results/table.md (`tfdqn docs`).
    let md = docs::render_table_md(&table).context("rendering table.md")?;
    output::write_atomic(&out.join("table.md"), md.as_bytes())?;
    output::write_json(&out.join("table.json").display().to_string(), &table)?;
    crate::out!("{md}")?;
    crate::outln!(
        "wrote {} and {}",
        out.join("table.md").display(),
        out.join("table.json").display()
    )?;
    Ok(())
}

/// What a row reports beyond visible steps, for both objectives: the
/// paper's reward per tick, the 3D distance and how high the policy flies.
fn objectives(s: &world::metrics::Summary) -> serde_json::Value {
    json!({
        "reward_per_tick": s.reward_per_tick,
        "avg_distance_3d": s.avg_distance_3d_m,
        "avg_altitude": s.avg_altitude_m,
        "altitude_quarters": s.altitude_quarters.map(|q| q.mean),
    })
}
