//! `tfdqn docs`: the command that checks (`--check`) or rewrites (`--write`)
//! the docs' figures; the design, and the work, are in [`crate::docs`].

use std::path::PathBuf;

use anyhow::{bail, Context};

use crate::docs::process_repo;
use crate::output;

/// Arguments of `tfdqn docs`.
#[derive(clap::Args, Debug)]
#[command(group(clap::ArgGroup::new("mode").required(true).args(["check", "write"])))]
pub struct Args {
    /// Exit non-zero, naming file, line and both values, where a doc's figure is not its data's.
    #[arg(long)]
    pub check: bool,
    /// Rewrite the generated parts of the docs from their data, in place (atomically).
    #[arg(long)]
    pub write: bool,
    /// The repository root.
    #[arg(long, default_value = ".")]
    pub root: PathBuf,
}

/// Run `tfdqn docs`.
pub fn run(a: &Args) -> anyhow::Result<()> {
    if !a.root.join("Cargo.toml").is_file() || !a.root.join("README.md").is_file() {
        bail!(
            "{} is not the repository root (no Cargo.toml and README.md): run from the root or give --root",
            a.root.display()
        );
    }
    let report = process_repo(&a.root)?;
    if a.write {
        for (rel, text) in &report.rewritten {
            output::write_atomic(&a.root.join(rel), text.as_bytes())
                .with_context(|| format!("writing {rel}"))?;
            crate::outln!("rewrote {rel}")?;
        }
        crate::outln!(
            "{} docs, {} figures and blocks, {} rewritten",
            report.docs,
            report.figures,
            report.rewritten.len()
        )?;
        return Ok(());
    }
    if report.mismatches.is_empty() {
        crate::outln!(
            "{} docs, {} figures and blocks: all agree with their data",
            report.docs,
            report.figures
        )?;
        return Ok(());
    }
    for m in &report.mismatches {
        eprintln!("{m}");
    }
    bail!(
        "{} figures in the docs disagree with their data; `tfdqn docs --write` rewrites them from it",
        report.mismatches.len()
    )
}
