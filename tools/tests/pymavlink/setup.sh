#!/usr/bin/env bash
# Installs the reference MAVLink implementation, pymavlink, into .venv at the
# repository root, for tools/tests/pymavlink.rs. Idempotent: a venv that
# already has the pinned version is left alone.
set -euo pipefail
cd "$(dirname "$0")/../../.."
PYMAVLINK_VERSION=2.4.50
if [ -x .venv/bin/python ] && .venv/bin/python -c "import pymavlink, sys; from importlib.metadata import version; sys.exit(version('pymavlink') != '$PYMAVLINK_VERSION')" 2>/dev/null; then
    echo "pymavlink $PYMAVLINK_VERSION already in .venv"
    exit 0
fi
python3 -m venv .venv
.venv/bin/pip install --quiet --disable-pip-version-check "pymavlink==$PYMAVLINK_VERSION"
.venv/bin/python -c "from importlib.metadata import version; print('pymavlink', version('pymavlink'), 'in .venv')"
