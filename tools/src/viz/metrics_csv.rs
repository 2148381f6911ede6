//! Reading a training run's `metrics.csv`.
//!
//! The trainer writes one row per training episode under the header
//! [`HEADER`]. Columns are found by name, so a trainer may add columns
//! after these; a missing one is an error that names it. `loss` may be empty
//! or `NaN` before learning starts.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};

/// The columns `plot curves` needs, in the order the trainer writes them.
pub const HEADER: [&str; 8] = [
    "episode",
    "steps",
    "epsilon",
    "avg_distance",
    "visible_steps",
    "reward",
    "collisions",
    "loss",
];

/// One training episode.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Row {
    /// Episode index, from 0 or 1 as the trainer counts.
    pub episode: u64,
    /// Ticks the episode lasted.
    pub steps: u64,
    /// Exploration probability during the episode.
    pub epsilon: f64,
    /// Mean horizontal UAV-target distance, metres.
    pub avg_distance_m: f64,
    /// Ticks with the target visible.
    pub visible_steps: f64,
    /// Sum of the episode's rewards.
    pub reward: f64,
    /// Ticks spent in collision.
    pub collisions: f64,
    /// Mean TD loss, if the learner has started.
    pub loss: Option<f64>,
}

/// A run: its name (for legends) and its rows.
#[derive(Clone, Debug, PartialEq)]
pub struct Run {
    /// The run directory's name, or the CSV file's stem if it has no directory.
    pub name: String,
    /// The CSV file read.
    pub path: PathBuf,
    /// One row per episode, in file order.
    pub rows: Vec<Row>,
    /// A last line without its newline was skipped (the trainer was writing it).
    pub skipped_partial_line: bool,
}

/// Read a run: a run directory holding `metrics.csv`, or such a file itself.
pub fn load_run(arg: &Path) -> anyhow::Result<Run> {
    let path = if arg.is_dir() {
        arg.join("metrics.csv")
    } else {
        arg.to_path_buf()
    };
    if arg.is_dir() && !path.is_file() {
        bail!(
            "{} is not a training run: it has no metrics.csv",
            arg.display()
        );
    }
    if !path.exists() {
        bail!(
            "{} does not exist (give a run directory or its metrics.csv)",
            arg.display()
        );
    }
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let (rows, skipped_partial_line) =
        parse(&text).with_context(|| format!("in {}", path.display()))?;
    let name = run_name(arg, &path);
    Ok(Run {
        name,
        path,
        rows,
        skipped_partial_line,
    })
}

/// A short name for legends: the run directory's name.
fn run_name(arg: &Path, csv: &Path) -> String {
    let dir = if arg.is_dir() {
        Some(arg)
    } else {
        csv.parent().filter(|p| !p.as_os_str().is_empty())
    };
    let name = |p: &Path| {
        let canonical = p.canonicalize().unwrap_or_else(|_| p.to_path_buf());
        canonical
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
    };
    dir.and_then(name)
        .or_else(|| csv.file_stem().map(|s| s.to_string_lossy().into_owned()))
        .unwrap_or_else(|| "run".to_string())
}

/// Parse the text of a `metrics.csv`. Returns the rows, and whether an
/// unterminated, unparsable last line was skipped: a trainer appends rows
/// while we read, so the last one may be half written.
pub fn parse(text: &str) -> anyhow::Result<(Vec<Row>, bool)> {
    let mut lines = text.split_inclusive('\n').enumerate();
    let Some((_, header)) = lines.next() else {
        bail!("the file is empty: no header, no episodes")
    };
    let names: Vec<&str> = header.trim_end().split(',').map(str::trim).collect();
    let mut index = [0usize; HEADER.len()];
    let missing: Vec<&str> = HEADER
        .iter()
        .zip(index.iter_mut())
        .filter_map(|(want, idx)| match names.iter().position(|n| n == want) {
            Some(i) => {
                *idx = i;
                None
            }
            None => Some(*want),
        })
        .collect();
    if !missing.is_empty() {
        bail!(
            "the header lacks the column(s) {} (expected {})",
            missing.join(", "),
            HEADER.join(",")
        );
    }
    let mut rows = Vec::new();
    let mut skipped = false;
    for (i, raw) in lines {
        let line_no = i + 1;
        let complete = raw.ends_with('\n');
        let line = raw.trim_end();
        if line.is_empty() {
            continue;
        }
        match parse_row(line, &names, &index) {
            Ok(row) => rows.push(row),
            Err(_) if !complete => skipped = true,
            Err(e) => return Err(e.context(format!("line {line_no}"))),
        }
    }
    if rows.is_empty() {
        bail!("no episodes yet: the file has a header but no rows");
    }
    Ok((rows, skipped))
}

fn parse_row(line: &str, names: &[&str], index: &[usize; HEADER.len()]) -> anyhow::Result<Row> {
    let fields: Vec<&str> = line.split(',').map(str::trim).collect();
    if fields.len() != names.len() {
        bail!(
            "{} fields where the header has {}",
            fields.len(),
            names.len()
        );
    }
    let get = |col: usize| fields[index[col]];
    let number = |col: usize| -> anyhow::Result<f64> {
        let s = get(col);
        s.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .with_context(|| format!("column {}: `{s}` is not a number", HEADER[col]))
    };
    let integer = |col: usize| -> anyhow::Result<u64> {
        let s = get(col);
        s.parse::<u64>()
            .with_context(|| format!("column {}: `{s}` is not a whole number", HEADER[col]))
    };
    let loss = match get(7) {
        "" => None,
        s => {
            let v = s
                .parse::<f64>()
                .with_context(|| format!("column loss: `{s}` is not a number"))?;
            v.is_finite().then_some(v)
        }
    };
    Ok(Row {
        episode: integer(0)?,
        steps: integer(1)?,
        epsilon: number(2)?,
        avg_distance_m: number(3)?,
        visible_steps: number(4)?,
        reward: number(5)?,
        collisions: number(6)?,
        loss,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = "episode,steps,epsilon,avg_distance,visible_steps,reward,collisions,loss\n\
                        0,500,1.0,40.5,12,-300.5,0,\n\
                        1,500,0.9,35.0,40,-120,1,NaN\n\
                        2,480,0.8,20.25,200,150.5,0,0.125\n";

    fn check_error(text: &str, expected: &str) {
        let err = format!("{:#}", parse(text).unwrap_err());
        assert!(err.contains(expected), "expected `{expected}` in `{err}`");
    }

    #[test]
    fn reads_the_trainers_format() {
        let (rows, skipped) = parse(GOOD).unwrap();
        assert!(!skipped);
        assert_eq!(rows.len(), 3);
        assert_eq!(
            rows[2],
            Row {
                episode: 2,
                steps: 480,
                epsilon: 0.8,
                avg_distance_m: 20.25,
                visible_steps: 200.0,
                reward: 150.5,
                collisions: 0.0,
                loss: Some(0.125)
            }
        );
        assert_eq!(rows[0].loss, None);
        assert_eq!(rows[1].loss, None);
    }

    #[test]
    fn columns_are_found_by_name() {
        let text = "loss,reward,extra,episode,steps,epsilon,avg_distance,visible_steps,collisions\n0.5,10,x,7,500,0.3,12,100,0\n";
        let (rows, _) = parse(text).unwrap();
        assert_eq!(rows[0].episode, 7);
        assert_eq!(rows[0].reward, 10.0);
        assert_eq!(rows[0].loss, Some(0.5));
    }

    #[test]
    fn a_half_written_last_line_is_skipped() {
        let text = format!("{GOOD}3,500,0.7,1");
        let (rows, skipped) = parse(&text).unwrap();
        assert_eq!(rows.len(), 3);
        assert!(skipped);
    }

    #[test]
    fn bad_files_say_what_is_wrong() {
        check_error("", "empty");
        check_error(
            "episode,steps,epsilon\n1,2,3\n",
            "lacks the column(s) avg_distance, visible_steps, reward, collisions, loss",
        );
        check_error(&HEADER.join(","), "no episodes yet");
        check_error(
            &format!("{}\n1,500,0.5,abc,1,1,0,\n", HEADER.join(",")),
            "line 2: column avg_distance: `abc` is not a number",
        );
        check_error(
            &format!("{}\n1,500,0.5\n", HEADER.join(",")),
            "line 2: 3 fields where the header has 8",
        );
        check_error(
            &format!("{}\n-1,500,0.5,1,1,1,0,\n", HEADER.join(",")),
            "column episode",
        );
        check_error(
            &format!("{}\n1,500,0.5,inf,1,1,0,\n", HEADER.join(",")),
            "column avg_distance",
        );
    }

    #[test]
    fn run_directory_without_metrics_is_refused() {
        let dir = std::env::temp_dir().join(format!("tfdqn-metrics-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let err = load_run(&dir).unwrap_err().to_string();
        assert!(err.contains("has no metrics.csv"), "{err}");
        std::fs::write(dir.join("metrics.csv"), GOOD).unwrap();
        let run = load_run(&dir).unwrap();
        assert_eq!(run.rows.len(), 3);
        assert!(run.name.starts_with("tfdqn-metrics-test-"), "{}", run.name);
        let direct = load_run(&dir.join("metrics.csv")).unwrap();
        assert_eq!(direct.name, run.name);
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(load_run(&dir)
            .unwrap_err()
            .to_string()
            .contains("does not exist"));
    }
}
