"""``tfdqn-sweep``: recipes x seeds trained and evaluated as Ray tasks.

::

    python -m tfdqn.sweep sweeps/quick.toml --out runs/quick
    python -m tfdqn.sweep sweeps/quick.toml --out runs/quick --address HEAD:6379

Each trial (one recipe, one seed: :mod:`tfdqn.sweep_file`) is one Ray task
holding one CPU, which runs the ``tfdqn`` binary (:mod:`tfdqn.trial` says
why the binary): ``tfdqn train``, then ``tfdqn eval`` on each held-out
scenario. Ray is a local instance by default, or the cluster at
``--address``. As each trial comes back, this process writes its folder::

    OUT/<recipe>__<seed>/policy.tfdqn        the blob
    OUT/<recipe>__<seed>/metrics.csv ...     the run's metrics, config, export report, own eval
    OUT/<recipe>__<seed>/eval-<scenario>.json  tfdqn eval's JSON on each held-out scenario
    OUT/<recipe>__<seed>/done.json           written last, atomically: the trial is finished
    OUT/report.json, OUT/performance-profile.png   the statistics (tfdqn.sweep_stats)

A trial with a ``done.json`` is never rerun, so a killed sweep resumes where
it stopped; a folder without one is a trial cut short and is cleared and
rerun whole. A failed trial writes ``error.json`` instead (its stage, the
command and its standard error's tail), is listed in ``report.json``, and
does not stop the others; the command then exits 1. A user error (a bad
sweep file, no binary) exits 2 with a message naming the file and field.
"""

import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from tfdqn import sweep_stats
from tfdqn.sweep_file import SweepFileError, Trial, load_sweep
from tfdqn.trial import run_trial

REPORT = "report.json"
PROFILE = "performance-profile.png"
DONE = "done.json"
ERROR = "error.json"


def main(argv=None) -> int:
    """The command line; returns the exit status (0 all done, 1 a trial failed)."""
    args = _parse(argv)
    try:
        sweep = load_sweep(args.file)
    except SweepFileError as e:
        _user_error(str(e))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    wall_start = time.perf_counter()
    trials = sweep.trials()
    pending = [t for t in trials if not _finished(out, t)]
    print(f"{sweep.path}: {len(trials)} trials, {len(trials) - len(pending)} already done, {len(pending)} to run")
    failures = {}
    timing = {"trials_run": 0, "ray_init_s": 0.0, "run_s": 0.0, "workers": 0, "trials_s": 0.0}
    if pending:
        binary = _binary(args.tfdqn)
        failures, timing = _run_on_ray(pending, binary, out, args.address, args.workers)
    timing["wall_s"] = time.perf_counter() - wall_start
    report = _report(sweep, trials, out, failures, timing)
    _write_json_atomically(out / REPORT, report)
    _print_table(report)
    print(f"report: {out / REPORT}")
    return 1 if failures else 0


def _write_json_atomically(path: Path, value) -> None:
    """`value` as JSON at `path`, whole or not at all (a temporary name, then
    a rename): a sweep killed while writing leaves the last report."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(value, indent=2) + "\n")
    os.replace(tmp, path)


def _user_error(message: str):
    """A mistake of the user's (a bad sweep file, no binary, a stale trial):
    the message alone, exit status 2 (argparse's), no traceback."""
    print(f"error: {message}", file=sys.stderr)
    raise SystemExit(2)


def _parse(argv):
    parser = argparse.ArgumentParser(
        prog="tfdqn-sweep",
        description="Train and evaluate a sweep file's recipes x seeds as Ray tasks, one CPU each.",
    )
    parser.add_argument("file", help="the sweep file (TOML; docs/sweeps.md)")
    parser.add_argument("--out", required=True, help="the results folder (one subfolder per trial, report.json)")
    parser.add_argument("--address", help="an existing Ray cluster's HOST:PORT (default: start a local Ray instance)")
    parser.add_argument(
        "--tfdqn",
        help="the tfdqn binary every worker runs (default: $TFDQN, else `tfdqn` on each worker's PATH)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        help="CPUs of the local Ray instance, one trial each (default: every core, at most one per trial); "
        "not with --address",
    )
    args = parser.parse_args(argv)
    if args.workers is not None and (args.address or args.workers < 1):
        parser.error("--workers takes a positive count, and only without --address")
    return args


def _binary(given: str | None) -> str:
    """The binary the workers run: an explicit path is made absolute and
    checked here; a bare ``tfdqn`` is looked up on each worker's PATH."""
    binary = given or os.environ.get("TFDQN") or "tfdqn"
    if os.sep in binary:
        path = Path(binary).resolve()
        if not (path.is_file() and os.access(path, os.X_OK)):
            _user_error(f"no tfdqn binary at {binary} (--tfdqn or $TFDQN)")
        return str(path)
    if shutil.which(binary) is None:
        _user_error(f"no `{binary}` on PATH: pass --tfdqn PATH or set TFDQN")
    return binary


def _finished(out: Path, trial: Trial) -> bool:
    """Whether the trial's ``done.json`` says it finished with this very spec;
    a folder cut short (no ``done.json``) is cleared for the rerun."""
    folder = out / trial.name
    done = folder / DONE
    if done.is_file():
        fingerprint = json.loads(done.read_text()).get("fingerprint")
        if fingerprint != trial.fingerprint():
            _user_error(
                f"{done}: this trial was finished with another recipe, seed or held-out "
                f"evaluation than the sweep file's now; remove {folder} to rerun it, or use another --out"
            )
        return True
    if folder.exists():
        shutil.rmtree(folder)
    return False


def _run_on_ray(pending: list[Trial], binary: str, out: Path, address: str | None, workers: int | None):
    """Every pending trial as a Ray task; each trial's folder is written as
    it comes back, so a kill loses only the trials still running."""
    import ray

    t0 = time.perf_counter()
    if address:
        try:
            ray.init(address=address, logging_level="WARNING")
        except (ConnectionError, RuntimeError) as e:
            _user_error(f"cannot join the Ray cluster at {address}: {e}")
    else:
        # A local instance does not report usage statistics unless asked to.
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
        ray.init(num_cpus=workers or min(os.cpu_count() or 1, len(pending)), include_dashboard=False,
                 logging_level="WARNING")
    timing = {"trials_run": len(pending), "ray_init_s": time.perf_counter() - t0,
              "workers": int(ray.cluster_resources().get("CPU", 0)), "trials_s": 0.0}
    failures = {}
    try:
        task = ray.remote(num_cpus=1)(_ray_trial)
        t0 = time.perf_counter()
        running = {task.remote(t.spec(), binary): t for t in pending}
        while running:
            ready, _ = ray.wait(list(running), num_returns=1)
            trial = running.pop(ready[0])
            try:
                result = ray.get(ready[0])
            except ray.exceptions.RayError as e:
                result = {"trial": trial.name, "ok": False, "stage": "ray", "command": [], "error": str(e)}
            timing["trials_s"] += result.get("duration_s", 0.0)
            if result["ok"]:
                _write_done(out, trial, result)
                print(f"done   {trial.name} in {result['duration_s']:.1f} s")
            else:
                failures[trial.name] = _write_error(out, trial, result)
                last = (result["error"].strip().splitlines() or [""])[-1]
                print(f"FAILED {trial.name} ({result['stage']}): {last}")
        timing["run_s"] = time.perf_counter() - t0
    finally:
        ray.shutdown()
    return failures, timing


def _ray_trial(spec: dict, binary: str) -> dict:
    """:func:`tfdqn.trial.run_trial` as a Ray task, with the node it ran on."""
    import ray

    result = run_trial(spec, binary)
    result["node_id"] = ray.get_runtime_context().get_node_id()
    return result


def _write_done(out: Path, trial: Trial, result: dict) -> None:
    folder = out / trial.name
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir()
    for name, data in result["files"].items():
        (folder / name).write_bytes(data)
    done = {
        "trial": trial.name,
        "recipe": trial.recipe.name,
        "seed": trial.seed,
        "fingerprint": trial.fingerprint(),
        "duration_s": result["duration_s"],
        "train_s": result["train_s"],
        "eval_s": result["eval_s"],
        "host": result["host"],
        "node_id": result.get("node_id"),
        "eval": result["eval"],
    }
    # Written under another name and renamed: a done.json that exists is whole.
    tmp = folder / (DONE + ".tmp")
    tmp.write_text(json.dumps(done, indent=1) + "\n")
    os.replace(tmp, folder / DONE)


def _write_error(out: Path, trial: Trial, result: dict) -> dict:
    failure = {k: result.get(k) for k in ("stage", "command", "error", "host", "node_id", "duration_s")}
    folder = out / trial.name
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir()
    (folder / ERROR).write_text(json.dumps(failure, indent=1) + "\n")
    return failure


def _report(sweep, trials: list[Trial], out: Path, failures: dict, timing: dict) -> dict:
    """report.json: every trial's state, the statistics over the finished
    ones, the performance profile, the timing of this invocation."""
    done = {t.name: json.loads((out / t.name / DONE).read_text()) for t in trials if (out / t.name / DONE).is_file()}
    labels = [s.label for s in sweep.held_out.scenarios]
    results, curves, seed_means = [], {label: {} for label in labels}, {}
    for recipe in sweep.recipes:
        finished = [done[t.name] for t in trials if t.recipe is recipe and t.name in done]
        for label in labels:
            per_seed = [np.asarray(d["eval"][label]["visible_steps"], dtype=float) for d in finished]
            seed_means[recipe.name, label] = np.array([s.mean() for s in per_seed])
            row = {"recipe": recipe.name, "scenario": label, "seeds": [d["seed"] for d in finished],
                   "episodes": int(sum(len(s) for s in per_seed)),
                   "seed_means": [float(m) for m in seed_means[recipe.name, label]]}
            if per_seed:
                row.update(sweep_stats.aggregate(per_seed))
                curves[label][recipe.name] = sweep_stats.profile(per_seed, finished[0]["eval"][label]["t_max"])
            results.append(row)
    improvement = []
    for x in sweep.recipes:
        for y in sweep.recipes:
            if x is y or not all(len(seed_means[r.name, lb]) for r in (x, y) for lb in labels):
                continue
            improvement.append({
                "recipe": x.name, "over": y.name,
                "probability": sweep_stats.probability_of_improvement(
                    [seed_means[x.name, lb] for lb in labels], [seed_means[y.name, lb] for lb in labels]),
            })
    profile = None
    if any(curves.values()):
        sweep_stats.plot_profiles({k: v for k, v in curves.items() if v}, out / PROFILE)
        profile = PROFILE
    return {
        "sweep": str(sweep.path),
        "metric": "per-episode visible steps on the held-out episodes",
        "held_out": {"scenarios": labels, "episodes": sweep.held_out.episodes, "seed": sweep.held_out.seed},
        "statistics": {"confidence": sweep_stats.CONFIDENCE, "bootstrap": "percentile, stratified (scipy.stats.bootstrap)",
                       "n_resamples": sweep_stats.N_RESAMPLES, "bootstrap_seed": sweep_stats.BOOTSTRAP_SEED},
        "trials": [_trial_row(t, done, failures) for t in trials],
        "failed": [{"trial": name, **f} for name, f in failures.items()],
        "results": results,
        "probability_of_improvement": improvement,
        "profile": profile,
        "timing": timing,
    }


def _trial_row(trial: Trial, done: dict, failures: dict) -> dict:
    row = {"trial": trial.name, "recipe": trial.recipe.name, "seed": trial.seed}
    if trial.name in done:
        d = done[trial.name]
        row.update(status="done", duration_s=d["duration_s"], node_id=d["node_id"],
                   mean_visible_steps={k: float(np.mean(v["visible_steps"])) for k, v in d["eval"].items()})
    elif trial.name in failures:
        row.update(status="failed", error=failures[trial.name]["error"])
    else:
        row.update(status="not run")
    return row


def _print_table(report: dict) -> None:
    def figure(f: dict) -> str:
        ci = f["ci95"]
        return f"{f['value']:7.1f} [{ci[0]:6.1f}, {ci[1]:6.1f}]" if ci else f"{f['value']:7.1f} [   n/a,    n/a]"

    print(f"\n{report['metric']}; 95 % stratified bootstrap intervals (strata: training seeds)")
    print(f"{'recipe':<20} {'scenario':<14} {'seeds':>5} {'episodes':>8}  {'mean':<24} {'IQM':<24}")
    for row in report["results"]:
        if "mean" not in row:
            print(f"{row['recipe']:<20} {row['scenario']:<14} {0:>5} {0:>8}  (no finished trial)")
            continue
        print(f"{row['recipe']:<20} {row['scenario']:<14} {len(row['seeds']):>5} {row['episodes']:>8}  "
              f"{figure(row['mean']):<24} {figure(row['iqm']):<24}")
    for p in report["probability_of_improvement"]:
        print(f"P({p['recipe']} > {p['over']}) = {p['probability']:.2f}")
    for f in report["failed"]:
        print(f"FAILED {f['trial']} ({f['stage']}): {f['error']}", file=sys.stderr)


def console() -> None:
    """The ``tfdqn-sweep`` console script."""
    sys.exit(main())


if __name__ == "__main__":
    console()
