#!/usr/bin/env python3
"""Draws the floor map (occupancy grid, φ, coastline, cities) to a PNG for a visual check.

    MAPPER_PREVIEW=/tmp/map.json cargo test -p sim --lib mapper::tests::write_preview -- --ignored
    PYTHONPATH=.cache/py python3 assets/tools/preview.py /tmp/map.json /tmp/map.png

Needs Pillow (pip install --target .cache/py pillow). North is up, x east.
"""
import json
import sys

from PIL import Image, ImageDraw

src, out = sys.argv[1], sys.argv[2]
m = json.load(open(src))
cols, rows, cell = m["cols"], m["rows"], m["cell"]
px = 30  # pixels per cell
W, H = cols * px, rows * px
img = Image.new("RGB", (W, H), (40, 70, 130))
d = ImageDraw.Draw(img)


def to_px(p):
    return (p[0] / cell * px, H - p[1] / cell * px)


for r in range(rows):
    for c in range(cols):
        if m["free"][r][c]:
            v = m["phi"][r * cols + c]
            g = int(150 + 100 * v)
            col = (int(90 + 160 * v), g, 90)
            y0 = H - (r + 1) * px
            d.rectangle([c * px, y0, (c + 1) * px - 1, y0 + px - 1], fill=col)
for c in range(cols + 1):
    d.line([(c * px, 0), (c * px, H)], fill=(60, 90, 150))
for r in range(rows + 1):
    d.line([(0, r * px), (W, r * px)], fill=(60, 90, 150))
for ring in m["coast"]:
    d.line([to_px(p) for p in ring], fill=(0, 0, 0), width=2)
for city in m["cities"]:
    x, y = to_px(city["pos"])
    if city["moved_from"]:
        fx, fy = to_px(city["moved_from"])
        d.line([(fx, fy), (x, y)], fill=(255, 0, 0), width=2)
        d.ellipse([fx - 3, fy - 3, fx + 3, fy + 3], outline=(255, 0, 0))
    d.ellipse([x - 5, y - 5, x + 5, y + 5], fill=(200, 0, 0))
    d.text((x + 7, y - 6), city["name"], fill=(0, 0, 0))
d.text((5, 5), "N ^   %.0f km per floor metre" % m["km_per_m"], fill=(255, 255, 255))
img.save(out)
