#!/usr/bin/env bash
# Rerun every evaluation whose JSON the docs' figures come from
# (docs/figures.md), then check the docs against them. Deterministic: on an
# unchanged tree it writes the same files.
set -euo pipefail
cd "$(dirname "$0")/../.."
tfdqn=${TFDQN:-target/release/tfdqn}
mkdir -p docs/results/baselines docs/results/no-sweep
for s in paper-n3 paper-n5 paper-n7; do
  for p in random greedy lookahead belief oracle; do
    "$tfdqn" eval --scenario "$s" --policy "$p" --episodes 100 --seed 0 --quiet \
      --json "docs/results/baselines/$s-$p.json" > /dev/null
  done
done
for s in random-n5 city-family city-fleet; do
  for p in greedy belief oracle; do
    "$tfdqn" eval --scenario "$s" --policy "$p" --episodes 100 --seed 0 --quiet --jobs 2 \
      --json "docs/results/baselines/$s-$p.json" > /dev/null
  done
done
for name in paper-n3 paper-n5 paper-n7 paper-n3-to-n5 paper-n5-to-n7 paper-n3-to-n7 general city-family; do
  scenario=$(sed -n 's/^  "scenario": "\(.*\)",$/\1/p' "policies/measured/$name.json")
  "$tfdqn" eval --scenario "$scenario" --policy "policies/$name.tfdqn" --episodes 100 --seed 0 --quiet \
    --no-sweep --json "docs/results/no-sweep/$name.json" > /dev/null
done
# The general blob shipped before the flying world's (policies/README.md).
"$tfdqn" eval --scenario random-n5 --policy policies/experiments/general-random-n5.tfdqn --episodes 100 \
  --seed 0 --quiet --no-sweep --json docs/results/no-sweep/general-random-n5.json > /dev/null
# Generalisation: the family's held-out cities (seed 2026, never used in
# development), every policy on the same 200 episodes, with and without the
# lost-target sweep (docs/training.md, "Families").
mkdir -p docs/results/generalisation
for p in greedy lookahead; do
  "$tfdqn" eval --scenario city-family --policy "$p" --episodes 200 --seed 2026 --quiet --jobs 2 \
    --json "docs/results/generalisation/city-family-$p.json" > /dev/null
done
# with_and_without_sweep SCENARIO BLOB...: each blob (a path: the shipped
# ones in policies/, the experiments in policies/experiments/) on SCENARIO's
# held-out episodes, with the sweep and without it, into a file named for
# the blob's file name.
with_and_without_sweep() {
  local scenario=$1 blob name sweep flag
  shift
  for blob in "$@"; do
    name=$(basename "$blob" .tfdqn)
    for sweep in sweep no-sweep; do
      flag=$([ "$sweep" = no-sweep ] && echo --no-sweep || true)
      "$tfdqn" eval --scenario "$scenario" --policy "$blob" --episodes 200 --seed 2026 \
        --quiet --jobs 2 $flag --json "docs/results/generalisation/$scenario-$name-$sweep.json" > /dev/null
    done
  done
}
with_and_without_sweep city-family policies/city-family.tfdqn policies/experiments/general-random-n5.tfdqn \
  policies/paper-n5.tfdqn
# The city-family recipe over its two training seeds on every shipped
# scenario's held-out episodes, against greedy, lookahead and the oracle
# (`tfdqn bench generalise`; docs/experiments.md, "Families").
"$tfdqn" bench generalise --policy policies/city-family.tfdqn \
  --policy policies/experiments/city-family-seed-1.tfdqn \
  --episodes 100 --seed 2026 --quiet --json docs/results/generalisation/bench.json > /dev/null
# The fleet recipe (city-fleet: city-family's cities flown by every shipped
# vehicle) over its two training seeds, on the same bench, and its network
# alone against the network with the sweep on the fleet's held-out episodes.
"$tfdqn" bench generalise --policy policies/city-fleet.tfdqn \
  --policy policies/experiments/city-fleet-seed-1.tfdqn \
  --episodes 100 --seed 2026 --quiet --json docs/results/generalisation/fleet.json > /dev/null
with_and_without_sweep city-fleet policies/city-fleet.tfdqn policies/experiments/city-fleet-seed-1.tfdqn
# The distilled fleet recipe (each blob one network distilled from two fleet
# runs; docs/training.md, "Distilling an ensemble"), likewise.
"$tfdqn" bench generalise --policy policies/city-fleet-distilled.tfdqn \
  --policy policies/experiments/city-fleet-distilled-seed-1.tfdqn \
  --episodes 100 --seed 2026 --quiet --json docs/results/generalisation/distilled.json > /dev/null
with_and_without_sweep city-fleet policies/city-fleet-distilled.tfdqn \
  policies/experiments/city-fleet-distilled-seed-1.tfdqn
with_and_without_sweep city-family policies/city-fleet-distilled.tfdqn \
  policies/experiments/city-fleet-distilled-seed-1.tfdqn
# The second generation (each blob distilled from two distilled blobs and two
# fleet runs on faster targets; docs/training.md, "A second generation").
"$tfdqn" bench generalise --policy policies/city-fleet-gen2.tfdqn \
  --policy policies/experiments/city-fleet-gen2-seed-1.tfdqn \
  --episodes 100 --seed 2026 --quiet --json docs/results/generalisation/gen2.json > /dev/null
# The same on a second evaluation seed, also never used in development: the
# causal ceiling's table (the belief planner beside the oracle, and the
# blobs with their sweep steered by the road-map belief; docs/experiments.md,
# "The causal ceiling") is both seeds.
"$tfdqn" bench generalise --policy policies/city-fleet-gen2.tfdqn \
  --policy policies/experiments/city-fleet-gen2-seed-1.tfdqn \
  --episodes 100 --seed 2027 --quiet --json docs/results/generalisation/gen2-seed-2027.json > /dev/null
# The flying recipe (contract v2, trained in the flying world; docs/training.md,
# "Training in the flying world"), its three seeds, on the hop and in wind on
# the same episodes; the second generation and the fleet recipe in the same
# wind, to compare.
flying="--policy policies/experiments/flying.tfdqn --policy policies/experiments/flying-seed-1.tfdqn \
  --policy policies/experiments/flying-seed-2.tfdqn"
"$tfdqn" bench generalise $flying --episodes 100 --seed 2026 --quiet \
  --json docs/results/generalisation/flying.json > /dev/null
"$tfdqn" bench generalise $flying --dynamics windy --episodes 100 --seed 2026 --quiet \
  --json docs/results/generalisation/flying-windy.json > /dev/null
# The flying recipe distilled, the general blob's: each blob one network
# distilled in the flying world from three flying runs of its own
# (docs/training.md, "Distilling the flying runs"), on the same episodes.
flying_distilled="--policy policies/general.tfdqn --policy policies/experiments/general-seed-1.tfdqn"
"$tfdqn" bench generalise $flying_distilled --episodes 100 --seed 2026 --quiet \
  --json docs/results/generalisation/flying-distilled.json > /dev/null
"$tfdqn" bench generalise $flying_distilled --dynamics windy --episodes 100 --seed 2026 --quiet \
  --json docs/results/generalisation/flying-distilled-windy.json > /dev/null
"$tfdqn" bench generalise --policy policies/city-fleet-gen2.tfdqn \
  --policy policies/experiments/city-fleet-gen2-seed-1.tfdqn --dynamics windy \
  --episodes 100 --seed 2026 --quiet --json docs/results/generalisation/gen2-windy.json > /dev/null
"$tfdqn" bench generalise --policy policies/city-fleet.tfdqn \
  --policy policies/experiments/city-fleet-seed-1.tfdqn --dynamics windy \
  --episodes 100 --seed 2026 --quiet --json docs/results/generalisation/fleet-windy.json > /dev/null
# The network alone against the network with its sweep, paired episode by
# episode on 2,000 held-out episodes of each family, for the fleet's three
# recipes (`tfdqn bench sweep`; the learned search's goal, docs/training.md,
# "A second generation").
"$tfdqn" bench sweep --policy policies/city-fleet.tfdqn --policy policies/experiments/city-fleet-seed-1.tfdqn \
  --policy policies/city-fleet-distilled.tfdqn \
  --policy policies/experiments/city-fleet-distilled-seed-1.tfdqn \
  --policy policies/city-fleet-gen2.tfdqn --policy policies/experiments/city-fleet-gen2-seed-1.tfdqn \
  --scenario city-fleet --scenario city-family --episodes 2000 --seed 2026 --quiet --jobs 2 \
  --json docs/results/generalisation/sweep-gap.json > /dev/null
# What no flight sees: the second generation and the oracle on the held-out
# episodes of the two scenarios still short of their goals, whose JSON counts
# the steps with the target under a roof (docs/experiments.md, "What no flight
# sees").
for s in authors-sim urban-hard; do
  for p in oracle policies/city-fleet-gen2.tfdqn policies/experiments/city-fleet-gen2-seed-1.tfdqn; do
    "$tfdqn" eval --scenario "$s" --policy "$p" --episodes 100 --seed 2026 --quiet --jobs 2 \
      --json "docs/results/generalisation/hidden-$s-$(basename "$p" .tfdqn).json" > /dev/null
  done
done
"$tfdqn" docs --check
