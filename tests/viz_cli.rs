//! `tfdqn plot` and `tfdqn replay` end to end: pictures from a fake training
//! run and from episodes, episode logs as SITL would write them, and the
//! errors bad input gets.

mod common;

use std::path::{Path, PathBuf};

use common::{check_err, scratch_dir, tfdqn_ok};

/// A fake run directory like the trainer's: `metrics.csv` with `n` episodes.
fn fake_run(dir: &Path, name: &str, n: u64) -> PathBuf {
    let run = dir.join(name);
    std::fs::create_dir_all(&run).unwrap();
    let mut csv =
        String::from("episode,steps,epsilon,avg_distance,visible_steps,reward,collisions,loss\n");
    for k in 0..n {
        let progress = 1.0 - (-(k as f64) / 40.0).exp();
        let epsilon = 0.9 * (-(k as f64) / 30.0).exp() + 0.1;
        // A deterministic wiggle stands in for the noise of real training.
        let wiggle = ((k * 7919) % 13) as f64 - 6.0;
        let loss = if k < 5 {
            String::new()
        } else {
            format!("{:.4}", 1.0 / (k as f64))
        };
        csv += &format!(
            "{k},500,{epsilon:.4},{:.2},{},{:.1},{},{loss}\n",
            40.0 - 20.0 * progress + wiggle,
            (30.0 + 170.0 * progress + 3.0 * wiggle) as u32,
            -300.0 + 460.0 * progress + 10.0 * wiggle,
            u32::from(k % 17 == 0)
        );
    }
    std::fs::write(run.join("metrics.csv"), csv).unwrap();
    run
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn is_png(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).unwrap();
    let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    let info = decoder.read_info().expect("a valid PNG").info().clone();
    (info.width, info.height)
}

#[test]
fn curves_of_one_and_of_two_runs() {
    let dir = scratch_dir("viz_curves");
    let a = fake_run(&dir, "paper-n3__dqn__0", 150);
    let b = fake_run(&dir, "paper-n3__dqn__1", 90);
    let png = dir.join("curves.png");
    let out = tfdqn_ok(&["plot", "curves", s(&a), "--out", s(&png)]);
    assert!(out.contains("paper-n3__dqn__0 (150 episodes)"), "{out}");
    assert_eq!(
        is_png(&png),
        (1200, 1256),
        "1200 wide; three panels and a one-run legend"
    );

    // Two runs overlaid; a metrics.csv path works as well as its directory.
    let svg = dir.join("curves.svg");
    tfdqn_ok(&[
        "plot",
        "curves",
        s(&a),
        s(&b.join("metrics.csv")),
        "--out",
        s(&svg),
        "--smooth",
        "10",
    ]);
    let text = std::fs::read_to_string(&svg).unwrap();
    for label in [
        "Avg. distance per episode",
        "Avg. visible time per episode",
        "Avg. reward per episode",
        "avg distance UAV-target (m)",
        "paper-n3__dqn__0",
        "paper-n3__dqn__1",
        "raw episodes",
        "mean of last 10 episodes",
        "epsilon (exploration probability)",
    ] {
        assert!(text.contains(label), "the SVG lacks `{label}`");
    }
}

#[test]
fn curves_refuse_bad_runs_and_paths() {
    let dir = scratch_dir("viz_curves_bad");
    let empty = dir.join("empty-run");
    std::fs::create_dir_all(&empty).unwrap();
    check_err(
        &["plot", "curves", s(&empty), "--out", s(&dir.join("c.png"))],
        &["has no metrics.csv"],
    );
    assert!(
        !dir.join("c.png").exists(),
        "no picture from a failed command"
    );

    let run = fake_run(&dir, "run", 10);
    check_err(
        &["plot", "curves", s(&run), "--out", s(&dir.join("c.jpg"))],
        &[".png or .svg"],
    );
    check_err(
        &[
            "plot",
            "curves",
            s(&run),
            "--out",
            s(&dir.join("no/such/dir/c.png")),
        ],
        &["does not exist"],
    );
    check_err(
        &[
            "plot",
            "curves",
            s(&dir.join("missing")),
            "--out",
            s(&dir.join("c.png")),
        ],
        &["does not exist"],
    );

    std::fs::write(run.join("metrics.csv"), "episode,steps\n1,2\n").unwrap();
    check_err(
        &["plot", "curves", s(&run), "--out", s(&dir.join("c.png"))],
        &["lacks the column(s) epsilon"],
    );
}

#[test]
fn trajectory_plots_are_deterministic() {
    let dir = scratch_dir("viz_trajectory");
    let (a, b) = (dir.join("a.png"), dir.join("b.png"));
    let out = tfdqn_ok(&[
        "plot",
        "trajectory",
        "--scenario",
        "paper-n3",
        "--policy",
        "greedy",
        "--seed",
        "0",
        "--out",
        s(&a),
    ]);
    assert!(out.contains("greedy on paper-n3, 500 ticks"), "{out}");
    tfdqn_ok(&[
        "plot",
        "trajectory",
        "--scenario",
        "paper-n3",
        "--policy",
        "greedy",
        "--seed",
        "0",
        "--out",
        s(&b),
    ]);
    assert_eq!(is_png(&a), (1650, 900));
    assert!(
        std::fs::read(&a).unwrap() == std::fs::read(&b).unwrap(),
        "same seed, same picture"
    );

    let svg = dir.join("t.svg");
    tfdqn_ok(&[
        "plot",
        "trajectory",
        "--scenario",
        "paper-n7",
        "--policy",
        "lookahead",
        "--seed",
        "3",
        "--out",
        s(&svg),
    ]);
    let text = std::fs::read_to_string(&svg).unwrap();
    for label in [
        "Top view",
        "x, east (m)",
        "altitude (m)",
        "UAV path",
        "target path",
        "paper-n7 · lookahead · seed 3",
    ] {
        assert!(text.contains(label), "the SVG lacks `{label}`");
    }
}

#[test]
fn episodes_refuse_unknown_policies_scenarios_and_outputs() {
    let dir = scratch_dir("viz_bad_episode");
    let out = dir.join("r.html");
    check_err(
        &[
            "replay",
            "--scenario",
            "paper-n3",
            "--policy",
            "telepathy",
            "--out",
            s(&out),
        ],
        &["unknown policy `telepathy`"],
    );
    check_err(
        &[
            "replay",
            "--scenario",
            "paper-n99",
            "--policy",
            "greedy",
            "--out",
            s(&out),
        ],
        &["paper-n99"],
    );
    check_err(
        &[
            "replay",
            "--scenario",
            "paper-n3",
            "--policy",
            "greedy",
            "--out",
            s(&dir.join("r.png")),
        ],
        &["must end in .html"],
    );
    check_err(
        &[
            "replay",
            "--scenario",
            "paper-n3",
            "--policy",
            "greedy",
            "--out",
            s(&dir.join("nope/r.html")),
        ],
        &["does not exist"],
    );
    check_err(
        &[
            "replay",
            "--scenario",
            "paper-n3",
            "--policy",
            s(&dir.join("missing.tfdqn")),
            "--out",
            s(&out),
        ],
        &["missing.tfdqn"],
    );
    check_err(
        &[
            "plot",
            "trajectory",
            "--policy",
            "greedy",
            "--out",
            s(&dir.join("t.png")),
        ],
        &["--scenario"],
    );
    assert!(!out.exists(), "no page from a failed command");
}

/// A small log as SITL would write it: two buildings, one moving, four ticks.
const SITL_LOG: &str = r#"{
  "format": "tfdqn-episode-log", "version": 1, "source": "sitl",
  "scenario": "paper-n3", "policy": "paper-n3.tfdqn", "seed": 4, "episode_seed": 12345,
  "side_m": 100.0, "t_max": 500,
  "fov": { "half_angle_deg": 30.0, "shape": "disk" },
  "uav": { "h_min_m": 5.0, "h_max_m": 40.0 },
  "roads": { "nodes": [[0, 50], [50, 50], [100, 50]], "edges": [[0, 1], [1, 2]] },
  "obstacles": [
    { "center": [30.0, 60.0], "radius_m": 5.0, "height_m": 30.0 },
    { "center": [70.0, 40.0], "radius_m": 4.0, "height_m": 45.0, "moves_to": [70.0, 50.0] }
  ],
  "start": { "uav": [10.0, 50.0, 20.0], "target": [12.0, 50.0, 0.0] },
  "steps": [
    { "tick": 1, "action": "east", "uav": [12.0, 50.0, 20.0], "target": [13.0, 50.0, 0.0], "reward": 3100.5, "branch": "visible", "obstacles": [[30.0, 60.0], [70.0, 41.0]] },
    { "tick": 2, "action": "up", "uav": [12.0, 50.0, 25.0], "target": [14.5, 50.0, 0.0], "reward": 2950.0, "branch": "visible", "obstacles": [[30.0, 60.0], [70.0, 42.0]] },
    { "tick": 3, "action": "east", "uav": [14.0, 50.0, 25.0], "target": [16.0, 50.0, 0.0], "reward": -50.0, "branch": "occluded", "obstacles": [[30.0, 60.0], [70.0, 43.0]] },
    { "tick": 4, "action": "east", "uav": [16.0, 50.0, 25.0], "target": [60.0, 50.0, 0.0], "reward": -10.0, "branch": "not_visible", "obstacles": [[30.0, 60.0], [70.0, 44.0]] }
  ]
}"#;

#[test]
fn logs_from_sitl_replay_and_plot() {
    let dir = scratch_dir("viz_sitl_log");
    let log = dir.join("episode.json");
    std::fs::write(&log, SITL_LOG).unwrap();
    let page = dir.join("r.html");
    let out = tfdqn_ok(&["replay", "--log", s(&log), "--out", s(&page)]);
    assert!(
        out.contains("paper-n3.tfdqn on paper-n3, 4 ticks, visible 2"),
        "{out}"
    );
    let html = std::fs::read_to_string(&page).unwrap();
    assert!(
        html.contains(r#""source":"sitl""#) && html.contains("[70.0,44.0]"),
        "the page embeds the log"
    );
    tfdqn_ok(&[
        "plot",
        "trajectory",
        "--log",
        s(&log),
        "--out",
        s(&dir.join("t.png")),
    ]);

    check_err(
        &[
            "replay",
            "--log",
            s(&log),
            "--scenario",
            "paper-n3",
            "--out",
            s(&page),
        ],
        &["cannot be used with"],
    );
    std::fs::write(
        &log,
        SITL_LOG.replace(r#""action": "up""#, r#""action": "teleport""#),
    )
    .unwrap();
    check_err(
        &["replay", "--log", s(&log), "--out", s(&page)],
        &["`steps[1].action` = `teleport` is not a move"],
    );
    // A coordinate near f64's largest is refused by name, at once (it
    // made the plotter run for more than ten minutes).
    std::fs::write(
        &log,
        SITL_LOG.replace(
            r#""uav": [16.0, 50.0, 25.0]"#,
            r#""uav": [1e308, 50.0, 25.0]"#,
        ),
    )
    .unwrap();
    check_err(
        &[
            "plot",
            "trajectory",
            "--log",
            s(&log),
            "--out",
            s(&dir.join("t.png")),
        ],
        &["`steps[3]`", "within 1000000 m"],
    );
    std::fs::write(&log, &SITL_LOG[..200]).unwrap();
    check_err(
        &["replay", "--log", s(&log), "--out", s(&page)],
        &["not a valid episode log"],
    );
    check_err(
        &[
            "replay",
            "--log",
            s(&dir.join("absent.json")),
            "--out",
            s(&page),
        ],
        &["the episode log", "absent.json", "No such file"],
    );
}

#[test]
fn render_writes_frames_a_person_can_open_and_refuses_to_write_over_them() {
    let dir = scratch_dir("render");
    let out = dir.join("frames");
    let sheet = dir.join("sheet.png");
    let args = [
        "render",
        "--scenario",
        "paper-n3",
        "--seed",
        "2",
        "--frames",
        "3",
        "--every",
        "4",
        "--traffic",
        "5",
        "--sheet",
        s(&sheet),
        "--out",
        s(&out),
    ];
    let said = tfdqn_ok(&args);
    assert!(said.contains("wrote 3 frames of 96 x 96 pixels"), "{said}");
    let labels = std::fs::read_to_string(out.join("labels.csv")).unwrap();
    let rows: Vec<&str> = labels.lines().collect();
    assert_eq!(rows.len(), 4, "{labels}");
    assert!(rows[0].starts_with("file,tick,"), "{labels}");
    for (row, tick) in rows[1..].iter().zip([4, 8, 12]) {
        let file = format!("frame-{tick:05}.png");
        assert!(row.starts_with(&format!("{file},{tick},")), "{row}");
        assert_eq!(is_png(&out.join(&file)), (96, 96));
    }
    // Three frames a row, 4 pixels apart.
    assert_eq!(is_png(&sheet), (3 * 96 + 2 * 4, 96));
    // The same seed draws the same frames, bit for bit.
    let again = dir.join("again");
    tfdqn_ok(&[&args[..args.len() - 1], &[s(&again)]].concat());
    for tick in [4, 8, 12] {
        let file = format!("frame-{tick:05}.png");
        assert_eq!(
            std::fs::read(out.join(&file)).unwrap(),
            std::fs::read(again.join(&file)).unwrap()
        );
    }
    assert_eq!(
        labels,
        std::fs::read_to_string(again.join("labels.csv")).unwrap()
    );
    // A folder with frames in it is never written over.
    check_err(&args, &["not empty"]);
    check_err(
        &[
            "render",
            "--scenario",
            "paper-n3",
            "--frames",
            "0",
            "--out",
            s(&dir.join("zero")),
        ],
        &["--frames"],
    );
    check_err(
        &[
            "render",
            "--scenario",
            "paper-n3",
            "--traffic",
            "99",
            "--out",
            s(&dir.join("many")),
        ],
        &["--traffic"],
    );
    check_err(
        &[
            "render",
            "--scenario",
            "paper-n3",
            "--frames",
            "65",
            "--sheet",
            s(&sheet),
            "--out",
            s(&dir.join("big")),
        ],
        &["--sheet holds at most 64 frames"],
    );
    assert!(!dir.join("zero").exists() && !dir.join("many").exists() && !dir.join("big").exists());
}
