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


SB3_EXAMPLE = EXAMPLE.parent / "sb3_to_sitl.py"


def test_sb3_example_trains_exports_and_flies_the_blob_in_sitl(tfdqn_bin, tmp_path):
    out = tmp_path / "sb3.tfdqn"
    p = subprocess.run(
        [sys.executable, SB3_EXAMPLE, "--steps", "4096", "--episodes", "2", "--out", out, "--tfdqn", tfdqn_bin,
         "--allow-low-agreement"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    # The example exits non-zero if SITL's figures differ from eval's.
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    assert lines[0].startswith(f"exported {out}: int8 agreement ")
    assert lines[-1].startswith("sitl (MAVLink over UDP, lockstep): ")
    assert out.is_file()
