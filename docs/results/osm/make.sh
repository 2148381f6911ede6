#!/usr/bin/env bash
# Real cities (docs/results.md, "Real cities"): every policy on the same
# 100 held-out windows of central Helsinki (helsinki-windows, seed 2026,
# never used in development), the blobs trained there included
# (policies/README.md), and the world's steps per second with polygons
# beside paper-n7's, on one core.
#
#   bash docs/results/osm/make.sh [eval] [bench] [summary]
#   OLD_TFDQN=/path/to/old/tfdqn bash docs/results/osm/make.sh versus
#
# (`summary` rewrites windows.json from the eval files alone. `versus`
# sets paper-n7's world step beside another build's, OLD_TFDQN, which the
# docs name: eight alternated runs of 5 M steps each on one core, and
# callgrind's instruction counts of 300 k steps, into versus.json.)
set -euo pipefail
cd "$(dirname "$0")/../../.."
tfdqn=${TFDQN:-target/release/tfdqn}
out=docs/results/osm
parts=${*:-eval bench}
for part in $parts; do
  case $part in
    eval)
      for p in greedy lookahead belief oracle \
               policies/general.tfdqn policies/city-fleet-distilled.tfdqn policies/city-family.tfdqn \
               policies/experiments/helsinki-windows.tfdqn policies/experiments/helsinki-windows-seed-1.tfdqn; do
        name=$(basename "$p" .tfdqn)
        "$tfdqn" eval --scenario helsinki-windows --policy "$p" --episodes 100 --seed 2026 \
          --jobs 2 --quiet --json "$out/windows-$name.json"
      done
      ;;&
    eval|summary)
      # Each policy's share of the oracle's and of the belief planner's
      # visible steps, for the docs' table.
      python3 - "$out" <<'PY'
import json, sys
out = sys.argv[1]
names = ["greedy", "lookahead", "belief", "oracle", "general", "city-fleet-distilled", "city-family",
         "helsinki-windows", "helsinki-windows-seed-1"]
runs = {n: json.load(open(f"{out}/windows-{n}.json")) for n in names}
ref = {k: runs[k]["avg_visible_steps"] for k in ("oracle", "belief")}
summary = {
    n: {
        "visible_steps": r["avg_visible_steps"],
        "ci95": r["ci95"]["avg_visible_steps"],
        "collision_episodes": r["collision_episodes"],
        "of_oracle": r["avg_visible_steps"] / ref["oracle"],
        "of_belief": r["avg_visible_steps"] / ref["belief"],
    }
    for n, r in runs.items()
}
json.dump({"scenario": "helsinki-windows", "episodes": 100, "seed": 2026, "policies": summary},
          open(f"{out}/windows.json", "w"), indent=2)
PY
      ;;
    bench)
      # The whole shipped extract as one scenario (446 buildings over
      # 1012 x 1666 m), beside the 400 m window and the windows family.
      whole=$(mktemp -d)/helsinki-whole.toml
      "$tfdqn" import-osm builtin:helsinki --out "$whole" \
        --bbox 60.1641551,24.9351766,60.1791074,24.9534132
      # Alternated, so that all see the same machine.
      for run in 1 2 3; do
        for s in paper-n7 helsinki-south helsinki-windows "$whole"; do
          name=$(basename "$s" .toml)
          "$tfdqn" bench world --scenario "$s" --steps 3000000 --json "$out/bench-$name-$run.json"
        done
      done
      rm -r "$(dirname "$whole")"
      ;;
    versus)
      old=${OLD_TFDQN:?set OLD_TFDQN to the tfdqn of the other build}
      tmp=$(mktemp -d)
      for run in 1 2 3 4 5 6 7 8; do
        for side in old new; do
          bin=$tfdqn; [ "$side" = old ] && bin=$old
          "$bin" bench world --scenario paper-n7 --steps 5000000 --json "$tmp/$side-$run.json" > "$tmp/log" 2>&1
        done
      done
      for side in old new; do
        bin=$tfdqn; [ "$side" = old ] && bin=$old
        valgrind --tool=callgrind --callgrind-out-file="$tmp/cg-$side.out" \
          "$bin" bench world --scenario paper-n7 --steps 300000 > "$tmp/cg-$side.log" 2>&1
      done
      python3 - "$tmp" "$out" "$old" <<'PY'
import json, re, statistics, sys
tmp, out, old = sys.argv[1:]
def runs(side):
    return [json.load(open(f"{tmp}/{side}-{r}.json"))["steps_per_second"] for r in range(1, 9)]
def instructions(side):
    text = open(f"{tmp}/cg-{side}.log").read()
    return int(re.search(r"I\s+refs:\s+([\d,]+)", text).group(1).replace(",", ""))
result = {"scenario": "paper-n7", "old_build": old}
for side in ("old", "new"):
    r = runs(side)
    result[side] = {"steps_per_second": r, "median": statistics.median(r), "instructions_300k_steps": instructions(side)}
result["median_ratio"] = result["new"]["median"] / result["old"]["median"]
result["instruction_ratio"] = result["new"]["instructions_300k_steps"] / result["old"]["instructions_300k_steps"]
json.dump(result, open(f"{out}/versus.json", "w"), indent=2)
PY
      rm -r "$tmp"
      ;;
    *) echo "unknown part $part (eval, bench, summary, versus)" >&2; exit 2 ;;
  esac
done
