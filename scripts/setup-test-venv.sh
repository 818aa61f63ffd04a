#!/usr/bin/env bash
# Installs the independent readers the recording tests check against into .venv at the
# repository root: the official Rerun reader and viewer (PyPI rerun-sdk, the version the
# `rerun` crate is pinned to) and the MCAP reader with its ROS 2 decoder (PyPI mcap,
# mcap-ros2-support) and Cyclone DDS (PyPI cyclonedds: the robot emulator the real-robot
# tests drive over ROS 2 topics). Idempotent: does nothing when the venv already has these versions.
# Prints the venv's path.
set -euo pipefail
PACKAGES=("rerun-sdk==0.36.3" "mcap==1.6.0" "mcap-ros2-support==0.6.0" "cyclonedds==11.0.1")
root="$(cd "$(dirname "$0")/.." && pwd)"
venv="${TEST_VENV:-${RERUN_VENV:-$root/.venv}}"
py="$venv/bin/python"
have() {
    [ -x "$py" ] && "$py" - "${PACKAGES[@]}" <<'PY' 2>/dev/null
import importlib.metadata as m, sys
sys.exit(any(m.version(p.split("==")[0]) != p.split("==")[1] for p in sys.argv[1:]))
PY
}
if have; then
    echo "$venv"
    exit 0
fi
# Several tests may start at once: one installs, the others wait for it.
exec 9>"$root/.venv.lock"
flock 9
if ! have; then
    echo "setting up $venv with ${PACKAGES[*]} (PyPI)…" >&2
    python3 -m venv "$venv" >&2
    "$py" -m pip install --quiet --disable-pip-version-check "${PACKAGES[@]}" >&2
    # No usage statistics from tests or viewers started here.
    "$venv/bin/rerun" analytics disable >/dev/null 2>&1 || true
fi
echo "$venv"
