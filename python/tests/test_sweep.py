"""`tfdqn-sweep` (run by `tfdqn sweep`, and as `python -m tfdqn.sweep`) on a
real Ray cluster of two processes, against serial runs.

The cluster is a head (`ray start --head --num-cpus 1`) and a second node
(`ray start --address ... --num-cpus 1`), each a process of its own on this
machine, in its own session so that the fixture ends exactly the processes
it started. Ray (2.61 here) refuses to start a cluster without an
authentication token, so the fixture makes one for the cluster's lifetime.
Ray binds the machine's own address even when told 127.0.0.1 (it resolves
loopback to a reachable address on purpose), so the cluster and the sweep
run in a network namespace of the fixture's own, which has only loopback:
there Ray's address is 127.0.0.1, and nothing it sends leaves the
namespace (`ip netns`, which needs root, as CI is).

The sweep (two recipes x two seeds, 10,000 steps, and a recipe whose
override the trainer rejects) runs with `--address`; every finished
trial's blob must equal, byte for byte, a serial `tfdqn train` of the
same recipe and seed, and its held-out evaluation a serial `tfdqn eval`,
both run on two threads where the trials ran on one.
"""

import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

RAY = Path(sys.executable).parent / "ray"
# The namespace the cluster runs in: loopback only.
NETNS = f"tfdqn-sweep-{os.getpid()}"
STEPS = 10_000
SEEDS = (3, 4)
EPISODES = 5
EVAL_SEED = 7
RECIPES = {"default": [], "plain": ["double=false", "dueling=false"]}
BAD = ("bad", ["no_such_field=1"])
# Hang guards only: a busy machine takes a fraction of these.
CLUSTER_UP_S = 240
SWEEP_S = 600


def sweep_text(recipes: dict) -> str:
    lines = [f"seeds = {list(SEEDS)}", "[eval]", 'scenarios = ["paper-n3"]', f"episodes = {EPISODES}",
             f"seed = {EVAL_SEED}"]
    for name, overrides in recipes.items():
        lines += ["[[recipe]]", f'name = "{name}"', 'scenario = "paper-n3"', f"steps = {STEPS}",
                  f"set = {json.dumps(overrides)}", "allow_low_agreement = true"]
    return "\n".join(lines) + "\n"


def in_netns(command: list) -> list:
    """`command` run in the cluster's network namespace."""
    return ["ip", "netns", "exec", NETNS, *map(str, command)]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def kill_session(sid: int) -> None:
    """SIGKILL every process of the session `sid` (one `ray start` and what
    it spawned: GCS, raylet, workers), and nothing else; again while any is
    left, for one spawned meanwhile (bounded: a hang guard)."""
    for _ in range(100):
        if not session_pids(sid):
            return
        for pid in session_pids(sid):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        time.sleep(0.1)


def session_pids(sid: int) -> list[int]:
    """The live processes (not zombies) whose session is `sid`."""
    pids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()  # after the name: state, ppid, pgrp, session
        except OSError:
            continue
        if int(fields[3]) == sid and fields[0] != "Z":
            pids.append(int(stat.parent.name))
    return pids


@pytest.fixture(scope="module")
def ray_cluster():
    """HOST:PORT of a started two-node Ray cluster, and the environment its
    clients need (the token)."""
    if not RAY.is_file():
        pytest.fail(f"no `ray` beside {sys.executable}: pip install 'ray>=2.9,<3'")
    made = subprocess.run(["ip", "netns", "add", NETNS], capture_output=True, text=True)
    if made.returncode != 0:
        pytest.fail(f"cannot make a network namespace for the Ray cluster (`ip netns add`, as root): {made.stderr}")
    subprocess.run(in_netns(["ip", "link", "set", "lo", "up"]), check=True)
    temp = tempfile.mkdtemp(prefix="ray-", dir="/tmp")  # short: Ray's socket paths have a length limit
    env = dict(os.environ, RAY_AUTH_TOKEN=secrets.token_hex(32), RAY_USAGE_STATS_ENABLED="0")
    address = f"127.0.0.1:{free_port()}"
    common = ["--num-cpus", "1", "--node-ip-address", "127.0.0.1", "--block"]
    nodes = []
    try:
        head = [RAY, "start", "--head", "--port", address.split(":")[1], "--include-dashboard", "false",
                "--temp-dir", temp, "--disable-usage-stats", *common]
        nodes.append(start_node(head, env, f"{temp}/head.log"))
        wait_for_nodes(address, 1, env, nodes)
        nodes.append(start_node([RAY, "start", "--address", address, *common], env, f"{temp}/node.log"))
        wait_for_nodes(address, 2, env, nodes)
        yield address, env
    finally:
        for node in reversed(nodes):
            kill_session(node.pid)
            node.wait()
        subprocess.run(["ip", "netns", "del", NETNS], check=False)
        shutil.rmtree(temp, ignore_errors=True)


def start_node(command: list, env: dict, log: str) -> subprocess.Popen:
    """One `ray start --block` in a session of its own, its output in `log`."""
    with open(log, "w") as out:
        return subprocess.Popen(in_netns(command), env=env, start_new_session=True, stdout=out,
                                stderr=subprocess.STDOUT)


def wait_for_nodes(address: str, count: int, env: dict, nodes: list) -> None:
    """Until `count` nodes are alive: one client that polls, bounded as a hang guard."""
    probe = (
        "import sys, time, ray\n"
        "deadline = time.monotonic() + float(sys.argv[3])\n"
        "while True:\n"
        "    try:\n"
        "        ray.init(address=sys.argv[1], logging_level='ERROR'); break\n"
        "    except Exception:\n"
        "        if time.monotonic() > deadline: raise\n"
        "        time.sleep(0.5)\n"
        "while sum(n['Alive'] for n in ray.nodes()) < int(sys.argv[2]):\n"
        "    assert time.monotonic() < deadline, 'nodes did not join'\n"
        "    time.sleep(0.5)\n"
    )
    done = subprocess.run(in_netns([sys.executable, "-c", probe, address, str(count), str(CLUSTER_UP_S)]),
                          check=False, env=env, capture_output=True, text=True, timeout=CLUSTER_UP_S + 60)
    if done.returncode != 0:
        dead = [n.args[1:3] for n in nodes if n.poll() is not None]
        pytest.fail(f"the Ray cluster did not come up ({count} nodes; exited: {dead}): {done.stderr[-2000:]}")


def run_sweep(file: Path, out: Path, binary, env: dict, address: str | None = None, cli=None):
    """The sweep as `python -m tfdqn.sweep`, or with `cli` as `tfdqn sweep`
    (the binary's subcommand, which runs the wheel's `tfdqn-sweep` from PATH)."""
    command = [sys.executable, "-m", "tfdqn.sweep", file, "--out", out, "--tfdqn", binary]
    if cli:
        command = [cli, "sweep", *command[3:]]
        env = dict(env, PATH=f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}")
    if address:
        # A client of the cluster: in its namespace.
        command = in_netns([*command, "--address", address])
    return subprocess.run(command, check=False, env=env, capture_output=True, text=True, timeout=SWEEP_S)


def serial(tfdqn_bin, out: Path, seed: int, overrides: list[str]) -> Path:
    """The trial as a user runs it by hand: `tfdqn train`, then `tfdqn eval`,
    on two threads (the sweep's trials run on one: the bytes must not care)."""
    env = dict(os.environ, RAYON_NUM_THREADS="2")
    sets = [a for o in overrides for a in ("--set", o)]
    subprocess.run([tfdqn_bin, "train", "--scenario", "paper-n3", *sets, "--steps", str(STEPS), "--seed",
                    str(seed), "--allow-low-agreement", "--out", out, "--quiet"], check=True, capture_output=True,
                   env=env)
    subprocess.run([tfdqn_bin, "eval", "--policy", out / "policy.tfdqn", "--scenario", "paper-n3", "--episodes",
                    str(EPISODES), "--seed", str(EVAL_SEED), "--json", out / "held-out.json", "--quiet",
                    "--jobs", "2"], check=True, capture_output=True, env=env)
    return out


def without_paths(export_json: Path) -> dict:
    """An export report less the two fields that name the run folder."""
    report = json.loads(export_json.read_text())
    return {k: v for k, v in report.items() if k not in ("blob", "source")}


def test_sweep_on_a_cluster_matches_serial_runs_resumes_and_reports_failures(ray_cluster, tfdqn_bin, tmp_path):
    address, env = ray_cluster
    with_bad = tmp_path / "with-bad.toml"
    with_bad.write_text(sweep_text({**RECIPES, BAD[0]: BAD[1]}))
    out = tmp_path / "out"

    first = run_sweep(with_bad, out, tfdqn_bin, env, address, cli=tfdqn_bin)
    assert first.returncode == 1, first.stdout + first.stderr
    report = json.loads((out / "report.json").read_text())
    assert set(report) == {"sweep", "metric", "held_out", "statistics", "trials", "failed", "results",
                           "probability_of_improvement", "profile", "timing"}
    assert sorted(f["trial"] for f in report["failed"]) == [f"bad__{s}" for s in SEEDS]
    for failure in report["failed"]:
        assert failure["stage"] == "train" and "no_such_field" in failure["error"]
        assert (out / failure["trial"] / "error.json").is_file()
        assert not (out / failure["trial"] / "done.json").exists()

    good = [(name, seed) for name in RECIPES for seed in SEEDS]
    nodes = set()
    for name, seed in good:
        folder = out / f"{name}__{seed}"
        done = json.loads((folder / "done.json").read_text())
        nodes.add(done["node_id"])
        ref = serial(tfdqn_bin, tmp_path / "serial" / folder.name, seed, RECIPES[name])
        assert (folder / "policy.tfdqn").read_bytes() == (ref / "policy.tfdqn").read_bytes(), folder.name
        for f in ("metrics.csv", "validation.csv"):
            assert (folder / f).read_bytes() == (ref / f).read_bytes(), f"{folder.name}/{f}"
        assert without_paths(folder / "export.json") == without_paths(ref / "export.json"), folder.name
        ours = json.loads((folder / "eval-paper-n3.json").read_text())["per_episode"]
        assert ours == json.loads((ref / "held-out.json").read_text())["per_episode"], folder.name
        assert done["eval"]["paper-n3"]["visible_steps"] == ours["visible_steps"]
    assert len(nodes) == 2, f"the trials ran on {len(nodes)} node(s) of the two"

    rows = {(r["recipe"], r["scenario"]): r for r in report["results"]}
    for name in RECIPES:
        row = rows[name, "paper-n3"]
        assert row["seeds"] == list(SEEDS) and row["episodes"] == EPISODES * len(SEEDS)
        for figure in ("mean", "iqm"):
            low, high = row[figure]["ci95"]
            assert low <= row[figure]["value"] <= high
    assert rows[BAD[0], "paper-n3"]["seeds"] == []
    pairs = {(p["recipe"], p["over"]): p["probability"] for p in report["probability_of_improvement"]}
    assert pairs["default", "plain"] + pairs["plain", "default"] == pytest.approx(1.0)
    assert (out / report["profile"]).read_bytes().startswith(b"\x89PNG")

    # Resume: the finished trials are not run again (no trainer call at all:
    # the binary logs every call), and their folders are left as they were.
    log = tmp_path / "calls.log"
    wrapper = tmp_path / "tfdqn-logged"
    wrapper.write_text(f'#!/bin/sh\necho "$@" >> "{log}"\nexec "{tfdqn_bin}" "$@"\n')
    wrapper.chmod(0o755)
    mtimes = {p: p.stat().st_mtime_ns for p in out.glob("*/done.json")}
    good_only = tmp_path / "good.toml"
    good_only.write_text(sweep_text(RECIPES))
    again = run_sweep(good_only, out, wrapper, env, address)
    assert again.returncode == 0, again.stdout + again.stderr
    assert not log.exists(), log.read_text()
    assert {p: p.stat().st_mtime_ns for p in out.glob("*/done.json")} == mtimes
    resumed = json.loads((out / "report.json").read_text())
    assert [t["status"] for t in resumed["trials"]] == ["done"] * len(good)
    assert resumed["timing"]["trials_run"] == 0


def test_a_bad_sweep_file_names_the_file_and_field(tmp_path, tfdqn_bin):
    bad = tmp_path / "bad.toml"
    bad.write_text(sweep_text(RECIPES).replace(f"steps = {STEPS}", "steps = -1", 1))
    for cli in (None, tfdqn_bin):
        done = run_sweep(bad, tmp_path / "out", tfdqn_bin, dict(os.environ), cli=cli)
        assert done.returncode == 2, (cli, done.stderr)
        assert f"{bad}: recipe[0].steps: -1 is not an integer" in done.stderr
        assert "Traceback" not in done.stderr


def test_the_statistics_on_known_data():
    from tfdqn import sweep_stats

    seeds = [np.array([1.0, 2, 3, 4, 100]), np.array([2.0, 3, 4, 5, 6])]
    figures = sweep_stats.aggregate(seeds)
    assert figures["mean"]["value"] == pytest.approx(13.0)
    # The middle half of the ten values 1 2 2 3 3 4 4 5 6 100, cut 2 a side: 2 3 3 4 4 5.
    assert figures["iqm"]["value"] == pytest.approx(3.5)
    for f in figures.values():
        assert f["ci95"][0] <= f["value"] <= f["ci95"][1]
        assert f["ci95_seeds"] is None and f["ci95_seeds_and_episodes"] is None, "two seeds: no interval over seeds"
    assert sweep_stats.aggregate(seeds) == figures  # a seeded bootstrap
    constant = sweep_stats.aggregate([np.full(4, 7.0), np.full(4, 7.0)])
    assert constant["iqm"] == {"value": 7.0, "ci95": [7.0, 7.0], "ci95_seeds": None, "ci95_seeds_and_episodes": None}
    # Five seeds, one far off: resampling seeds whole spans it, resampling
    # episodes within the seeds does not.
    five = [np.array([10.0, 11, 12, 13]) + k for k in range(4)] + [np.array([60.0, 61, 62, 63])]
    f = sweep_stats.aggregate(five)["mean"]
    assert f["ci95_seeds"][0] <= f["value"] <= f["ci95_seeds"][1]
    assert f["ci95_seeds"][1] - f["ci95_seeds"][0] > 3 * (f["ci95"][1] - f["ci95"][0])
    both = f["ci95_seeds_and_episodes"]
    assert both[0] <= f["value"] <= both[1]
    assert both[1] - both[0] >= f["ci95_seeds"][1] - f["ci95_seeds"][0] - 1e-9
    # Across tasks: the seeds' means as shares of each task's normaliser.
    n = sweep_stats.normalized_aggregate([np.array([5.0, 7]), np.array([1.0, 3])], [10.0, 2.0])
    assert n["mean"]["value"] == pytest.approx(np.mean([0.5, 0.7, 0.5, 1.5]))
    # Two runs each: X beats Y in 3 of the 4 pairs and ties in 1.
    x, y = [np.array([5.0, 3])], [np.array([3.0, 1])]
    assert sweep_stats.probability_of_improvement(x, y) == pytest.approx(3.5 / 4)
    assert sweep_stats.probability_of_improvement(y, x) == pytest.approx(0.5 / 4)
    # The difference of two recipes' means over their seeds: five seeds
    # apart by 10 with a spread of 2 give an interval above zero; the same
    # against itself straddles zero; two seeds give no interval.
    ahead, behind = np.array([20.0, 21, 22, 23, 24]), np.array([10.0, 11, 12, 13, 14])
    d = sweep_stats.difference(ahead, behind)
    assert d["value"] == pytest.approx(10.0)
    low, high = d["ci95_seeds"]
    assert 0 < low <= 10.0 <= high
    low, high = sweep_stats.difference(behind, behind)["ci95_seeds"]
    assert low < 0 < high
    assert sweep_stats.difference(ahead[:2], behind)["ci95_seeds"] is None
