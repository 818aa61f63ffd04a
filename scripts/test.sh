#!/usr/bin/env bash
# The whole test suite, on a fresh machine with only a Rust toolchain and Python:
# the independent readers for the recording tests and the Cyclone DDS robot emulator (.venv),
# libtorch for the trainer (.cache/libtorch, from PyPI's torch wheel), then every crate's tests,
# the trainer's and the real-robot ones (ROS 2 over loopback) included.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup-test-venv.sh >/dev/null
LIBTORCH="$(scripts/setup-libtorch.sh)"
export LIBTORCH
# The default members (the twin, the grid world; no libtorch involved), with the binary built
# with ROS 2 so that tests/real_robots.rs drives it against the Cyclone DDS TurtleBot3 emulator,
# a board listener and a recorded PhaseSpace stream.
cargo test --features sim/ros2 "$@"
# The trainer (tch): the actor against libtorch, exact resume, a short run that must learn.
cargo test -p train "$@"
# The ROS 2 backend's own tests (not a default member: the default build pulls in no DDS).
cargo test -p ros2_backend "$@"
