#!/usr/bin/env bash
# Installs the official Rerun reader and viewer (PyPI rerun-sdk, the version the `rerun` crate is
# pinned to) into .venv at the repository root, for the recording tests and for viewing.
# Idempotent: does nothing when the venv already has that version. Prints the venv's path.
set -euo pipefail
RERUN_VERSION=0.36.3
root="$(cd "$(dirname "$0")/.." && pwd)"
venv="${RERUN_VENV:-$root/.venv}"
py="$venv/bin/python"
if [ -x "$py" ] && "$py" -c "import importlib.metadata as m, sys; sys.exit(m.version('rerun-sdk') != '$RERUN_VERSION')" 2>/dev/null; then
    echo "$venv"
    exit 0
fi
# Several tests may start at once: one installs, the others wait for it.
exec 9>"$root/.venv.lock"
flock 9
if ! { [ -x "$py" ] && "$py" -c "import importlib.metadata as m, sys; sys.exit(m.version('rerun-sdk') != '$RERUN_VERSION')" 2>/dev/null; }; then
    echo "setting up $venv with rerun-sdk==$RERUN_VERSION (PyPI)…" >&2
    python3 -m venv "$venv" >&2
    "$py" -m pip install --quiet --disable-pip-version-check "rerun-sdk==$RERUN_VERSION" >&2
    # No usage statistics from tests or viewers started here.
    "$venv/bin/rerun" analytics disable >/dev/null 2>&1 || true
fi
echo "$venv"
