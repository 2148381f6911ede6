//! Writing results: text and JSON to standard output, files never
//! half-written and never replacing a device.
//!
//! Standard output is written through [`crate::outln!`] and [`crate::out!`],
//! which return an error instead of panicking as `println!` does when
//! standard output is closed or full (`tfdqn scenarios > /dev/full`). A
//! closed pipe (`tfdqn eval ... | head -1`) is not a failure: `main` ends
//! quietly with status 0, as ripgrep and other Unix filters do
//! ([`is_broken_pipe`]).

use std::io::Write;
use std::path::Path;

use anyhow::Context as _;

/// `println!` that returns `anyhow::Result<()>` instead of panicking.
#[macro_export]
macro_rules! outln {
    ($($arg:tt)*) => {
        $crate::output::write_stdout(format_args!("{}\n", format_args!($($arg)*)))
    };
}

/// `print!` that returns `anyhow::Result<()>` instead of panicking.
#[macro_export]
macro_rules! out {
    ($($arg:tt)*) => {
        $crate::output::write_stdout(format_args!($($arg)*))
    };
}

/// Writes `args` to standard output (locked, so lines do not interleave).
pub fn write_stdout(args: std::fmt::Arguments<'_>) -> anyhow::Result<()> {
    let mut stdout = std::io::stdout().lock();
    stdout
        .write_fmt(args)
        .and_then(|()| stdout.flush())
        .context("cannot write to standard output")
}

/// Whether `e` is, at its root, a write to a pipe whose reader has gone.
pub fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|cause| {
        cause
            .downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

/// Write `value` as pretty JSON to `dest`: `-` is standard output, anything
/// else a file path written through a temporary file and a rename.
pub fn write_json(dest: &str, value: &serde_json::Value) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(value)? + "\n";
    if dest == "-" {
        return crate::out!("{text}");
    }
    write_atomic(Path::new(dest), text.as_bytes())
}

/// What a command with `--json` prints and writes: its `table` alone
/// without it, its JSON `value` alone onto standard output for `--json -`,
/// and both for a file path (the table made only if it is printed).
pub fn table_and_json(
    json: Option<&str>,
    table: impl FnOnce() -> String,
    value: &serde_json::Value,
) -> anyhow::Result<()> {
    match json {
        Some("-") => write_json("-", value),
        Some(path) => {
            crate::out!("{}", table())?;
            write_json(path, value).with_context(|| format!("writing {path}"))
        }
        None => crate::out!("{}", table()),
    }
}

/// Write `bytes` to `path` atomically: a temporary file beside it, then a
/// rename. One implementation for the whole workspace, the trainer's (its
/// checkpoints need it and it cannot depend on this binary).
pub use trainer::checkpoint::write_atomic;

/// `dir` for a command's outputs (its `--out`): created, with its
/// parents, if it does not exist; refused if it is not a folder or holds
/// anything, so that no earlier run's files are replaced or mixed in.
pub fn fresh_dir(dir: &Path) -> anyhow::Result<()> {
    if dir.exists() {
        anyhow::ensure!(
            dir.is_dir(),
            "{} is not a folder: give another --out",
            dir.display()
        );
        let mut entries = std::fs::read_dir(dir)
            .with_context(|| format!("cannot read the folder {}", dir.display()))?;
        anyhow::ensure!(
            entries.next().is_none(),
            "{} already exists and is not empty: give another --out",
            dir.display()
        );
    }
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))
}

/// A progress bar on standard error, hidden with `quiet`.
pub fn progress(len: u64, quiet: bool, what: &str) -> indicatif::ProgressBar {
    if quiet {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(len);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} ({eta})")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    bar.set_message(what.to_string());
    bar
}
