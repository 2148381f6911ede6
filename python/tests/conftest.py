"""Shared fixtures: the repository, the `tfdqn` binary, scenario files."""

import os
from pathlib import Path

import pytest

from scenario_files import ROOT, scenario_text, with_field


@pytest.fixture(scope="session")
def tfdqn_bin() -> Path:
    """The release `tfdqn` binary the CLI comparisons run: `$TFDQN`, else
    `release/tfdqn` under `$CARGO_TARGET_DIR` or the workspace's `target/`
    (`cargo build --release` makes it; `.ci/run` has, by the time pytest
    runs). A missing binary fails the tests that need it."""
    if "TFDQN" in os.environ:
        path = Path(os.environ["TFDQN"])
    else:
        target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
        path = target / "release" / "tfdqn"
    if not path.is_file():
        pytest.fail(f"no tfdqn binary at {path}: run `cargo build --release` first or set TFDQN")
    return path


@pytest.fixture()
def short_scenario(tmp_path) -> Path:
    """paper-n3 with episodes of 6 ticks: every world truncates together."""
    path = tmp_path / "short.toml"
    path.write_text(with_field(scenario_text(), "t_max", "6"))
    return path
