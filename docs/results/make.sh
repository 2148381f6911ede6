#!/usr/bin/env bash
# Rerun every evaluation whose JSON the docs' figures come from
# (docs/figures.md), then check the docs against them. Deterministic: on an
# unchanged tree it writes the same files.
set -euo pipefail
cd "$(dirname "$0")/../.."
tfdqn=${TFDQN:-target/release/tfdqn}
mkdir -p docs/results/baselines docs/results/no-sweep
for s in paper-n3 paper-n5 paper-n7; do
  for p in random greedy lookahead oracle; do
    "$tfdqn" eval --scenario "$s" --policy "$p" --episodes 100 --seed 0 --quiet \
      --json "docs/results/baselines/$s-$p.json" > /dev/null
  done
done
for p in greedy oracle; do
  "$tfdqn" eval --scenario random-n5 --policy "$p" --episodes 100 --seed 0 --quiet \
    --json "docs/results/baselines/random-n5-$p.json" > /dev/null
done
for name in paper-n3 paper-n5 paper-n7 paper-n3-to-n5 paper-n5-to-n7 paper-n3-to-n7 general; do
  scenario=$(sed -n 's/^  "scenario": "\(.*\)",$/\1/p' "policies/$name.json")
  "$tfdqn" eval --scenario "$scenario" --policy "policies/$name.tfdqn" --episodes 100 --seed 0 --quiet \
    --no-sweep --json "docs/results/no-sweep/$name.json" > /dev/null
done
"$tfdqn" docs --check
