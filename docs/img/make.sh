#!/usr/bin/env bash
# Regenerate every picture under docs/img/ with the commands that
# docs/pictures.md shows, printing each command as it runs.
#
#   bash docs/img/make.sh
#
# Each paper scenario is flown by its shipped policy, policies/paper-nN.tfdqn,
# when there is one, and by the `lookahead` baseline otherwise. The training
# curves come from the runs in $RUNS (default: the runs that trained the
# shipped paper-n3, paper-n5 and paper-n7 policies). Needs chromium for the
# replay screenshots (Debian: apt-get install -y chromium).
set -euo pipefail
cd "$(dirname "$0")/../.."

TFDQN=${TFDQN:-target/release/tfdqn}
if [ ! -x "$TFDQN" ]; then
    cargo build --release -p tfdqn-tools
fi
CHROMIUM=${CHROMIUM:-$(command -v chromium || command -v chromium-browser || command -v google-chrome || true)}
if [ -z "$CHROMIUM" ]; then
    echo "make.sh: chromium is needed for the replay screenshots (apt-get install -y chromium)" >&2
    exit 1
fi
img=docs/img
profile=$(mktemp -d)
trap 'rm -rf "$profile"' EXIT

run() {
    echo "+ $*"
    "$@"
}

# A screenshot of a replay page, paused at a tick (`#t=`), in a 1200 x 900 window.
screenshot() {
    local page=$1 tick=$2 png=$3
    echo "+ chromium --headless --screenshot=$png --window-size=1200,900 file://$PWD/$page#t=$tick"
    "$CHROMIUM" --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
        --disable-background-networking --disable-component-update --disable-sync \
        --hide-scrollbars --force-device-scale-factor=1 --user-data-dir="$profile" \
        --window-size=1200,900 --screenshot="$PWD/$png" "file://$PWD/$page#t=$tick" 2>/dev/null
}

policy_for() {
    if [ -f "policies/$1.tfdqn" ]; then echo "policies/$1.tfdqn"; else echo lookahead; fi
}

for n in 3 5 7; do
    scenario=paper-n$n
    policy=$(policy_for "$scenario")
    run "$TFDQN" plot trajectory --scenario "$scenario" --policy "$policy" --seed 0 --out "$img/trajectory-$scenario.png"
    run "$TFDQN" replay --scenario "$scenario" --policy "$policy" --seed 0 --out "$img/replay-$scenario.html"
    screenshot "$img/replay-$scenario.html" 150 "$img/replay-$scenario.png"
done

# The downward camera (docs/camera.md): eight frames of a city-family
# episode, the general blob flying, eight look-alike cars on the roads.
frames=$(mktemp -d)
run "$TFDQN" render --scenario city-family --policy policies/general.tfdqn --seed 3 --traffic 8 \
    --frames 8 --every 25 --out "$frames/frames" --sheet "$img/camera-city-family.png"
rm -r "$frames"

# The training runs of the shipped policies: `reproduce` writes them (see
# policies/README.md); it takes long, so this script does not start it.
RUNS=${RUNS:-"runs/reproduce-full/paper-n3 runs/reproduce-full/paper-n5 runs/reproduce-full/paper-n7"}
for r in $RUNS; do
    if [ ! -f "$r/metrics.csv" ]; then
        echo "make.sh: $r/metrics.csv is missing: run \`$TFDQN reproduce --budget full --out runs/reproduce-full\` first, or set RUNS" >&2
        exit 1
    fi
done
# shellcheck disable=SC2086 # $RUNS is a list of run folders.
run "$TFDQN" plot curves $RUNS --out "$img/curves.png"
