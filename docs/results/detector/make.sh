#!/usr/bin/env bash
# The detector's figures in docs/camera.md: the shipped detector
# (policies/detector.tfdet) judged on held-out frames of scenarios it was
# not trained on, and tracking on its detections against the truth
# sensor, on the same episodes. All deterministic.
#
# The training run that made the shipped blob wrote train.json:
#   tfdqn train-detector --out policies/detector.tfdet \
#     --json docs/results/detector/train.json
# (its defaults: 60,000 frames, 40,000 steps, a learning rate of 3e-3)
# (then `cargo run --release -p tfdqn-tools --example make_detector_golden`
# for the golden frames the runtime and the Cortex-M4F check hold it to).
set -euo pipefail
cd "$(dirname "$0")/../../.."
tfdqn=${TFDQN:-target/release/tfdqn}
out=docs/results/detector
# Trained on city-family, random-n5 and helsinki-windows (the training
# episode stream); judged on other scenarios' evaluation episodes.
for s in urban-hard authors-sim paper-n7 city-fleet helsinki-south; do
  "$tfdqn" bench detector --scenario "$s" --frames 8000 --seed 2026 --traffic 8 --json "$out/bench-$s.json"
done
# Tracking: the truth sensor, then the camera alone and with 8
# look-alike cars, for greedy and the general blob.
ev() { "$tfdqn" eval --episodes 50 --seed 2026 --quiet --jobs 2 "$@"; }
for s in paper-n3 city-family urban-hard; do
  for p in greedy policies/general.tfdqn; do
    name="$s-$(basename "$p" .tfdqn)"
    ev --scenario "$s" --policy "$p" --json "$out/eval-$name-truth.json"
    ev --scenario "$s" --policy "$p" --sensor camera --traffic 0 --json "$out/eval-$name-camera.json"
    ev --scenario "$s" --policy "$p" --sensor camera --traffic 8 --json "$out/eval-$name-camera-traffic.json"
  done
done
