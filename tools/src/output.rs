//! Writing results: JSON to stdout or to a file, never half-written.

use std::io::Write;
use std::path::Path;

/// Write `value` as pretty JSON to `dest`: `-` is standard output, anything
/// else a file path written through a temporary file and a rename.
pub fn write_json(dest: &str, value: &serde_json::Value) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(value)? + "\n";
    if dest == "-" {
        std::io::stdout().write_all(text.as_bytes())?;
        return Ok(());
    }
    write_atomic(Path::new(dest), text.as_bytes())
}

/// Write `bytes` to `path` atomically: a temporary file beside it, then a
/// rename. One implementation for the whole workspace, the trainer's (its
/// checkpoints need it and it cannot depend on this binary).
pub use trainer::checkpoint::write_atomic;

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
