"""Reads an acoustobots Rerun recording back with the official reader (PyPI rerun-sdk, the
version the `rerun` crate is pinned to) and checks it against the run's own files.

    python tests/rerun_record.py RUN.rrd OUT_DIR

OUT_DIR holds telemetry.csv, events.csv and summary.json of the same run (`--out`). Run by
tests/rerun_record.rs; exits non-zero with a message on the first failed check.
"""

import csv
import json
import sys
from pathlib import Path

import pyarrow as pa
import rerun
import rerun.experimental as rrx

EXPECTED_VERSION = "0.36.3"


def fail(msg):
    print(f"rerun_record.py: FAILED: {msg}", file=sys.stderr)
    sys.exit(1)


def check(cond, msg):
    if not cond:
        fail(msg)


def column(rb, name):
    col = rb.column(name)
    if pa.types.is_duration(col.type):
        col = col.cast(pa.int64())
    return col.to_pylist()


def main(rrd, out):
    check(rerun.__version__ == EXPECTED_VERSION,
          f"reader is rerun-sdk {rerun.__version__}, expected {EXPECTED_VERSION}")
    telemetry = list(csv.DictReader(open(out / "telemetry.csv")))
    events = list(csv.DictReader(open(out / "events.csv")))
    summary = json.load(open(out / "summary.json"))
    reader = rrx.RrdReader(str(rrd))
    recs = reader.recordings()
    check(len(recs) == 1 and recs[0].application_id == "acoustobots",
          f"one recording of application acoustobots expected, got {recs}")
    check(len(reader.blueprints()) >= 1, "the recording carries no blueprint")

    # Entity path -> list of (is_static, record batch).
    chunks = {}
    for c in reader.stream().to_chunks():
        if c.is_empty:
            continue
        chunks.setdefault(c.entity_path, []).append((c.is_static, c.to_record_batch(),
                                                     list(c.timeline_names)))

    ids = [r["id"] for r in summary["robots"]]
    expected = ["/world/floor", "/world/floor/phi", "/world/floor/coast", "/world/floor/cities",
                "/events"]
    for rid in ids:
        expected += [f"/world/floor/robots/{rid}", f"/world/floor/robots/{rid}/footprint",
                     f"/world/floor/robots/{rid}/heading", f"/world/floor/plans/{rid}",
                     f"/world/floor/trails/{rid}", f"/series/speed/{rid}",
                     f"/series/turn_rate/{rid}", f"/series/phi/{rid}"]
    for p in expected:
        check(p in chunks, f"entity {p} missing; have {sorted(chunks)}")

    # Every temporal chunk is on the sim_time time line.
    for p, cs in chunks.items():
        for static, _, timelines in cs:
            check(static or "sim_time" in timelines,
                  f"{p}: temporal data without the sim_time time line ({timelines})")

    def rows(path, comp):
        """(sim_time s, value) of every temporal row of `path` that holds component `comp`."""
        out_rows = []
        for static, rb, _ in chunks[path]:
            if static or comp not in rb.schema.names:
                continue
            for t, v in zip(column(rb, "sim_time"), column(rb, comp)):
                if v is not None:
                    out_rows.append((t * 1e-9, v))
        return sorted(out_rows, key=lambda r: r[0])

    def static_value(path, comp):
        for static, rb, _ in chunks[path]:
            if static and comp in rb.schema.names:
                return column(rb, comp)[-1]
        fail(f"{path}: no static {comp}")

    # The map: one pixel per cell, 30 × 40, and the cities with labels.
    fmt = static_value("/world/floor/phi", "Image:format")[0]
    check((fmt["width"], fmt["height"]) == (30, 40), f"φ image is {fmt}, expected 30 × 40")
    labels = static_value("/world/floor/cities", "Points2D:labels")
    for city in ["London", "Liverpool", "Edinburgh"]:
        check(city in labels, f"city {city} not among the labels {labels}")

    sim_time = summary["sim_time"]
    report = {"entities": len(chunks), "sim_time": sim_time}
    for rid in ids:
        mine = [r for r in telemetry if r["robot"] == rid]
        last = mine[-1]
        poses = rows(f"/world/floor/robots/{rid}", "Transform3D:translation")
        check(len(poses) > 10, f"{rid}: only {len(poses)} poses")
        t_end, xyz = poses[-1]
        x, y = xyz[0][0], xyz[0][1]
        dx, dy = x - float(last["x"]), y - float(last["y"])
        check(abs(t_end - float(last["t"])) < 1e-6,
              f"{rid}: last pose at {t_end} s, the telemetry ends at {last['t']} s")
        check((dx * dx + dy * dy) ** 0.5 < 1e-3,
              f"{rid}: final position ({x}, {y}) is not the telemetry's ({last['x']}, {last['y']})")
        check(abs(t_end - sim_time) < 0.011, f"{rid}: last pose {t_end} s, run {sim_time} s")
        # Decimated to about 30 Hz.
        rate = (len(poses) - 1) / t_end
        check(24.0 <= rate <= 36.0, f"{rid}: poses at {rate:.1f} Hz, expected ~30 Hz")
        # Time series equal the telemetry at the same instants.
        by_t = {round(float(r["t"]), 6): r for r in mine}
        speed = rows(f"/series/speed/{rid}", "Scalars:scalars")
        phi = rows(f"/series/phi/{rid}", "Scalars:scalars")
        check(len(speed) > 10 and len(phi) == len(speed), f"{rid}: {len(speed)} speed samples")
        matched = 0
        for (t, (cmd_v, v)), (_, (p,)) in zip(speed, phi):
            r = by_t.get(round(t, 6))
            if r is None:
                continue
            matched += 1
            check(abs(cmd_v - float(r["cmd_v"])) < 1e-9 and abs(v - float(r["v"])) < 1e-9,
                  f"{rid}: speed at {t} s is ({cmd_v}, {v}), telemetry ({r['cmd_v']}, {r['v']})")
            check(abs(p - float(r["phi"])) < 1e-9, f"{rid}: φ at {t} s is {p}, telemetry {r['phi']}")
        check(matched >= len(speed) - 1, f"{rid}: only {matched}/{len(speed)} samples at telemetry times")
        trail = rows(f"/world/floor/trails/{rid}", "LineStrips2D:strips")
        tx, ty = trail[-1][1][0][-1]
        check(abs(tx - x) < 1e-3 and abs(ty - y) < 1e-3, f"{rid}: trail ends at ({tx}, {ty})")
        report[rid] = {"final": [x, y], "poses": len(poses), "pose_hz": round(rate, 1),
                       "series": len(speed), "trail_points": len(trail[-1][1][0])}

    # Events: one text entry per event of events.csv, waypoints among them.
    logged = [v[0] for _, v in rows("/events", "TextLog:text")]
    check(len(logged) == len(events), f"{len(logged)} text log entries, {len(events)} events")
    for rob in summary["robots"]:
        for w in rob["waypoints"]:
            if w["reached"]:
                want = f"{rob['id']}: waypoint: reached {w['name']}"
                check(want in logged, f"no log entry `{want}` in {logged}")
    report["events"] = len(logged)
    print(json.dumps(report))


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(Path(sys.argv[1]), Path(sys.argv[2]))
