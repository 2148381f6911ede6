//! Reading a training run's `metrics.csv`.
//!
//! The trainer writes one [`EpisodeRow`] per training episode
//! (`trainer::metrics`); this reads them back through the same type, with
//! the csv crate. Columns are found by name, so a trainer may add columns
//! after these; a missing one is an error that names it. `loss` may be
//! empty or `NaN` before learning starts. A trainer appends rows while we
//! read, so an unterminated last line that does not parse is skipped, not
//! an error; any other bad row is an error naming its line and column.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context};
use csv::{DeserializeErrorKind, ErrorKind, StringRecord};
pub use trainer::metrics::EpisodeRow;

/// A run: its name (for legends) and its rows.
#[derive(Clone, Debug, PartialEq)]
pub struct Run {
    /// The run directory's name, or the CSV file's stem if it has no directory.
    pub name: String,
    /// The CSV file read.
    pub path: PathBuf,
    /// One row per episode, in file order.
    pub rows: Vec<EpisodeRow>,
    /// A last line without its newline was skipped (the trainer was writing it).
    pub skipped_partial_line: bool,
}

/// Largest `metrics.csv` read, bytes: about 10 million episodes' rows.
pub const MAX_METRICS_BYTES: u64 = 1 << 30;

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
    let text = base::input_file::read_to_string(&path, MAX_METRICS_BYTES)?;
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
pub fn parse(text: &str) -> anyhow::Result<(Vec<EpisodeRow>, bool)> {
    if text.is_empty() {
        bail!("the file is empty: no header, no episodes")
    }
    // Where an unterminated last line starts: a row from there may be half written.
    let partial_from = if text.ends_with('\n') {
        text.len()
    } else {
        text.rfind('\n').map_or(0, |i| i + 1)
    };
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let header = reader
        .headers()
        .context("cannot read the header line")?
        .clone();
    let missing: Vec<&str> = EpisodeRow::COLUMNS
        .into_iter()
        .filter(|want| !header.iter().any(|name| name == *want))
        .collect();
    if !missing.is_empty() {
        bail!(
            "the header lacks the column(s) {} (expected {})",
            missing.join(", "),
            EpisodeRow::COLUMNS.join(",")
        );
    }
    let mut rows = Vec::new();
    let mut skipped = false;
    for record in reader.records() {
        let (pos, row) = match record {
            Ok(record) => (record.position().cloned(), row(&record, &header)),
            Err(e) => (e.position().cloned(), Err(read_error(&e))),
        };
        let Some(pos) = pos else {
            // The reader gives every record and every record error a position.
            bail!("a row the csv reader could not place: {row:?}")
        };
        match row {
            Ok(row) => rows.push(row),
            Err(_) if pos.byte() >= partial_from as u64 => skipped = true,
            Err(e) => return Err(e.context(format!("line {}", pos.line()))),
        }
    }
    if rows.is_empty() {
        bail!("no episodes yet: the file has a header but no rows");
    }
    Ok((rows, skipped))
}

/// One record as a row: every figure a number, the plotted ones finite.
fn row(record: &StringRecord, header: &StringRecord) -> anyhow::Result<EpisodeRow> {
    let row: EpisodeRow = record.deserialize(Some(header)).map_err(|e| {
        let ErrorKind::Deserialize { err, .. } = e.kind() else {
            return read_error(&e);
        };
        let field = err.field().map_or(usize::MAX, |i| i as usize);
        let column = header.get(field).unwrap_or("?");
        let text = record.get(field).unwrap_or("");
        match err.kind() {
            DeserializeErrorKind::ParseInt(_) => {
                anyhow!("column {column}: `{text}` is not a whole number")
            }
            DeserializeErrorKind::ParseFloat(_) => {
                anyhow!("column {column}: `{text}` is not a number")
            }
            other => anyhow!("column {column}: `{text}`: {other}"),
        }
    })?;
    // `inf` reads as a float, but the trainer never writes one and a plot cannot show it.
    for (column, text) in header.iter().zip(record.iter()) {
        let plotted = column != "loss" && EpisodeRow::COLUMNS.contains(&column);
        if plotted && text.parse::<f64>().is_ok_and(|v| !v.is_finite()) {
            bail!("column {column}: `{text}` is not a finite number");
        }
    }
    Ok(row)
}

/// A record the csv crate could not read.
fn read_error(e: &csv::Error) -> anyhow::Error {
    match e.kind() {
        ErrorKind::UnequalLengths {
            expected_len, len, ..
        } => anyhow!("{len} fields where the header has {expected_len}"),
        _ => anyhow!("{e}"),
    }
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
            EpisodeRow {
                episode: 2,
                steps: 480,
                epsilon: 0.8,
                avg_distance_m: 20.25,
                visible_steps: 200,
                reward: 150.5,
                collisions: 0,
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
        check_error(&EpisodeRow::COLUMNS.join(","), "no episodes yet");
        check_error(
            &format!("{}\n1,500,0.5,abc,1,1,0,\n", EpisodeRow::COLUMNS.join(",")),
            "line 2: column avg_distance: `abc` is not a number",
        );
        check_error(
            &format!("{}\n1,500,0.5\n", EpisodeRow::COLUMNS.join(",")),
            "line 2: 3 fields where the header has 8",
        );
        check_error(
            &format!("{}\n-1,500,0.5,1,1,1,0,\n", EpisodeRow::COLUMNS.join(",")),
            "column episode",
        );
        check_error(
            &format!("{}\n1,500,0.5,inf,1,1,0,\n", EpisodeRow::COLUMNS.join(",")),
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
