#!/usr/bin/env bash
# Installs the Python MAVLink peers the interop tests drive into .venv at the
# repository root: the reference implementation pymavlink
# (tests/pymavlink.rs), and the ground stations MAVSDK (the native
# `mavsdk` binding with its bundled library) and MAVProxy
# (tests/ground_stations.rs). MAVProxy comes without its optional
# dependencies (OpenCV, VTK, matplotlib: maps and graphs), which a
# non-interactive console does not load; pyserial and lxml are what it needs.
# Idempotent: a venv that already has the pinned versions is left alone.
set -euo pipefail
cd "$(dirname "$0")/../.."
PYMAVLINK_VERSION=2.4.50
MAVSDK_VERSION=4.1.0
MAVPROXY_VERSION=1.8.75
pinned() {
    .venv/bin/python - "$PYMAVLINK_VERSION" "$MAVSDK_VERSION" "$MAVPROXY_VERSION" <<'PY' 2>/dev/null
import sys
from importlib.metadata import version
want = dict(zip(["pymavlink", "mavsdk", "MAVProxy"], sys.argv[1:]))
sys.exit(any(version(name) != v for name, v in want.items()))
PY
}
if [ -x .venv/bin/python ] && pinned; then
    echo "pymavlink $PYMAVLINK_VERSION, mavsdk $MAVSDK_VERSION, MAVProxy $MAVPROXY_VERSION already in .venv"
    exit 0
fi
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/pip install --quiet --disable-pip-version-check "pymavlink==$PYMAVLINK_VERSION" "mavsdk==$MAVSDK_VERSION" pyserial lxml
.venv/bin/pip install --quiet --disable-pip-version-check --no-deps "MAVProxy==$MAVPROXY_VERSION"
.venv/bin/python -c "from importlib.metadata import version; print(*(f'{p} {version(p)}' for p in ['pymavlink', 'mavsdk', 'MAVProxy']), 'in .venv')"
