//! Helpers shared by the end-to-end tests in `tests/`: run the `tfdqn`
//! binary that Cargo builds for these tests (`CARGO_BIN_EXE_tfdqn`), check
//! its output, and give each test a scratch folder.
//!
//! A plain `cargo test -p tfdqn-tools` (or `--workspace`) builds the binary
//! first; nothing has to be built by hand.

#![allow(dead_code, reason = "each test binary uses only some of the helpers")]

use std::io::{BufRead, BufReader, Lines};
use std::path::PathBuf;
use std::process::{Child, ChildStdout, Command, Output, Stdio};

/// The `tfdqn` binary of the same build as the test.
pub const TFDQN: &str = env!("CARGO_BIN_EXE_tfdqn");

/// A path relative to the repository root (the workspace folder).
pub fn repo_path(relative: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(relative)
}

/// Run `tfdqn` with `args`.
pub fn tfdqn(args: &[&str]) -> Output {
    Command::new(TFDQN).args(args).output().expect("tfdqn runs")
}

/// Run `tfdqn` and demand success; returns standard output.
pub fn tfdqn_ok(args: &[&str]) -> String {
    let out = tfdqn(args);
    assert!(
        out.status.success(),
        "tfdqn {args:?} failed: {}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("utf-8 output")
}

/// Run `tfdqn` and demand a clear error: a non-zero exit, no panic, and
/// standard error naming every one of `expected`.
///
/// The one check of every error case: the tools' invariant is that bad input
/// is a clear error and a non-zero exit, never a panic.
pub fn check_err(args: &[&str], expected: &[&str]) {
    let out = tfdqn(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success(),
        "tfdqn {args:?} should have failed; stderr:\n{err}"
    );
    assert!(
        out.status.code().is_some(),
        "tfdqn {args:?} was killed ({}) instead of exiting; stderr:\n{err}",
        out.status
    );
    assert!(!err.contains("panicked"), "tfdqn {args:?} panicked:\n{err}");
    let missing: Vec<&str> = expected
        .iter()
        .copied()
        .filter(|want| !err.contains(want))
        .collect();
    assert!(
        missing.is_empty(),
        "tfdqn {args:?}: stderr does not name {missing:?}:\n{err}"
    );
}

/// A fresh empty folder for one test's files, under Cargo's scratch folder
/// for integration tests (`target/tmp`).
pub fn scratch_dir(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("tfdqn-tools")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("can create a scratch dir");
    dir
}

/// `.venv/bin/python` with `modules` importable (`import {modules}`), or a
/// loud failure saying how to get them.
pub fn python(modules: &str) -> PathBuf {
    let py = repo_path(".venv/bin/python");
    let ok = py.exists()
        && Command::new(&py)
            .args(["-c", &format!("import {modules}")])
            .status()
            .is_ok_and(|s| s.success());
    assert!(
        ok,
        "{modules} not installed in {}: run `bash tests/pymavlink/setup.sh` (.ci/run does){}",
        py.display(),
        if std::env::var_os("CI").is_some() {
            " — CI must install it before the tests"
        } else {
            ""
        }
    );
    py
}

/// Kills a child when the test ends, pass or fail.
pub struct Killed(pub Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `tfdqn sitl vehicle --scenario paper-n3 --listen 127.0.0.1:0 ARGS`
/// and returns it, the address it bound (its first line says) and the rest
/// of its standard output.
pub fn vehicle(args: &[&str]) -> (Killed, String, Lines<BufReader<ChildStdout>>) {
    vehicle_on("paper-n3", args)
}

/// [`vehicle`] flying `scenario`.
pub fn vehicle_on(
    scenario: &str,
    args: &[&str],
) -> (Killed, String, Lines<BufReader<ChildStdout>>) {
    let mut child = Command::new(TFDQN)
        .args([
            "sitl",
            "vehicle",
            "--scenario",
            scenario,
            "--listen",
            "127.0.0.1:0",
        ])
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("tfdqn sitl vehicle starts");
    let stdout = child.stdout.take().expect("piped stdout");
    let guard = Killed(child);
    let mut lines = BufReader::new(stdout).lines();
    let first = lines.next().expect("a first line").expect("utf-8");
    let addr = first
        .split_whitespace()
        .skip_while(|w| *w != "udp")
        .nth(1)
        .unwrap_or_else(|| panic!("no address in {first:?}"))
        .to_owned();
    (guard, addr, lines)
}
