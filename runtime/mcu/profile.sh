#!/usr/bin/env bash
# Where the Cortex-M4F's instructions go: runs the check image that
# check.sh built (run check.sh first) in QEMU with its instruction trace and
# prints the functions that executed the most instructions, with their
# share. Counts are exact (QEMU executes every instruction it reports), the
# same on every run; the check image runs the golden vectors, then the
# forward passes, ticks and belief updates check.sh times, so a function's
# share is of all of them. A bench script, not part of .ci/run (it takes
# about a minute).
#
#   bash runtime/mcu/profile.sh [TOP]    (TOP: how many functions, 30)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
image="${CARGO_TARGET_DIR:-$repo/target}/mcu/thumbv7em-none-eabihf/release/tfdqn-mcu"
[ -f "$image" ] || { echo "profile: no check image at $image (run runtime/mcu/check.sh first)" >&2; exit 1; }
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
# The trace is gigabytes: it streams through a FIFO instead of a file.
mkfifo "$work/trace"
python3 "$here/profile.py" "$work/trace" "${1:-30}" &
reader=$!
timeout 600 qemu-system-arm -machine mps2-an386 -cpu cortex-m4 -nographic -icount shift=0 \
    -semihosting-config enable=on,target=native -kernel "$image" \
    -d in_asm,exec,nochain -D "$work/trace" > "$work/semihosting.txt"
wait "$reader"
