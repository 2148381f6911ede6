"""One sweep trial on whatever machine runs it: ``tfdqn train``, then
``tfdqn eval`` on the held-out scenarios, in a scratch folder.

The trial calls the Rust ``tfdqn`` binary rather than the Python extension:
one binary trains, exports and evaluates exactly as the CLI does (the blob
is the one a serial ``tfdqn train`` writes, byte for byte), it holds no GIL
and needs no Python state, and a Ray worker on any machine that has the
binary can run it. The trial's files come back as bytes in the result, so
the machine that started the sweep writes the results folder and the
workers need no shared filesystem.

Nothing here imports Ray: :func:`run_trial` is a plain function of a trial's
spec (:meth:`tfdqn.sweep_file.Trial.spec`), which ``tfdqn.sweep`` runs as a
Ray task.
"""

import json
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

# The run folder's files that come back (the checkpoints stay behind: they
# are for resuming a run, megabytes each, and the trial is rerun whole).
RUN_FILES = ("policy.tfdqn", "metrics.csv", "validation.csv", "export.json", "config.toml", "command.txt")
# The trainer's own evaluation of the blob at the end, renamed so that it
# is not mistaken for a held-out one.
RUN_EVAL = ("eval.json", "train-eval.json")
STDERR_TAIL_CHARS = 2000


class TrialFailed(Exception):
    """A step of the trial exited non-zero, or left out a file it should write."""

    def __init__(self, stage: str, command: list[str], error: str):
        super().__init__(f"{stage}: {error}")
        self.stage, self.command, self.error = stage, command, error


def run_trial(spec: dict, binary: str) -> dict:
    """Run one trial; a dict that says how it went, never an exception for a
    failed step.

    Success: ``ok`` true, ``files`` (name -> bytes, for the trial folder),
    ``eval`` (per held-out label: its file, ``t_max`` and the per-episode
    visible steps), ``train_s``, ``eval_s`` and ``duration_s`` (the trial's
    own wall time). Failure: ``ok`` false, ``stage``, ``command`` and
    ``error`` (the tail of the step's standard error).
    """
    start = time.perf_counter()
    scratch = Path(tempfile.mkdtemp(prefix=f"tfdqn-{spec['trial']}-"))
    try:
        result = _run(spec, _resolve(binary), scratch)
    except TrialFailed as e:
        result = {"ok": False, "stage": e.stage, "command": e.command, "error": e.error}
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    result.update(trial=spec["trial"], duration_s=time.perf_counter() - start, host=os.uname().nodename)
    return result


def _resolve(binary: str) -> str:
    found = shutil.which(binary)
    if found is None:
        raise TrialFailed("setup", [binary], f"no tfdqn binary {binary!r} on this worker ({os.uname().nodename})")
    return found


def _run(spec: dict, binary: str, scratch: Path) -> dict:
    inputs = scratch / "inputs"
    inputs.mkdir()
    for name, text in spec["inputs"].items():
        (inputs / name).write_text(text)

    def arg(a: str) -> str:
        return str(inputs / a.removeprefix("@input:")) if a.startswith("@input:") else a

    run = scratch / "run"
    t0 = time.perf_counter()
    _call("train", [binary, *map(arg, spec["train"]), "--out", str(run), "--quiet"])
    train_s = time.perf_counter() - t0
    files = {name: _file(run / name, "train") for name in RUN_FILES}
    files[RUN_EVAL[1]] = _file(run / RUN_EVAL[0], "train")

    t0 = time.perf_counter()
    evals = {}
    for held_out in spec["eval"]:
        name = f"eval-{held_out['label']}.json"
        out = scratch / name
        _call(
            "eval",
            [binary, "eval", "--policy", str(run / "policy.tfdqn"), "--scenario", arg(held_out["scenario"]),
             "--episodes", str(spec["episodes"]), "--seed", str(spec["eval_seed"]), "--json", str(out),
             "--quiet", "--jobs", "1"],
        )
        files[name] = _file(out, "eval")
        figures = json.loads(files[name])
        evals[held_out["label"]] = {
            "file": name,
            "t_max": figures["t_max"],
            "visible_steps": figures["per_episode"]["visible_steps"],
        }
    return {"ok": True, "files": files, "eval": evals, "train_s": train_s, "eval_s": time.perf_counter() - t0}


def _call(stage: str, command: list[str]) -> None:
    # One thread each: the trial holds one CPU of the cluster, and the
    # trainer and eval give the same bytes for any thread count.
    env = dict(os.environ, RAYON_NUM_THREADS="1")
    done = subprocess.run(command, check=False, capture_output=True, text=True, env=env)
    if done.returncode != 0:
        tail = (done.stderr or done.stdout).strip()[-STDERR_TAIL_CHARS:]
        raise TrialFailed(stage, command, f"exit status {done.returncode}: {tail}")


def _file(path: Path, stage: str) -> bytes:
    try:
        return path.read_bytes()
    except OSError as e:
        raise TrialFailed(stage, [], f"{path.name} was not written: {e.strerror or e}") from None
