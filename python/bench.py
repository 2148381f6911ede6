"""Steps per second of the Python environments, on one core.

    python python/bench.py --json docs/results/python/bench.json

Measures, one after the other in one process pinned to one core:

- ``vector``: ``TfdqnVectorEnv`` with 256 worlds (``copy=False``, the
  training loop's path: the arrays handed back are the env's own buffers),
  random actions drawn by numpy every step, autoreset included; the figure
  is world steps per second (vector steps x worlds);
- ``vector_copy``: the same with the default ``copy=True``;
- ``single``: ``TfdqnEnv.step()`` calls per second (random actions, a reset
  when an episode ends), through ``gymnasium.make``'s wrappers as a user
  gets it, and on the bare env;
- ``cli``: ``tfdqn bench world`` on the same core in the same run (the bare
  world without the observation encoder), for comparison, when the binary
  is found (``--tfdqn``).

The figures depend on the machine and on what else runs on it.
"""

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# Run as `python python/bench.py`, this folder comes first on the path and
# its `tfdqn/` (the sources, without the built extension) would shadow the
# installed package: measure the installed one.
if sys.path and Path(sys.path[0]).resolve() == Path(__file__).resolve().parent:
    del sys.path[0]

import gymnasium  # noqa: E402
import numpy as np  # noqa: E402

import tfdqn  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def timed(fn, seconds: float) -> tuple[int, float, float]:
    """Calls ``fn()`` (which returns work done) until ``seconds`` have
    passed; returns (work, wall seconds, CPU seconds)."""
    work, start, cpu = 0, time.perf_counter(), time.process_time()
    while (elapsed := time.perf_counter() - start) < seconds:
        work += fn()
    return work, elapsed, time.process_time() - cpu


def bench_vector(scenario: str, num_envs: int, seconds: float, copy: bool) -> dict:
    envs = tfdqn.make_vec(scenario, num_envs=num_envs, copy=copy)
    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    n_actions = envs.single_action_space.n

    def steps(k=64):
        for _ in range(k):
            envs.step(rng.integers(0, n_actions, size=num_envs))
        return k * num_envs

    steps()  # warm up
    done, wall, cpu = timed(steps, seconds)
    return {
        "num_envs": num_envs,
        "copy": copy,
        "world_steps": done,
        "seconds": wall,
        "cpu_seconds": cpu,
        "steps_per_s": round(done / wall),
        "m_steps_per_s": done / wall / 1e6,
    }


def bench_single(env, seconds: float) -> dict:
    rng = np.random.default_rng(0)
    n_actions = int(env.action_space.n)
    env.reset(seed=0)

    def steps(k=1000):
        for a in rng.integers(0, n_actions, size=k):
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        return k

    steps()
    done, wall, cpu = timed(steps, seconds)
    return {
        "calls": done,
        "seconds": wall,
        "cpu_seconds": cpu,
        "calls_per_s": round(done / wall),
        "k_calls_per_s": done / wall / 1e3,
    }


def bench_cli(tfdqn_bin: Path, scenario: str) -> dict | None:
    if not tfdqn_bin.is_file():
        print(f"no {tfdqn_bin}: the CLI's figure is left out", file=sys.stderr)
        return None
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "world.json"
        subprocess.run([tfdqn_bin, "bench", "world", "--scenario", scenario, "--json", out], check=True)
        v = json.loads(out.read_text())
    v["m_steps_per_s"] = v["steps_per_second"] / 1e6
    return v


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="paper-n7")
    p.add_argument("--num-envs", type=int, default=256)
    p.add_argument("--seconds", type=float, default=5.0, help="time per measurement")
    p.add_argument("--core", type=int, default=None, help="the core to pin to (default: the last allowed)")
    p.add_argument("--tfdqn", type=Path, default=ROOT / "target" / "release" / "tfdqn")
    p.add_argument("--json", type=Path, help="write the figures here")
    a = p.parse_args()

    core = a.core if a.core is not None else max(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {core})  # the child `tfdqn bench world` inherits it
    result = {
        "command": "python python/bench.py " + " ".join(sys.argv[1:]),
        "scenario": a.scenario,
        "core": core,
        "cores_online": os.cpu_count(),
        "cpu": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        "gymnasium": gymnasium.__version__,
        "numpy": np.__version__,
        "vector": bench_vector(a.scenario, a.num_envs, a.seconds, copy=False),
        "vector_copy": bench_vector(a.scenario, a.num_envs, a.seconds, copy=True),
        "single": bench_single(gymnasium.make(tfdqn.env_id(a.scenario)), a.seconds),
        "single_unwrapped": bench_single(tfdqn.make(a.scenario), a.seconds),
        "cli": bench_cli(a.tfdqn, a.scenario),
    }
    v, s = result["vector"], result["single"]
    print(
        f"{a.scenario}: vector env {v['m_steps_per_s']:.2f} M world steps/s ({a.num_envs} envs, one core), "
        f"copy=True {result['vector_copy']['m_steps_per_s']:.2f} M; single env {s['k_calls_per_s']:.0f} k step() calls/s "
        f"(unwrapped {result['single_unwrapped']['k_calls_per_s']:.0f} k)"
        + (f"; tfdqn bench world {result['cli']['m_steps_per_s']:.2f} M" if result["cli"] else "")
    )
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(result, indent=2) + "\n")
        print(f"wrote {a.json}")


if __name__ == "__main__":
    main()
