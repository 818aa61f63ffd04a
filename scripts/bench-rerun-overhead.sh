#!/usr/bin/env bash
# What Rerun logging costs: the wall time of `acoustobots run SCENARIO` with and without --rrd
# (whole process: map, planning, run, recording flushed), median of N runs each, interleaved.
#   scripts/bench-rerun-overhead.sh [SCENARIO] [N]     (builds the release binary first)
set -euo pipefail
cd "$(dirname "$0")/.."
scenario="${1:-scenarios/london-liverpool-edinburgh.toml}"
n="${2:-9}"
cargo build --release -q -p sim --bin acoustobots
bin="${CARGO_TARGET_DIR:-target}/release/acoustobots"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
python3 - "$bin" "$scenario" "$n" "$tmp" <<'PY'
import os, statistics, subprocess, sys, time
bin, scenario, n, tmp = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
cases = {"plain": [], "--rrd": ["--rrd", f"{tmp}/run.rrd"]}
times = {k: [] for k in cases}
for _ in range(n):
    for k, extra in cases.items():
        t0 = time.perf_counter()
        subprocess.run([bin, "run", scenario, "-q", "--json", *extra], check=True,
                       stdout=subprocess.DEVNULL)
        times[k].append(time.perf_counter() - t0)
plain, rrd = statistics.median(times["plain"]), statistics.median(times["--rrd"])
size = os.path.getsize(f"{tmp}/run.rrd")
print(f"{scenario}, median of {n}: plain {plain*1e3:.1f} ms, --rrd {rrd*1e3:.1f} ms, "
      f"overhead {(rrd-plain)*1e3:.1f} ms = {100*(rrd-plain)/plain:.0f} % of the plain run; "
      f"recording {size/1024:.0f} KiB")
PY
