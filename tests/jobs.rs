//! `--jobs`: the figures are the same, bit for bit, whatever the number of
//! threads that flew the episodes.

mod common;

use common::{check_err, repo_path, tfdqn_ok};

/// `eval --json -` of `policy` on `scenario` with `--jobs 1`, `2` and `3`:
/// one JSON for all, and the episodes listed in order.
fn check(scenario: &str, policy: &str, episodes: u64) {
    let episodes = episodes.to_string();
    let run = |jobs: &str| {
        tfdqn_ok(&[
            "eval",
            "--scenario",
            scenario,
            "--policy",
            policy,
            "--episodes",
            &episodes,
            "--seed",
            "3",
            "--json",
            "-",
            "--quiet",
            "--jobs",
            jobs,
        ])
    };
    let serial = run("1");
    for jobs in ["2", "3"] {
        assert_eq!(
            serial,
            run(jobs),
            "{policy} on {scenario}: --jobs {jobs} differs from --jobs 1"
        );
    }
    // The episodes differ from each other, so an order mixed up by the
    // threads would show in the per-episode lists.
    let v: serde_json::Value = serde_json::from_str(&serial).unwrap();
    let per_episode = v["per_episode"]["visible_steps"].as_array().unwrap();
    assert_eq!(per_episode.len().to_string(), episodes);
    assert!(
        per_episode.iter().any(|x| *x != per_episode[0]),
        "{policy} on {scenario}: every episode scored {}",
        per_episode[0]
    );
}

#[test]
fn a_blob_flies_the_same_episodes_on_any_number_of_threads() {
    let blob = repo_path("policies/paper-n3.tfdqn");
    check("paper-n3", blob.to_str().unwrap(), 5);
}

#[test]
fn the_baselines_fly_the_same_episodes_on_any_number_of_threads() {
    // A new layout every episode, and a policy with randomness of its own.
    check("random-n5", "greedy", 5);
    check("paper-n3", "random", 5);
}

#[test]
fn the_oracle_plans_the_same_episodes_on_any_number_of_threads() {
    check("paper-n3", "oracle", 4);
}

#[test]
fn bad_jobs_are_refused() {
    for bad in ["0", "-1", "many", "100000"] {
        let jobs = format!("--jobs={bad}");
        check_err(
            &[
                "eval",
                "--scenario",
                "paper-n3",
                "--policy",
                "greedy",
                &jobs,
            ],
            &["--jobs", bad],
        );
    }
}

#[test]
fn sitl_batch_runs_fly_the_same_episodes_in_any_number_of_sessions() {
    // Lockstep SITL, one session per share of the episodes: the metrics are
    // the serial run's, field for field; only the link section (each
    // session's counters, summed) may differ.
    let blob = repo_path("policies/paper-n3.tfdqn");
    let run = |jobs: &str| {
        let out = tfdqn_ok(&[
            "sitl",
            "run",
            "--scenario",
            "paper-n3",
            "--policy",
            blob.to_str().unwrap(),
            "--episodes",
            "5",
            "--seed",
            "3",
            "--json",
            "-",
            "--jobs",
            jobs,
        ]);
        let mut v: serde_json::Value = serde_json::from_str(&out).unwrap();
        let link = v.as_object_mut().unwrap().remove("sitl").unwrap();
        (v, link)
    };
    let (serial, serial_link) = run("1");
    for jobs in ["2", "3"] {
        let (parallel, link) = run(jobs);
        assert_eq!(serial, parallel, "--jobs {jobs} differs from --jobs 1");
        // Every tick flown and decided, in every session.
        assert_eq!(link["ticks"], serial_link["ticks"]);
        assert_eq!(
            link["firmware"]["decisions"],
            serial_link["firmware"]["decisions"]
        );
        assert_eq!(
            link["firmware"]["offboard_engaged"],
            serial_link["firmware"]["offboard_engaged"]
        );
    }
    // A fault schedule is one session's: refused, not silently serial.
    check_err(
        &[
            "sitl",
            "run",
            "--scenario",
            "paper-n3",
            "--policy",
            blob.to_str().unwrap(),
            "--loss",
            "0.1",
            "--jobs",
            "2",
        ],
        &["--jobs 2", "faults"],
    );
}
