#!/usr/bin/env bash
# Five independent instances of the fleet recipe and of the distilled fleet
# recipe (docs/training.md, "Distilling an ensemble": each distilled blob
# from two fleet runs of its own), their held-out bench and its statistics
# (docs/experiments.md, "Five seeds: what the comparisons hold"):
#   cargo build --release && bash docs/results/generalisation/five-seeds/make.sh RUNS
# RUNS is a scratch folder for the fifteen training runs (fleet seeds 0-9,
# distilled seeds 0-4), then two benches: well over an hour on a 2-core
# machine, less with the loops' lines split over two shells (each
# distillation after its two teachers). The blobs it benches are in
# policies/experiments/five-seeds/
# (SHA256SUMS there: the trainer is deterministic from its seed, so a rerun
# with this build writes the same bytes); the benches ran on the runs'
# own copies, whose paths the JSONs name.
# The statistics need the wheel with its `sweep` extra (docs/python.md).
set -euo pipefail
cd "$(dirname "$0")/../../../.."
tfdqn=${TFDQN:-target/release/tfdqn}
runs=${1:?usage: make.sh RUNS (a scratch folder for the training runs)}
out=docs/results/generalisation/five-seeds
fleet=(--scenario city-fleet --steps 4800000 --quiet
  --set buffer_size=1000000 --set save_replay=false --set lr_floor=2e-5)
for s in 0 1 2 3 4 5 6 7 8 9; do
  "$tfdqn" train "${fleet[@]}" --seed "$s" --out "$runs/fleet-$s" > "$runs/fleet-$s.log"
done
for s in 0 1 2 3 4; do
  "$tfdqn" train "${fleet[@]}" --seed "$s" --out "$runs/distilled-$s" \
    --teacher "$runs/fleet-$((2 * s))" --teacher "$runs/fleet-$((2 * s + 1))" > "$runs/distilled-$s.log"
done
for recipe in fleet distilled; do
  "$tfdqn" bench generalise --episodes 100 --seed 2026 --jobs 1 --quiet \
    $(for s in 0 1 2 3 4; do echo --policy "$runs/$recipe-$s/policy.tfdqn"; done) \
    --json "$out/$recipe.json" > "$runs/$recipe-bench.log"
done
python -m tfdqn.bench_stats fleet="$out/fleet.json" distilled="$out/distilled.json" \
  --json "$out/report.json" --plot docs/img/five-seeds-profile.png
