"""Reads an acoustobots Rerun recording back with the official reader (PyPI rerun-sdk, the
version the `rerun` crate is pinned to) and checks it against the run's own files.

    python tests/rerun_record.py RUN.rrd OUT_DIR

OUT_DIR holds telemetry.csv, events.csv and summary.json of the same run (`--out`). Run by
tests/rerun_record.rs; exits non-zero with a message on the first failed check.
"""

import csv
import json
import math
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


BODY_TOP = 0.19  # m: the robot's Cylinders3D body in the recording reaches this high


def near(a, b, tol):
    return abs(a - b) <= tol * max(1.0, abs(b))


def check_levitation(rid, mine, by_t, poses, rows):
    """The coupled twin's entities of robot `rid` against its telemetry rows."""
    base = f"/world/floor/robots/{rid}"
    f32 = 1e-6  # positions, as Points3D stores them (float32)
    for p in [f"{base}/bead", f"{base}/focus", f"{base}/board", f"/boards/{rid}/phases",
              f"/boards/{rid}/amplitude", f"/series/height/{rid}/cmd",
              f"/series/height/{rid}/target", f"/series/height/{rid}/actual",
              f"/series/trap_margin/{rid}", f"/series/pressure/{rid}", f"/series/level/{rid}"]:
        check(p in CHUNKS, f"entity {p} missing; have {sorted(CHUNKS)}")

    def at_rows(path, comp):
        """(telemetry row, value) for each logged row of `path` at a telemetry time."""
        got = rows(path, comp)
        check(len(got) > 10, f"{path}: only {len(got)} rows")
        pairs = [(by_t.get(round(t, 6)), v) for t, v in got]
        matched = [(r, v) for r, v in pairs if r is not None]
        check(len(matched) >= len(got) - 1,
              f"{path}: only {len(matched)}/{len(got)} rows at telemetry times")
        return matched

    # Heights, margin, pressure and level equal the telemetry (f64 scalars: 1e-9).
    for path, col in [(f"/series/height/{rid}/cmd", "cmd_h"),
                      (f"/series/height/{rid}/target", "target_h"),
                      (f"/series/height/{rid}/actual", "bead_h"),
                      (f"/series/trap_margin/{rid}", "margin"),
                      (f"/series/pressure/{rid}", "pressure"),
                      (f"/series/level/{rid}", "level")]:
        for r, (v,) in at_rows(path, "Scalars:scalars"):
            check(r[col] != "", f"{path} at {r['t']} s: logged {v}, the telemetry's {col} is empty")
            check(abs(v - float(r[col])) < 1e-9,
                  f"{path} at {r['t']} s is {v}, telemetry {col} {r[col]}")
    heights = at_rows(f"/series/height/{rid}/actual", "Scalars:scalars")

    # The bead in its robot's frame, at the times of the poses: put back on the telemetry pose it
    # is the telemetry's world position, above the robot's body.
    pose_t = {round(t, 6) for t, _ in poses}
    beads = at_rows(f"{base}/bead", "Points3D:positions")
    for r, v in beads:
        check(round(float(r["t"]), 6) in pose_t, f"{base}/bead at {r['t']} s has no pose then")
        bx, by, bz = v[0]
        x, y, th = float(r["x"]), float(r["y"]), float(r["theta"])
        wx = x + math.cos(th) * bx - math.sin(th) * by
        wy = y + math.sin(th) * bx + math.cos(th) * by
        check(near(wx, float(r["bead_x"]), f32) and near(wy, float(r["bead_y"]), f32)
              and near(bz, float(r["bead_z"]), f32),
              f"{base}/bead at {r['t']} s is ({wx}, {wy}, {bz}) in the world, telemetry "
              f"({r['bead_x']}, {r['bead_y']}, {r['bead_z']})")
        check(bz > BODY_TOP, f"{base}/bead at {r['t']} s is {bz} m up, not above the body")
    # The focus: board centre (0, 0 for a centred board), focus_z above the board surface.
    for r, v in at_rows(f"{base}/focus", "Points3D:positions"):
        fx, fy, fz = v[0]
        want = float(r["bead_z"]) - float(r["bead_h"]) + float(r["focus_z"])
        check(abs(fx) < 1e-6 and abs(fy) < 1e-6 and near(fz, want, f32),
              f"{base}/focus at {r['t']} s is ({fx}, {fy}, {fz}), expected (0, 0, {want})")

    # The board's phases and amplitudes: 8 × 8 images on sim_time, about 30 Hz.
    images = {}
    for what, bpp in [("phases", 3), ("amplitude", 1)]:
        path = f"/boards/{rid}/{what}"
        fmts = rows(path, "Image:format")
        bufs = rows(path, "Image:buffer")
        check(len(fmts) > 10 and len(bufs) == len(fmts), f"{path}: {len(fmts)} images")
        for (t, (fmt,)), (_, (buf,)) in zip(fmts, bufs):
            check((fmt["width"], fmt["height"]) == (8, 8), f"{path} at {t} s is {fmt}, expected 8 × 8")
            check(len(buf) == 64 * bpp, f"{path} at {t} s: {len(buf)} bytes, expected {64 * bpp}")
        rate = (len(fmts) - 1) / (fmts[-1][0] - fmts[0][0])
        check(24.0 <= rate <= 36.0, f"{path}: {rate:.1f} Hz, expected ~30 Hz")
        images[what] = len(fmts)
    amps = rows(f"/boards/{rid}/amplitude", "Image:buffer")
    check(any(max(b) > 0 for _, (b,) in amps), "the amplitude images are all zero")
    return {"beads": len(beads), "heights": len(heights), "images": images,
            "bead_h_range": [min(v[0] for _, v in heights), max(v[0] for _, v in heights)]}


CHUNKS = {}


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
    CHUNKS.update(chunks)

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
        if mine[0].get("bead_x"):
            report[rid]["levitation"] = check_levitation(rid, mine, by_t, poses, rows)

    # Events: one text entry per event of events.csv, waypoints among them; safety WARN, drop ERROR.
    logged = [v[0] for _, v in rows("/events", "TextLog:text")]
    check(len(logged) == len(events), f"{len(logged)} text log entries, {len(events)} events")
    levels = [v[0] for _, v in rows("/events", "TextLog:level")]
    check(len(levels) == len(logged), f"{len(levels)} levels for {len(logged)} text log entries")
    for text, level in zip(logged, levels):
        for kind, want in [("safety", "WARN"), ("drop", "ERROR")]:
            if f": {kind}: " in text:
                check(level == want, f"`{text}` logged at {level}, expected {want}")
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
