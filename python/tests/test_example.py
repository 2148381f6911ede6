"""The example trainer runs end to end on a tiny budget (a smoke run)."""

import subprocess
import sys
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "train_dqn.py"


def test_train_dqn_runs_and_reports_visible_steps():
    p = subprocess.run(
        [sys.executable, EXAMPLE, "--steps", "4000", "--num-envs", "8"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    assert sum("episode/visible_steps" in line for line in lines) == 10
    assert lines[-1].startswith("evaluation, 16 episodes: DQN ")
    assert "random moves" in lines[-1]
