#!/usr/bin/env bash
# The belief-steered sweep against the grid's (docs/experiments.md, "A
# road-map belief"): the second-generation fleet blob on the held-out
# episodes (seed 2026) of six shipped scenarios, with its sweep on the
# grid and steered by the belief (`eval --belief-sweep`). Deterministic.
set -euo pipefail
cd "$(dirname "$0")/../../.."
tfdqn=${TFDQN:-target/release/tfdqn}
out=docs/results/belief
for s in authors-sim urban-hard city-family city-fleet paper-n5 random-n5; do
  for search in grid belief; do
    flag=$([ "$search" = belief ] && echo --belief-sweep || true)
    "$tfdqn" eval --scenario "$s" --policy policies/city-fleet-gen2.tfdqn --episodes 100 --seed 2026 \
      --quiet --jobs 2 $flag --json "$out/$s-$search.json" > /dev/null
  done
done
"$tfdqn" docs --check
