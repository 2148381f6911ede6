#!/usr/bin/env bash
# Builds the `tfdqn` Python package as a wheel: one file that installs into
# any environment of CPython 3.11 or later on this platform (the stable ABI)
# with no Rust and no build there.
#
#   bash python/build-wheel.sh [OUT_DIR]        (default: dist/)
#   pip install OUT_DIR/tfdqn-*.whl
#
# Needs Rust and Python 3.11+. Maturin comes from PyPI into a venv of its own
# under the cache folder, and the Rust build goes to
# $CARGO_TARGET_DIR, by default the cache folder too, so nothing is written
# into the checkout but the wheel. The cache folder is
# ${XDG_CACHE_HOME:-~/.cache}/tfdqn; a second build reuses what is there.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-dist}
cache=${XDG_CACHE_HOME:-$HOME/.cache}/tfdqn
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-$cache/target}
builder=$cache/maturin-venv
if [ ! -x "$builder/bin/maturin" ]; then
    python3 -m venv "$builder"
    "$builder/bin/pip" install --quiet --disable-pip-version-check "maturin>=1.7,<2"
fi
mkdir -p "$out"
# --locked: the workspace's Cargo.lock as it is; strip: no debug info.
"$builder/bin/maturin" build --release --locked --strip --manifest-path python/Cargo.toml --out "$out"
