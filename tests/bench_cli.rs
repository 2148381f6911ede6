//! The `bench` commands end to end, each with a tiny budget: the world's
//! and the belief planner's figures, a recipe over its seeds
//! (`bench generalise`) and a network beside its sweep (`bench sweep`).

mod common;

use common::{check_err, repo_path, tfdqn_ok};

#[test]
fn bench_world_prints_figures() {
    let v: serde_json::Value = serde_json::from_str(&tfdqn_ok(&[
        "bench",
        "world",
        "--scenario",
        "paper-n7",
        "--steps",
        "200000",
        "--json",
        "-",
    ]))
    .unwrap();
    assert_eq!(v["steps"], 200_000);
    assert!(v["steps_per_second"].as_f64().unwrap() > 0.0);
    assert!(v["episodes"].as_u64().unwrap() >= 200_000 / 500);
}

/// `bench planner`: the planner's time per decision at the budget given,
/// over every decision of the episodes it flew, beside the oracle's.
#[test]
fn bench_planner_prints_figures() {
    let v: serde_json::Value = serde_json::from_str(&tfdqn_ok(&[
        "bench",
        "planner",
        "--scenario",
        "paper-n3",
        "--episodes",
        "1",
        "--planner-horizon",
        "6",
        "--json",
        "-",
    ]))
    .unwrap();
    assert_eq!(v["decisions"], 500, "one episode of paper-n3");
    assert_eq!(v["planner"]["horizon"], 6);
    assert!(v["ms_per_decision"].as_f64().unwrap() > 0.0);
    let (planner, oracle) = (
        v["visible_steps"].as_f64(),
        v["oracle_visible_steps"].as_f64(),
    );
    assert!(planner.unwrap() <= oracle.unwrap(), "{v}");
    check_err(
        &["bench", "planner", "--scenario", "paper-n5-multicopter"],
        &["belief planner", "multicopter"],
    );
}

/// `bench generalise`: a recipe's blobs, the baselines and the oracle per
/// scenario; the recipe's figure is the mean of the blobs' means with an
/// interval over them, and a blob for another vehicle is refused by name.
#[test]
fn bench_generalise_reports_a_recipe_over_its_seeds() {
    let n3 = repo_path("policies/paper-n3.tfdqn").display().to_string();
    let n5 = repo_path("policies/paper-n5.tfdqn").display().to_string();
    let run = |policies: &[&str]| -> serde_json::Value {
        let mut args = vec!["bench", "generalise", "--scenario", "paper-n3"];
        args.extend(["--scenario", "urban-hard", "--episodes", "2", "--seed", "5"]);
        for p in policies {
            args.extend(["--policy", p]);
        }
        args.extend(["--quiet", "--json", "-"]);
        serde_json::from_str(&tfdqn_ok(&args)).unwrap()
    };
    let v = run(&[&n3, &n5]);
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2);
    let paper = &rows[0];
    assert_eq!(paper["scenario"], "paper-n3");
    assert_eq!(paper["flown"], 2);
    let means: Vec<f64> = paper["blobs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b["visible_steps"]["mean"].as_f64().unwrap())
        .collect();
    let recipe = paper["recipe"]["mean"].as_f64().unwrap();
    assert!((recipe - (means[0] + means[1]) / 2.0).abs() < 1e-9);
    assert!(paper["recipe"]["ci95"].as_f64().unwrap() > 0.0 || means[0] == means[1]);
    let oracle = paper["oracle"]["mean"].as_f64().unwrap();
    assert!((paper["of_oracle"].as_f64().unwrap() - recipe / oracle).abs() < 1e-9);
    assert!(
        recipe <= oracle,
        "no blob beats the ceiling: {recipe} > {oracle}"
    );
    // The causal ceiling beside it, and each blob with its sweep steered
    // by the belief too.
    let belief = paper["belief"]["mean"].as_f64().unwrap();
    assert!(
        belief <= oracle,
        "no causal flyer beats the oracle: {belief} > {oracle}"
    );
    assert!((paper["of_belief"].as_f64().unwrap() - recipe / belief).abs() < 1e-9);
    assert!((paper["belief_of_oracle"].as_f64().unwrap() - belief / oracle).abs() < 1e-9);
    for b in paper["blobs"].as_array().unwrap() {
        assert!(
            b["belief_sweep"]["visible_steps"]["mean"]
                .as_f64()
                .is_some(),
            "{b}"
        );
    }
    // urban-hard's vehicle is not the paper's: both blobs are refused.
    let hard = &rows[1];
    assert_eq!(hard["flown"], 0);
    assert!(hard["recipe"].is_null() && hard["of_oracle"].is_null());
    for b in hard["blobs"].as_array().unwrap() {
        let why = b["refused"].as_str().unwrap();
        assert!(why.contains("another vehicle"), "{why}");
    }
    // A blob that is not there, or a baseline for a blob, fails at once.
    check_err(
        &["bench", "generalise", "--policy", "no-such.tfdqn"],
        &["no-such.tfdqn"],
    );
    check_err(
        &["bench", "generalise", "--policy", "greedy"],
        &["greedy", ".tfdqn"],
    );
    // One blob: a figure, but no interval over seeds.
    let one = run(&[&n3]);
    assert!(one["rows"][0]["recipe"]["ci95"].is_null());
    assert_eq!(one["rows"][0]["recipe"]["mean"].as_f64().unwrap(), means[0]);
    assert_eq!(one["rows"][0]["dynamics"], "discrete");
    // Every row flown by the multicopter: the oracle is the hop bound,
    // above the recipe and the planner flown through the dynamics.
    let flown: serde_json::Value = serde_json::from_str(&tfdqn_ok(&[
        "bench",
        "generalise",
        "--scenario",
        "paper-n3",
        "--policy",
        &n3,
        "--episodes",
        "1",
        "--dynamics",
        "multicopter",
        "--quiet",
        "--json",
        "-",
    ]))
    .unwrap();
    let row = &flown["rows"][0];
    assert_eq!(
        (&flown["dynamics"], &row["dynamics"]),
        (&"multicopter".into(), &"multicopter".into())
    );
    assert_eq!(row["oracle_dynamics"], "hop-bound");
    let bound = row["oracle"]["mean"].as_f64().unwrap();
    for key in ["recipe", "belief", "greedy"] {
        assert!(row[key]["mean"].as_f64().unwrap() <= bound, "{key}: {row}");
    }
}

/// `bench sweep`: each blob flies the same episodes with and without its
/// sweep, as `eval` and `eval --no-sweep` fly them, and the gap is the mean
/// of the per-episode differences.
#[test]
fn bench_sweep_pairs_the_network_alone_with_its_sweep() {
    let general = repo_path("policies/general.tfdqn").display().to_string();
    let args = [
        "--scenario",
        "random-n5",
        "--episodes",
        "12",
        "--seed",
        "5",
        "--quiet",
        "--json",
        "-",
    ];
    let mut bench = vec!["bench", "sweep", "--policy", &general];
    bench.extend(args);
    let v: serde_json::Value = serde_json::from_str(&tfdqn_ok(&bench)).unwrap();
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 1);
    let r = &rows[0];
    let eval = |extra: Option<&str>| -> f64 {
        let mut a = vec!["eval", "--policy", &general];
        a.extend(args);
        a.extend(extra);
        let e: serde_json::Value = serde_json::from_str(&tfdqn_ok(&a)).unwrap();
        e["stats"]["visible_steps"]["mean"].as_f64().unwrap()
    };
    let (with, alone) = (eval(None), eval(Some("--no-sweep")));
    assert_eq!(r["with_sweep"]["mean"].as_f64().unwrap(), with);
    assert_eq!(r["alone"]["mean"].as_f64().unwrap(), alone);
    let gap = r["gap_steps"]["mean"].as_f64().unwrap();
    assert!(
        (gap - (with - alone)).abs() < 1e-9,
        "{gap} against {with} - {alone}"
    );
    assert!((r["gap"].as_f64().unwrap() - gap / with).abs() < 1e-12);
    let count = |k: &str| r[k].as_u64().unwrap();
    assert_eq!(
        count("sweep_wins") + count("sweep_losses"),
        count("changed")
    );
    assert!(
        (1..=12).contains(&count("changed")),
        "the sweep changed {} of 12 episodes",
        count("changed")
    );
    check_err(
        &[
            "bench",
            "sweep",
            "--policy",
            "greedy",
            "--scenario",
            "paper-n3",
        ],
        &["greedy", ".tfdqn"],
    );
    // A blob trained for the paper's vehicle alone.
    let paper_n5 = repo_path("policies/paper-n5.tfdqn").display().to_string();
    check_err(
        &[
            "bench",
            "sweep",
            "--policy",
            &paper_n5,
            "--scenario",
            "urban-hard",
            "--episodes",
            "1",
        ],
        &["paper-n5.tfdqn on urban-hard", "another vehicle"],
    );
}
