#!/usr/bin/env bash
# The two objectives (docs/training.md, "Two objectives"): on 100 held-out
# episodes of paper-n3/5/7 and of city-family's cities (seed 2026, never
# used in development), the
# blobs trained for the paper's reward (`policies/experiments/S-objective-paper.tfdqn`),
# the visible-steps blobs (`policies/S.tfdqn`), greedy and lookahead, each
# into docs/results/objective/S-WHO.json; then, into lead.json, each
# objective's standing on the same episodes: the paper-objective blob's
# lead over lookahead in reward per tick (paired, with its 95 % interval),
# and whether any baseline Pareto-dominates the visible-steps blob on
# (visible steps, mean distance).
#   cargo build --release && bash docs/results/objective/make.sh
set -euo pipefail
cd "$(dirname "$0")/../../.."
tfdqn=${TFDQN:-target/release/tfdqn}
out=docs/results/objective
for s in paper-n3 paper-n5 paper-n7 city-family; do
    for who in greedy lookahead visible paper; do
        case $who in
        visible) policy=policies/$s.tfdqn ;;
        paper) policy=policies/experiments/$s-objective-paper.tfdqn ;;
        *) policy=$who ;;
        esac
        "$tfdqn" eval --scenario "$s" --policy "$policy" --episodes 100 --seed 2026 --quiet \
            --json "$out/$s-$who.json" >/dev/null
    done
done
python3 - "$out" >"$out/lead.json" <<'PY'
import json, math, sys

out = sys.argv[1]
# Student's t at 97.5 % for 99 degrees of freedom, as world::metrics uses
# for 61 to 120.
T975 = 1.980
rows = []
for s in ("paper-n3", "paper-n5", "paper-n7", "city-family"):
    e = {w: json.load(open(f"{out}/{s}-{w}.json")) for w in ("greedy", "lookahead", "visible", "paper")}
    ours = e["paper"]["per_episode"]["reward_per_tick"]
    theirs = e["lookahead"]["per_episode"]["reward_per_tick"]
    d = [a - b for a, b in zip(ours, theirs)]
    n = len(d)
    mean = sum(d) / n
    sd = math.sqrt(sum((x - mean) ** 2 for x in d) / (n - 1))
    v = e["visible"]["stats"]

    def dominates(b):
        b = e[b]["stats"]
        vis, dist = b["visible_steps"]["mean"], b["avg_distance"]["mean"]
        mine = (v["visible_steps"]["mean"], v["avg_distance"]["mean"])
        return vis >= mine[0] and dist <= mine[1] and (vis, dist) != mine

    rows.append({
        "scenario": s,
        "paper_reward_per_tick": e["paper"]["stats"]["reward_per_tick"],
        "lookahead_reward_per_tick": e["lookahead"]["stats"]["reward_per_tick"],
        "greedy_reward_per_tick": e["greedy"]["stats"]["reward_per_tick"],
        "lead_over_lookahead": {"mean": mean, "ci95": T975 * sd / math.sqrt(n)},
        "lead_share": mean / e["lookahead"]["stats"]["reward_per_tick"]["mean"],
        "paper_wins_episodes": sum(x > 0 for x in d),
        "visible_dominated_by": [b for b in ("greedy", "lookahead") if dominates(b)],
    })
print(json.dumps({"seed": 2026, "episodes": n, "rows": rows}, indent=1))
PY
echo "wrote $out/*.json"
