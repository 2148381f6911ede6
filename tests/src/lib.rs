//! Helpers for the end-to-end tests in `tests/tests/`: find and run the
//! `tfdqn` binary that `.ci/run` (or `cargo build -p tfdqn-tools`) built.

use std::path::PathBuf;
use std::process::{Command, Output};

/// Path of the `tfdqn` binary of the same profile as this test.
///
/// Test executables live in `target/<profile>/deps/`; the binary is one
/// folder up. Panics with the command to run when it is missing, so a test
/// never passes without having run the binary.
pub fn tfdqn_bin() -> PathBuf {
    let exe = std::env::current_exe().expect("the test knows its own path");
    let profile_dir = exe
        .parent()
        .and_then(|deps| deps.parent())
        .expect("target/<profile>/deps/<test>");
    let bin = profile_dir.join(format!("tfdqn{}", std::env::consts::EXE_SUFFIX));
    assert!(
        bin.exists(),
        "{} is missing: build it first with `cargo build -p tfdqn-tools` (add --release for release tests)",
        bin.display()
    );
    bin
}

/// Run `tfdqn` with `args`.
pub fn tfdqn(args: &[&str]) -> Output {
    Command::new(tfdqn_bin())
        .args(args)
        .output()
        .expect("tfdqn runs")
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

/// Run `tfdqn` and demand failure; returns standard error.
pub fn tfdqn_err(args: &[&str]) -> String {
    let out = tfdqn(args);
    assert!(!out.status.success(), "tfdqn {args:?} should have failed");
    let err = String::from_utf8(out.stderr).expect("utf-8 output");
    assert!(!err.contains("panicked"), "tfdqn {args:?} panicked: {err}");
    err
}

/// A fresh empty directory under the target dir for one test's files.
pub fn scratch_dir(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("the test knows its own path");
    let dir = exe.parent().expect("deps dir").join("scratch").join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("can create a scratch dir");
    dir
}
