#!/usr/bin/env bash
# Contract v1 against v2 (docs/training.md, "Observation contract v2"):
# the default config trained on paper-n5-multicopter (4 Hz decisions, the
# multicopter within PX4's limits) with each contract, training seeds 0, 1
# and 2, and v2 with one feature group left out (seed 0), each evaluated on
# seeds 0.. (100 episodes), which no choice here was made on: the
# comparisons were read on evaluation seed 11 first.
# Trains into runs/contract/ (about 100 s a v2 run, 60 s a v1 run on this
# machine's two cores).
set -euo pipefail
cd "$(dirname "$0")/../../.."
tfdqn=${TFDQN:-target/release/tfdqn}
out=docs/results/contract
runs=${RUNS:-runs/contract}
train() { # name seed config...
  local name=$1 seed=$2
  shift 2
  [ -f "$runs/$name/policy.tfdqn" ] ||
    "$tfdqn" train --scenario paper-n5-multicopter --out "$runs/$name" --steps 1200000 \
      --seed "$seed" "$@" > "$runs/$name.log"
  "$tfdqn" eval --policy "$runs/$name/policy.tfdqn" --scenario paper-n5-multicopter \
    --episodes 100 --seed 0 --quiet --json "$out/$name.json" > "$runs/$name.eval.txt"
}
mkdir -p "$runs"
for s in 0 1 2; do
  train "v1-s$s" "$s" --set observation=v1
  train "v2-s$s" "$s" --set observation=v2
done
for g in motion belief walls; do
  train "v2-no-$g-s0" 0 --set observation=v2 --set "drop_features=[\"$g\"]"
done
# v1's blobs steered by the belief too: v2 always is.
for s in 0 1 2; do
  "$tfdqn" eval --policy "$runs/v1-s$s/policy.tfdqn" --scenario paper-n5-multicopter \
    --episodes 100 --seed 0 --quiet --belief-sweep --json "$out/v1-s$s-belief-sweep.json" > "$runs/v1-s$s-belief.eval.txt"
done
