"""`python -m tfdqn.bench_stats` over real `tfdqn bench generalise` reports:
its figures are scipy's on the per-episode steps the bench recorded, and a
bench it cannot use is refused with the reason."""

import json
import subprocess
import sys

import numpy as np
import pytest
from scipy import stats

from scenario_files import ROOT

EPISODES = 6


def bench(tfdqn_bin, out, *blobs, seed=11):
    """`bench generalise` of `blobs` on paper-n3 (EPISODES held-out episodes)."""
    args = [str(tfdqn_bin), "bench", "generalise", "--scenario", "paper-n3", "--episodes", str(EPISODES),
            "--seed", str(seed), "--quiet", "--json", str(out)]
    for b in blobs:
        args += ["--policy", str(ROOT / "policies" / b)]
    done = subprocess.run(args, capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    return json.loads(out.read_text())


def stats_cli(*args):
    return subprocess.run([sys.executable, "-m", "tfdqn.bench_stats", *map(str, args)],
                          capture_output=True, text=True, check=False)


@pytest.fixture(scope="module")
def benches(tfdqn_bin, tmp_path_factory):
    d = tmp_path_factory.mktemp("benches")
    three = bench(tfdqn_bin, d / "fleet.json", "city-fleet.tfdqn", "experiments/city-fleet-seed-1.tfdqn",
                  "city-fleet-distilled.tfdqn")
    two = bench(tfdqn_bin, d / "paper.json", "paper-n3.tfdqn", "paper-n5.tfdqn")
    return d, three, two


def test_the_figures_are_scipys_on_the_recorded_episodes(benches):
    d, three, two = benches
    row = three["rows"][0]
    per_seed = [np.array(b["per_episode"]["visible_steps"], dtype=float) for b in row["blobs"]]
    # The bench's per-episode steps are the ones its means are of.
    for b, episodes in zip(row["blobs"], per_seed, strict=True):
        assert len(episodes) == EPISODES
        assert episodes.mean() == pytest.approx(b["visible_steps"]["mean"])
    assert len(row["baselines_per_episode"]["oracle"]["visible_steps"]) == EPISODES
    done = stats_cli(f"fleet={d / 'fleet.json'}", f"paper={d / 'paper.json'}", "--json", d / "report.json",
                     "--plot", d / "profile.png")
    assert done.returncode == 0, done.stderr
    report = json.loads((d / "report.json").read_text())
    fleet = next(r for r in report["results"] if r["recipe"] == "fleet")
    assert fleet["seeds"] == 3
    assert fleet["iqm"]["value"] == pytest.approx(stats.trim_mean(np.concatenate(per_seed), 0.25))
    assert fleet["seed_means"] == pytest.approx([s.mean() for s in per_seed])
    for figure in ("mean", "iqm"):
        for key in ("ci95", "ci95_seeds"):
            low, high = fleet[figure][key]
            assert low <= fleet[figure]["value"] <= high, (figure, key)
    paper = next(r for r in report["results"] if r["recipe"] == "paper")
    assert paper["seeds"] == 2 and paper["iqm"]["ci95_seeds"] is None, "two seeds: no seed interval"
    # Ties count one half: the two directions sum to one.
    p = {(x["recipe"], x["over"]): x["probability"] for x in report["probability_of_improvement"]}
    assert p["fleet", "paper"] + p["paper", "fleet"] == pytest.approx(1.0)
    # Per scenario: the difference of the seeds' means (no interval: paper has two seeds).
    (one,) = next(x for x in report["probability_of_improvement"] if x["recipe"] == "fleet")["per_scenario"]
    paper_means = [np.array(b["per_episode"]["visible_steps"], dtype=float).mean() for b in two["rows"][0]["blobs"]]
    assert one["scenario"] == "paper-n3" and one["probability"] == pytest.approx(p["fleet", "paper"])
    assert one["difference"]["value"] == pytest.approx(np.mean(fleet["seed_means"]) - np.mean(paper_means))
    assert one["difference"]["ci95_seeds"] is None
    oracle = row["oracle"]["mean"]
    shares = [m / oracle for m in fleet["seed_means"]]
    normalized = next(n for n in report["normalized"] if n["recipe"] == "fleet")
    assert normalized["of_oracle"]["mean"]["value"] == pytest.approx(np.mean(shares))
    assert (d / "profile.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "P(fleet > paper)" in done.stdout


def test_a_bench_it_cannot_use_is_refused_with_the_reason(benches, tfdqn_bin, tmp_path):
    d, three, _ = benches
    old = json.loads(json.dumps(three))
    for row in old["rows"]:
        for b in row["blobs"]:
            del b["per_episode"]
    (tmp_path / "old.json").write_text(json.dumps(old))
    done = stats_cli(tmp_path / "old.json")
    assert done.returncode != 0
    assert "no per-episode figures" in done.stderr and "Traceback" not in done.stderr
    other = bench(tfdqn_bin, tmp_path / "other.json", "paper-n3.tfdqn", seed=12)
    done = stats_cli(d / "fleet.json", tmp_path / "other.json")
    assert done.returncode != 0 and "flew other episodes" in done.stderr
    (tmp_path / "junk.json").write_text("{")
    done = stats_cli(tmp_path / "junk.json")
    assert done.returncode != 0 and "junk.json" in done.stderr and "Traceback" not in done.stderr
