#!/usr/bin/env bash
# Decision cost of the default network in instructions, with callgrind
# (repeatable where wall-clock time is not). Runs the decide_loop example
# with 0 and N decisions, subtracts, and prints instructions per decision and
# per multiply-accumulate, for the forward pass alone and the whole tick.
#
#   bash runtime/bench/callgrind.sh [N]                   (default N = 2000)
#   TARGET_CPU=x86-64-v3 bash runtime/bench/callgrind.sh  (AVX2 build, own target dir)
#
# The default x86-64 target is SSE2 only, which has no byte-to-word sign
# extension; x86-64-v2 (SSE4.1) and up let the compiler turn the int8 dot
# product into pmovsxbw + pmaddwd.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../.."
n="${1:-2000}"
command -v valgrind >/dev/null || { echo "callgrind.sh: valgrind is not installed" >&2; exit 1; }
target_dir="${CARGO_TARGET_DIR:-target}"
if [ -n "${TARGET_CPU:-}" ]; then
    export RUSTFLAGS="${RUSTFLAGS:-} -C target-cpu=$TARGET_CPU"
    target_dir="$target_dir/callgrind-$TARGET_CPU"
fi
echo "target cpu: ${TARGET_CPU:-x86-64 (baseline)}"
cargo build --quiet --release -p tfdqn-runtime --features std --example decide_loop --target-dir "$target_dir"
bin="$target_dir/release/examples/decide_loop"
out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT

instructions() { # mode count -> total instructions (Ir)
    valgrind --tool=callgrind --callgrind-out-file="$out/cg.$1.$2" "$bin" "$1" "$2" >"$out/stdout" 2>"$out/stderr"
    grep -E '^(summary|totals):' "$out/cg.$1.$2" | head -1 | awk '{print $2}'
}
macs="$("$bin" infer 1 | sed -E 's/.*macs=([0-9]+).*/\1/')"
for mode in infer step shield crowded; do
    base="$(instructions "$mode" 0)"
    full="$(instructions "$mode" "$n")"
    awk -v b="$base" -v f="$full" -v n="$n" -v m="$macs" -v mode="$mode" 'BEGIN {
        per = (f - b) / n
        printf "%-5s %d decisions: %.0f instructions per decision, %.3f per MAC (%d MACs)\n", mode, n, per, per / m, m
    }'
done
