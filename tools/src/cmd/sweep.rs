//! `tfdqn sweep`: a sweep file's recipes x seeds as Ray tasks, through the
//! Python package's runner (`tfdqn-sweep`, docs/sweeps.md).
//!
//! The scheduling is Ray's, and Ray is a Python library, so the runner is
//! Python; this subcommand only finds it and hands it the arguments as they
//! came, with this very binary as every trial's trainer (`$TFDQN`, which
//! an explicit `--tfdqn PATH` overrides). The runner's exit status is ours:
//! 0 every trial done, 1 a trial failed, 2 a bad sweep file or argument.

use std::ffi::OsString;
use std::io::ErrorKind;
use std::process::{Command, ExitCode};

use anyhow::{bail, Context};

/// The runner's name, as the wheel installs it (python/pyproject.toml).
const RUNNER: &str = "tfdqn-sweep";

/// Arguments of `tfdqn sweep`: those of `tfdqn-sweep`, passed on unparsed.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// FILE --out DIR [--address HOST:PORT] [--workers N] [--tfdqn PATH]
    /// (`tfdqn-sweep --help`, docs/sweeps.md)
    #[arg(trailing_var_arg = true, allow_hyphen_values = true, required = true)]
    args: Vec<OsString>,
}

/// Run `tfdqn sweep`: the runner's exit status, or why it could not run.
pub fn run(args: &Args) -> anyhow::Result<ExitCode> {
    let mut runner = Command::new(RUNNER);
    runner.args(&args.args);
    if std::env::var_os("TFDQN").is_none() {
        let me =
            std::env::current_exe().context("the path of this tfdqn binary, for the trials")?;
        runner.env("TFDQN", me);
    }
    let status = match runner.status() {
        Ok(status) => status,
        Err(e) if e.kind() == ErrorKind::NotFound => bail!(
            "`tfdqn sweep` runs the Python package's `{RUNNER}`, and there is none on PATH: install the \
             wheel with its `sweep` extra into the active environment (docs/python.md, \"Installing\"; \
             docs/sweeps.md)"
        ),
        Err(e) => return Err(e).with_context(|| format!("could not start `{RUNNER}`")),
    };
    match status.code() {
        // A status past 255 cannot be ours; it is a failure all the same.
        Some(code) => Ok(ExitCode::from(u8::try_from(code).unwrap_or(1))),
        None => bail!("`{RUNNER}` was stopped by a signal ({status})"),
    }
}
