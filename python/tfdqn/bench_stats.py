"""The field's statistics for ``tfdqn bench generalise``: one or more
benches (each one recipe's blobs, one per training seed, on the same
held-out episodes of every scenario) in, a report and a performance
profile out, computed by scipy (``tfdqn.sweep_stats``, the sweep's own).

    python -m tfdqn.bench_stats fleet=fleet.json flying=flying.json \\
        --json report.json --plot profile.png

Per recipe and scenario: the per-seed means, ``mean`` and ``iqm`` over every
seed's episodes with ``ci95`` (episodes resampled within each seed),
``ci95_seeds`` (seeds resampled whole) and ``ci95_seeds_and_episodes``
(both); across the scenarios, the mean and
IQM of the seeds' scores as a share of the oracle's (under a multicopter
the hop that bounds it; rliable's normalised aggregate, seeds resampled
within each scenario); and for every pair of recipes the probability of
improvement (a seed of one against a seed of the other, averaged over the
scenarios). The plot has one panel per scenario: the fraction of episodes
(all seeds) with more than tau visible steps. Per pair and scenario, the
probability and the difference of the means with its interval over both
recipes' seeds (``per_scenario``): what a claim that one recipe beats
another on a scenario needs.

A bench whose blobs a scenario refused (another vehicle) leaves that
scenario out of the recipe's figures, and out of every comparison that
needs it. Why the Rust bench does not compute these itself: the field's
bootstrap is a library's (scipy, or rliable), not hand-written
resampling, and the Rust ecosystem has no such library that is kept.
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from tfdqn import sweep_stats


def load(spec: str) -> tuple[str, dict]:
    """``NAME=FILE`` (or ``FILE``, named by its stem) and the bench's JSON."""
    name, _, path = spec.rpartition("=")
    path = Path(path)
    name = name or path.stem
    try:
        bench = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise SystemExit(f"bench_stats: {path}: {e}") from None
    rows = bench.get("rows") if isinstance(bench, dict) else None
    if not isinstance(rows, list):
        raise SystemExit(f"bench_stats: {path}: not a `tfdqn bench generalise --json` report (no rows)")
    for row in rows:
        for blob in row.get("blobs", []):
            if "refused" not in blob and "per_episode" not in blob:
                raise SystemExit(
                    f"bench_stats: {path}: {row['scenario']}: no per-episode figures "
                    "(a bench written before they were recorded: run it again)"
                )
    return name, bench


def per_seed(row: dict, steered: bool = False) -> list[np.ndarray]:
    """The per-episode visible steps of each blob the scenario flew (with the
    sweep steered by the belief when ``steered``)."""
    out = []
    for blob in row["blobs"]:
        if "refused" in blob:
            continue
        episodes = blob["belief_sweep"]["per_episode"] if steered else blob["per_episode"]
        out.append(np.asarray(episodes["visible_steps"], dtype=float))
    return out


def report(benches: list[tuple[str, dict]]) -> tuple[dict, dict]:
    """The report, and the profile curves ``{scenario: {recipe: (taus, fractions)}}``."""
    scenarios = [r["scenario"] for r in benches[0][1]["rows"]]
    for name, bench in benches[1:]:
        theirs = [r["scenario"] for r in bench["rows"]]
        if theirs != scenarios or (bench["episodes"], bench["seed"]) != (benches[0][1]["episodes"], benches[0][1]["seed"]):
            raise SystemExit(
                f"bench_stats: {name} flew other episodes ({theirs}, {bench['episodes']} episodes, "
                f"seed {bench['seed']}) than {benches[0][0]}: compare benches of the same episodes"
            )
    results, curves, seed_means, oracle = [], {s: {} for s in scenarios}, {}, {}
    for name, bench in benches:
        for row in bench["rows"]:
            scenario = row["scenario"]
            oracle[scenario] = row["oracle"]["mean"]
            seeds = per_seed(row)
            seed_means[name, scenario] = np.array([s.mean() for s in seeds])
            entry = {"recipe": name, "scenario": scenario, "seeds": len(seeds),
                     "seed_means": [float(m) for m in seed_means[name, scenario]]}
            if seeds:
                entry.update(sweep_stats.aggregate(seeds))
                entry["belief_sweep"] = sweep_stats.aggregate(per_seed(row, steered=True))
                curves[scenario][name] = sweep_stats.profile(seeds, row["t_max"])
            results.append(entry)
    names = [n for n, _ in benches]
    flown = {n: [s for s in scenarios if len(seed_means[n, s])] for n in names}
    normalized = []
    for n in names:
        if flown[n]:
            figures = sweep_stats.normalized_aggregate([seed_means[n, s] for s in flown[n]], [oracle[s] for s in flown[n]])
            normalized.append({"recipe": n, "scenarios": flown[n], "of_oracle": figures})
    improvement = []
    for x in names:
        for y in names:
            common = [s for s in flown[x] if s in flown[y]]
            if x == y or not common:
                continue
            improvement.append({
                "recipe": x, "over": y, "scenarios": common,
                "probability": sweep_stats.probability_of_improvement(
                    [seed_means[x, s] for s in common], [seed_means[y, s] for s in common]),
                "per_scenario": [
                    {"scenario": s,
                     "probability": sweep_stats.probability_of_improvement([seed_means[x, s]], [seed_means[y, s]]),
                     "difference": sweep_stats.difference(seed_means[x, s], seed_means[y, s])}
                    for s in common
                ],
            })
    out = {
        "metric": "per-episode visible steps on the held-out episodes",
        "held_out": {"scenarios": scenarios, "episodes": benches[0][1]["episodes"], "seed": benches[0][1]["seed"]},
        "statistics": {"confidence": sweep_stats.CONFIDENCE, "bootstrap": "percentile (scipy.stats.bootstrap)",
                       "n_resamples": sweep_stats.N_RESAMPLES, "bootstrap_seed": sweep_stats.BOOTSTRAP_SEED,
                       "ci95": "episodes resampled within each seed", "ci95_seeds": "seeds resampled whole",
                       "of_oracle": "seeds resampled within each scenario"},
        "recipes": [{"recipe": n, "policies": b["policies"]} for n, b in benches],
        "results": results,
        "normalized": normalized,
        "probability_of_improvement": improvement,
    }
    return out, curves



def table(rep: dict) -> str:
    def figure(f: dict, key: str) -> str:
        ci = f[key]
        return f"{f['value']:6.1f} [{ci[0]:6.1f}, {ci[1]:6.1f}]" if ci else f"{f['value']:6.1f} [   n/a,    n/a]"

    lines = [f"{rep['metric']}; 95 % bootstrap intervals, over the episodes within seeds and over the seeds",
             f"{'recipe':<12} {'scenario':<22} {'seeds':>5}  {'IQM (episodes)':<23} {'IQM (seeds)':<23} {'mean (seeds)':<23}"]
    for r in rep["results"]:
        if "iqm" not in r:
            lines.append(f"{r['recipe']:<12} {r['scenario']:<22} {0:>5}  refused")
            continue
        lines.append(f"{r['recipe']:<12} {r['scenario']:<22} {r['seeds']:>5}  {figure(r['iqm'], 'ci95'):<23} "
                     f"{figure(r['iqm'], 'ci95_seeds'):<23} {figure(r['mean'], 'ci95_seeds'):<23}")
    def share(f: dict) -> str:
        ci = f["ci95"]
        return f"{100 * f['value']:.1f} % [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}]" if ci else f"{100 * f['value']:.1f} %"

    for n in rep["normalized"]:
        o = n["of_oracle"]
        lines.append(f"{n['recipe']}: of the oracle over {len(n['scenarios'])} scenarios (seeds' means), "
                     f"IQM {share(o['iqm'])}, mean {share(o['mean'])}")
    for p in rep["probability_of_improvement"]:
        lines.append(f"P({p['recipe']} > {p['over']}) = {p['probability']:.2f} over {len(p['scenarios'])} scenarios")
        for c in p["per_scenario"]:
            d = c["difference"]
            ci = d["ci95_seeds"]
            interval = f"[{ci[0]:+.1f}, {ci[1]:+.1f}]" if ci else "[n/a]"
            lines.append(f"  {c['scenario']:<22} P = {c['probability']:.2f}, mean difference {d['value']:+.1f} {interval}")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m tfdqn.bench_stats",
        description="IQM, bootstrap intervals, probabilities of improvement and performance profiles "
        "for `tfdqn bench generalise --json` reports, one recipe each.",
    )
    parser.add_argument("benches", nargs="+", metavar="[NAME=]FILE", help="a bench's JSON, named by NAME or its stem")
    parser.add_argument("--json", help="write the report here")
    parser.add_argument("--plot", help="write the performance profiles here (PNG)")
    args = parser.parse_args(argv)
    rep, curves = report([load(b) for b in args.benches])
    sys.stdout.write(table(rep))
    if args.json:
        path = Path(args.json)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps(rep, indent=1) + "\n")
        tmp.replace(path)
    if args.plot:
        plot_grid({k: v for k, v in curves.items() if v}, args.plot)
    return 0


def plot_grid(curves: dict, path) -> None:
    """The performance profiles, three panels a row (``sweep_stats.plot_profiles``
    lays them out in one row, which nine scenarios make too wide)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = min(3, len(curves))
    rows = -(-len(curves) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 3.3 * rows), squeeze=False)
    for ax in axes.flat[len(curves):]:
        ax.set_visible(False)
    for ax, (scenario, recipes) in zip(axes.flat, curves.items()):
        for recipe, (taus, fractions) in recipes.items():
            ax.step(taus, fractions, where="post", label=recipe)
        ax.set_title(scenario)
        ax.set_xlabel("visible steps tau")
        ax.set_ylabel("episodes > tau")
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    tmp = Path(str(path) + ".tmp.png")
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    tmp.replace(path)


if __name__ == "__main__":
    sys.exit(main())
