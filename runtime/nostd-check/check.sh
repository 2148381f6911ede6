#!/usr/bin/env bash
# The runtime's no_std claim, checked (called by .ci/run, runnable by hand
# from anywhere):
#   1. the runtime builds on its own with default features off (not inside a
#      workspace build, where feature unification can turn `std` on);
#   2. no dependency of the no_std build has its `std` feature on;
#   3. a #![no_std] #![no_main] program with panic = "abort" links the decide
#      path and runs it;
#   4. the same for thumbv7em-none-eabihf, where that target is installed,
#      and the MAVLink link with it (on the host where it is not).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
runtime_dir="$(dirname "$here")"
target_dir="${CARGO_TARGET_DIR:-$runtime_dir/../target}/nostd-check"
manifest="$here/Cargo.toml"

echo "nostd-check: runtime alone, default features off"
cargo build --quiet --manifest-path "$runtime_dir/Cargo.toml" --lib --no-default-features \
    --target-dir "$target_dir/standalone"

echo "nostd-check: no std feature in the dependency tree"
tree="$(cargo tree --manifest-path "$manifest" -e features --prefix none --target-dir "$target_dir" 2>/dev/null \
    || cargo tree --manifest-path "$manifest" -e features --prefix none)"
if grep -E 'feature "(std|use-std|alloc)"' <<<"$tree"; then
    echo "nostd-check: FAILED: a dependency of the no_std build enables std or alloc" >&2
    exit 1
fi

thumb=thumbv7em-none-eabihf
has_thumb=$(rustup target list --installed 2>/dev/null | grep -qx "$thumb" && echo 1 || echo 0)
# The link on the host only where the bare-metal build below cannot run:
# that one proves more (no std to fall back on) and the mavlink dialect is
# the slowest thing this script compiles.
if [ "$has_thumb" = 0 ]; then
    echo "nostd-check: runtime alone with the MAVLink link (--features mavlink)"
    cargo build --quiet --manifest-path "$runtime_dir/Cargo.toml" --lib --no-default-features --features mavlink \
        --target-dir "$target_dir/standalone-mavlink"
fi
# Nothing pruned: the extension fields come from the code generator as a
# build-dependency only (runtime/Cargo.toml), so no std crate is a normal
# dependency of the link.
tree="$(cargo tree --manifest-path "$runtime_dir/Cargo.toml" --no-default-features --features mavlink \
    -e normal,features --prefix none)"
if grep -E 'feature "(std|use-std|alloc)"' <<<"$tree"; then
    echo "nostd-check: FAILED: a dependency of the no_std MAVLink link enables std or alloc" >&2
    exit 1
fi

echo "nostd-check: #![no_std] #![no_main] program, panic = abort"
cargo build --quiet --release --manifest-path "$manifest" --bin tfdqn-nostd-check --target-dir "$target_dir"
bin="$target_dir/release/tfdqn-nostd-check"
if nm -C "$bin" 2>/dev/null | grep -q 'std::rt::lang_start'; then
    echo "nostd-check: FAILED: the binary contains Rust's std runtime" >&2
    exit 1
fi
set +e
"$bin"
action=$?
set -e
if [ "$action" -ge 6 ]; then
    echo "nostd-check: FAILED: the program exited $action, not an action index" >&2
    exit 1
fi
echo "nostd-check: decide path ran without std and chose action $action"

# Stack of one load + decision, measured: massif's peak stack of the program
# deciding, less its peak when it returns at once (C start-up and the loader).
if command -v valgrind >/dev/null; then
    peak() {
        valgrind --tool=massif --stacks=yes --massif-out-file="$target_dir/massif.out" "$bin" "$@" >/dev/null 2>&1 || true
        grep -E '^mem_stacks_B=' "$target_dir/massif.out" | cut -d= -f2 | sort -n | tail -1
    }
    decide_peak="$(peak)"
    base_peak="$(peak baseline)"
    heap="$(grep -E '^mem_heap_B=' "$target_dir/massif.out" | cut -d= -f2 | sort -n | tail -1)"
    echo "nostd-check: stack of Blob::load + Agent::step: $((decide_peak - base_peak)) bytes (massif peak $decide_peak, baseline $base_peak), heap $heap bytes"
fi

if [ "$has_thumb" = 1 ]; then
    echo "nostd-check: building for $thumb"
    cargo build --quiet --release --manifest-path "$manifest" --lib --target "$thumb" --target-dir "$target_dir"
    cargo build --quiet --manifest-path "$runtime_dir/Cargo.toml" --lib --no-default-features \
        --target "$thumb" --target-dir "$target_dir/standalone"
    echo "nostd-check: the MAVLink link for $thumb (--features mavlink)"
    cargo build --quiet --manifest-path "$runtime_dir/Cargo.toml" --lib --no-default-features --features mavlink \
        --target "$thumb" --target-dir "$target_dir/standalone-mavlink"
else
    echo "nostd-check: $thumb is not installed, bare-metal build skipped (rustup target add $thumb)"
fi
echo "nostd-check: ok"
