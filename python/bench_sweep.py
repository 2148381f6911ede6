"""How fast `tfdqn-sweep` runs a sweep on one local Ray worker and on two.

    python python/bench_sweep.py --json docs/results/sweeps/quick.json

Runs ``python -m tfdqn.sweep SWEEP --workers N`` (a local Ray instance of N
CPUs, one trial each) into a fresh folder, with one worker, then with two,
the same trials each time, ``--repeat`` times (alternating), and records
for the fastest run of each:

- ``wall_s``: the command's wall time, measured here (Python's start, Ray's
  start, the trials, the report);
- from its ``report.json``: ``ray_init_s`` (Ray's start), ``run_s`` (from
  the first trial submitted to the last one back), ``trials_s`` (the sum of
  the trials' own wall times, train and eval, measured inside each trial);
- ``fixed_s``: ``wall_s - run_s``, what is paid once whatever the trials
  (Python's and Ray's start, Ray's shutdown, the report and its plot);
- ``overhead_per_trial_s``: ``(workers x wall_s - trials_s) / trials``,
  the worker-seconds not spent in a trial, spread over the trials (on one
  worker: the sweep's wall time less its trials', per trial);
  ``scheduling_overhead_per_trial_s``: the same with ``run_s`` for
  ``wall_s``, without the fixed costs: submitting a task, starting its
  worker process, bringing the files back, writing the folder (and, with
  two workers, one waiting for the other's last trial).

and ``two_over_one``: the two-worker wall time over the one-worker one
(the issue's goal: at most 0.55). ``same_results`` says whether every
run's blobs and held-out evaluations are the same bytes. The figures depend
on the machine and on what else runs on it: Ray runs its tasks at nice 15,
so anything else busy slows the trials (``load_average``, before and after
each run).
"""

import argparse
import hashlib
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def run(sweep: Path, workers: int, binary: Path, out: Path) -> dict:
    load_before = os.getloadavg()[0]
    start = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "tfdqn.sweep", sweep, "--out", out, "--workers", str(workers), "--tfdqn", binary],
        check=True,
        capture_output=True,
        cwd=out.parent,  # not a folder whose tfdqn/ sources could shadow the installed package
    )
    wall_s = time.perf_counter() - start
    report = json.loads((out / "report.json").read_text())
    timing = report["timing"]
    n = timing["trials_run"]
    return {
        "workers": timing["workers"],
        "trials": n,
        "wall_s": wall_s,
        "ray_init_s": timing["ray_init_s"],
        "run_s": timing["run_s"],
        "trials_s": timing["trials_s"],
        "fixed_s": wall_s - timing["run_s"],
        "overhead_per_trial_s": (timing["workers"] * wall_s - timing["trials_s"]) / n,
        "scheduling_overhead_per_trial_s": (timing["workers"] * timing["run_s"] - timing["trials_s"]) / n,
        # The 1-minute load average before and after: Ray runs its tasks
        # niced, so anything else busy on the machine slows the trials.
        "load_average": [load_before, os.getloadavg()[0]],
    }


def digests(out: Path) -> dict:
    """sha256 of every trial's blob and held-out evaluation JSONs."""
    files = sorted(p for p in out.glob("*/*") if p.name == "policy.tfdqn" or p.name.startswith("eval-"))
    return {str(p.relative_to(out)): hashlib.sha256(p.read_bytes()).hexdigest() for p in files}


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sweep", type=Path, default=ROOT / "sweeps" / "quick.toml")
    p.add_argument("--tfdqn", type=Path, default=Path(os.environ.get("TFDQN", ROOT / "target/release/tfdqn")))
    p.add_argument("--repeat", type=int, default=2, help="runs of each worker count, alternating; the fastest is kept")
    p.add_argument("--json", type=Path, help="write the figures here")
    a = p.parse_args()

    result = {
        "command": "python python/bench_sweep.py " + " ".join(sys.argv[1:]),
        "sweep": str(a.sweep.resolve().relative_to(ROOT)) if a.sweep.resolve().is_relative_to(ROOT) else str(a.sweep),
        "cores_online": os.cpu_count(),
        "cpu": platform.processor() or platform.machine(),
        "python": platform.python_version(),
    }
    runs = {1: [], 2: []}
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        # Alternating, and the fastest of each kept: a run's Ray processes
        # may still be exiting as the next starts, and the machine is shared.
        for r in range(a.repeat):
            for workers in (1, 2):
                out = Path(tmp) / f"{workers}-{r}"
                runs[workers].append(run(a.sweep, workers, a.tfdqn.resolve(), out))
                runs[workers][-1]["digests"] = digests(out)
    all_digests = [d.pop("digests") for w in runs.values() for d in w]
    one, two = (min(runs[w], key=lambda d: d["wall_s"]) for w in (1, 2))
    result.update(one_worker=one, two_workers=two, two_over_one=two["wall_s"] / one["wall_s"],
                  same_results=all(d == all_digests[0] for d in all_digests),
                  wall_s_of_every_run={"one_worker": [d["wall_s"] for d in runs[1]],
                                       "two_workers": [d["wall_s"] for d in runs[2]]})
    print(
        f"{result['sweep']}: {one['trials']} trials; one worker {one['wall_s']:.1f} s, two {two['wall_s']:.1f} s "
        f"({result['two_over_one']:.2f} of one); overhead per trial {one['overhead_per_trial_s']:.2f} s "
        f"({one['scheduling_overhead_per_trial_s']:.2f} s without Ray's start); same results: {result['same_results']}"
    )
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(result, indent=2) + "\n")
        print(f"wrote {a.json}")


if __name__ == "__main__":
    main()
