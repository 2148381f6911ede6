#!/usr/bin/env bash
# The tracking table of docs/dynamics.md: the shipped blobs and the
# baselines flown by the multicopter, side by side with the discrete hop
# (docs/results/baselines/ and policies/measured/*.json hold those), and the blob
# trained with dynamics. The `eval` and lockstep rows are deterministic;
# the real-time SITL rows (`sitl-*`) are not (the firmware answers against
# the clock), and vary a little run to run.
set -euo pipefail
cd "$(dirname "$0")/../../.."
tfdqn=${TFDQN:-target/release/tfdqn}
out=docs/results/dynamics
ev() { "$tfdqn" eval --episodes 100 --seed 0 --quiet --jobs 2 "$@" > /dev/null; }
# At SITL's 10 Hz (the paper's move asks for 20 m/s), calm and windy.
for s in paper-n3 paper-n5 paper-n7; do
  for d in multicopter windy; do
    for p in greedy lookahead "policies/$s.tfdqn"; do
      ev --scenario "$s" --policy "$p" --dynamics "$d" --json "$out/$s-$d-$(basename "$p" .tfdqn).json"
    done
  done
done
# Without collision prevention (paper-n5-no-cp.toml), to show what it does.
for p in greedy lookahead policies/paper-n5.tfdqn; do
  ev --scenario "$out/paper-n5-no-cp.toml" --policy "$p" --json "$out/paper-n5-no-cp-$(basename "$p" .tfdqn).json"
done
# At 4 Hz (paper-n5-multicopter: the move is 8 m/s), calm and windy, with
# the blob trained there.
# The belief planner flies through the dynamics too; the oracle flies the
# hop that bounds the multicopter (docs/dynamics.md, "The ceiling under a
# multicopter").
for d in multicopter windy; do
  for p in greedy lookahead belief oracle policies/paper-n5.tfdqn policies/experiments/paper-n5-multicopter.tfdqn; do
    ev --scenario paper-n5-multicopter --policy "$p" --dynamics "$d" \
      --json "$out/paper-n5-4hz-$d-$(basename "$p" .tfdqn).json"
  done
done
# The one collision known in wind (docs/dynamics.md, "Collision
# prevention"): a random policy at the flyable 4 Hz, 500 episodes.
"$tfdqn" eval --scenario paper-n7 --policy random --dynamics windy --tick-ms 250 --seed 31 \
  --episodes 500 --quiet --jobs 2 --json "$out/paper-n7-4hz-windy-random-seed-31.json" > /dev/null
# The same flights through SITL in real time (the firmware against the
# clock, 10 episodes, ten times faster than real time).
for d in multicopter windy; do
  "$tfdqn" sitl run --scenario paper-n5 --policy policies/paper-n5.tfdqn --episodes 10 --seed 0 \
    --rate 10 --speed 10 --dynamics "$d" --quiet --json "$out/sitl-paper-n5-$d-paper-n5.json" > /dev/null
  "$tfdqn" sitl run --scenario paper-n5-multicopter --policy policies/experiments/paper-n5-multicopter.tfdqn \
    --episodes 10 --seed 0 --rate 4 --speed 10 --dynamics "$d" --quiet \
    --json "$out/sitl-paper-n5-4hz-$d-paper-n5-multicopter.json" > /dev/null
done
"$tfdqn" bench sitl --json "$out/bench-sitl.json" > /dev/null
