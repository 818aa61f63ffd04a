#!/usr/bin/env bash
# The whole test suite, on a fresh machine with only a Rust toolchain and Python:
# the independent readers for the recording tests (.venv), libtorch for the trainer
# (.cache/libtorch, from PyPI's torch wheel), then every crate's tests, the trainer's included.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup-test-venv.sh >/dev/null
LIBTORCH="$(scripts/setup-libtorch.sh)"
export LIBTORCH
# The default members (the twin, the grid world): no libtorch involved.
cargo test "$@"
# The trainer (tch): the actor against libtorch, exact resume, a short run that must learn.
cargo test -p train "$@"
