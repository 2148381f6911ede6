//! The run folder's two CSV files, one serde row type each.
//!
//! | file | row | columns |
//! |---|---|---|
//! | `metrics.csv` | [`EpisodeRow`] | [`EpisodeRow::COLUMNS`] (the metrics of docs/training.md) |
//! | `validation.csv` | [`ValidationRow`] | [`ValidationRow::COLUMNS`] |
//!
//! Both are written through the `csv` crate, with `\n` line ends and a
//! header line written once when the run folder is made; rows are then
//! appended a round at a time ([`to_csv`]). `tfdqn plot` reads
//! `metrics.csv` back through the same [`EpisodeRow`], so the writer and
//! the reader cannot drift apart.
//!
//! Floats are written with a fixed number of decimals (the figures of
//! every run made so far): the text is for people and plots, the exact
//! values live in the checkpoints.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// One `metrics.csv` row: a finished training episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRow {
    /// Training episode index (0-based).
    pub episode: u64,
    /// Environment steps of the whole run when its round ended.
    pub steps: u64,
    /// The exploration probability it was flown with.
    #[serde(serialize_with = "six_decimals")]
    pub epsilon: f64,
    /// Mean horizontal UAV-target distance, metres.
    #[serde(rename = "avg_distance", serialize_with = "four_decimals")]
    pub avg_distance_m: f64,
    /// Steps with the target visible.
    pub visible_steps: u32,
    /// The world's own reward, summed (never the scaled one).
    #[serde(serialize_with = "three_decimals")]
    pub reward: f64,
    /// Steps in collision.
    pub collisions: u32,
    /// Mean TD loss of the gradient steps in its round: empty before
    /// learning starts. Read back, a non-finite loss (`NaN`) is `None` too.
    #[serde(serialize_with = "loss_text", deserialize_with = "finite_or_none")]
    pub loss: Option<f64>,
}

impl EpisodeRow {
    /// The columns, in the order they are written (the serde field names;
    /// a test pins them to what the writer writes).
    pub const COLUMNS: [&'static str; 8] = [
        "episode",
        "steps",
        "epsilon",
        "avg_distance",
        "visible_steps",
        "reward",
        "collisions",
        "loss",
    ];
}

/// One `validation.csv` row: a validation of a snapshot of the online network.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ValidationRow {
    /// Environment steps when the snapshot was taken.
    pub env_steps: u64,
    /// Mean visible steps over the validation episodes.
    #[serde(serialize_with = "shortest")]
    pub visible_steps: f64,
    /// Validation episodes with a collision.
    pub collision_episodes: u64,
    /// Mean world's reward over the validation episodes (what
    /// `objective = "paper"` ranks by).
    #[serde(serialize_with = "shortest")]
    pub reward: f64,
    /// Whether it became the best so far (the one exported).
    pub best: bool,
}

impl ValidationRow {
    /// The columns, in the order they are written.
    pub const COLUMNS: [&'static str; 5] = [
        "env_steps",
        "visible_steps",
        "collision_episodes",
        "reward",
        "best",
    ];
}

/// The header line of a file whose rows have `columns`.
pub fn header_csv(columns: &[&str]) -> Vec<u8> {
    let mut w = writer();
    w.write_record(columns).expect("writing to memory");
    w.into_inner().expect("writing to memory")
}

/// Rows as CSV lines, without a header, each ending in `\n`.
pub fn to_csv<R: Serialize>(rows: &[R]) -> Vec<u8> {
    let mut w = writer();
    for row in rows {
        // Rows of numbers and booleans into memory: nothing can fail.
        w.serialize(row).expect("a row of plain fields");
    }
    w.into_inner().expect("writing to memory")
}

fn writer() -> csv::Writer<Vec<u8>> {
    csv::WriterBuilder::new()
        .has_headers(false)
        .terminator(csv::Terminator::Any(b'\n'))
        .from_writer(Vec::new())
}

fn decimals<S: Serializer>(x: f64, digits: usize, s: S) -> Result<S::Ok, S::Error> {
    s.collect_str(&format_args!("{x:.digits$}"))
}

fn three_decimals<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
    decimals(*x, 3, s)
}

fn four_decimals<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
    decimals(*x, 4, s)
}

fn six_decimals<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
    decimals(*x, 6, s)
}

/// Rust's `Display`: the shortest text that reads back as the same value,
/// without the `.0` the csv crate would add to a whole number.
fn shortest<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
    s.collect_str(x)
}

/// Six significant decimals in scientific notation (`1.234567e-3`), or empty.
fn loss_text<S: Serializer>(loss: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
    match loss {
        Some(l) => s.collect_str(&format_args!("{l:.6e}")),
        None => s.serialize_none(),
    }
}

fn finite_or_none<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.filter(|l| l.is_finite()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn episode(loss: Option<f64>) -> EpisodeRow {
        EpisodeRow {
            episode: 3,
            steps: 2_000,
            epsilon: 0.25,
            avg_distance_m: 12.345678,
            visible_steps: 400,
            reward: -1.5,
            collisions: 1,
            loss,
        }
    }

    /// The exact text of the trainer's rows (the format every run so far was
    /// written in), and the same rows read back.
    #[test]
    fn rows_are_written_as_before_and_read_back() {
        let rows = [episode(Some(0.000123456789)), episode(None)];
        let text = String::from_utf8(to_csv(&rows)).unwrap();
        assert_eq!(
            text,
            "3,2000,0.250000,12.3457,400,-1.500,1,1.234568e-4\n\
             3,2000,0.250000,12.3457,400,-1.500,1,\n"
        );
        let header = String::from_utf8(header_csv(&EpisodeRow::COLUMNS)).unwrap();
        assert_eq!(
            header,
            "episode,steps,epsilon,avg_distance,visible_steps,reward,collisions,loss\n"
        );
        let back: Vec<EpisodeRow> = csv::Reader::from_reader((header + &text).as_bytes())
            .deserialize()
            .collect::<Result<_, _>>()
            .unwrap();
        assert_eq!(back[0].avg_distance_m, 12.3457);
        assert_eq!(back[0].loss, Some(1.234568e-4));
        assert_eq!(
            back[1],
            EpisodeRow {
                avg_distance_m: 12.3457,
                ..episode(None)
            }
        );

        let v = ValidationRow {
            env_steps: 400,
            visible_steps: 200.0,
            collision_episodes: 0,
            best: true,
            reward: 1234.5,
        };
        let half = ValidationRow {
            visible_steps: 12.5,
            best: false,
            ..v.clone()
        };
        assert_eq!(
            String::from_utf8(to_csv(&[v, half])).unwrap(),
            "400,200,0,1234.5,true\n400,12.5,0,1234.5,false\n"
        );
    }

    /// `COLUMNS` are the serde field names, in order: what the csv crate
    /// itself would write as the header.
    #[test]
    fn columns_are_the_field_names() {
        fn serde_header<R: Serialize>(row: &R) -> String {
            let mut w = csv::WriterBuilder::new()
                .terminator(csv::Terminator::Any(b'\n'))
                .from_writer(Vec::new());
            w.serialize(row).unwrap();
            let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
            text.lines().next().unwrap().to_string()
        }
        assert_eq!(serde_header(&episode(None)), EpisodeRow::COLUMNS.join(","));
        let v = ValidationRow {
            env_steps: 1,
            visible_steps: 1.0,
            collision_episodes: 0,
            best: false,
            reward: 0.0,
        };
        assert_eq!(serde_header(&v), ValidationRow::COLUMNS.join(","));
    }

    #[test]
    fn a_nan_loss_reads_as_none() {
        let text = format!("{}\n0,1,1,1,1,1,0,NaN\n", EpisodeRow::COLUMNS.join(","));
        let row: EpisodeRow = csv::Reader::from_reader(text.as_bytes())
            .deserialize()
            .next()
            .unwrap()
            .unwrap();
        assert_eq!(row.loss, None);
    }
}
