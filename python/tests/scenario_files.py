"""Scenario files for the tests: a shipped one's text, with a field changed."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def scenario_text(name: str = "paper-n3") -> str:
    return (ROOT / "scenarios" / f"{name}.toml").read_text()


def with_field(text: str, key: str, value: str) -> str:
    """`text` with the top-level line `key = ...` set to `key = value`."""
    new, n = re.subn(rf"(?m)^{re.escape(key)} = .*$", f"{key} = {value}", text)
    assert n == 1, f"{key} is not set once in the scenario"
    return new
