#!/usr/bin/env node
// Regenerates assets/uk.geojson: the United Kingdom (Great Britain, Northern Ireland and their
// islands) from Natural Earth's Admin 0 countries, as redistributed in TopoJSON by the npm package
// world-atlas. Run through assets/tools/make-uk-geojson.sh, which installs the pinned packages
// into the git-ignored .cache/ folder first.
//
// Usage: node make-uk-geojson.mjs <node_modules dir> <output file> [scale] [min island km²]

import { readFileSync, writeFileSync } from "node:fs";
import { join } from "node:path";
import { createRequire } from "node:module";

const [modules, out, scale = "50m", minKm2Arg = "0"] = process.argv.slice(2);
if (!modules || !out) {
  console.error("usage: make-uk-geojson.mjs <node_modules dir> <output file> [scale] [min island km²]");
  process.exit(2);
}
const minKm2 = Number(minKm2Arg);
const require = createRequire(join(modules, "noop.js"));
const topojson = require("topojson-client");
const atlasPkg = require("world-atlas/package.json");
const topology = JSON.parse(
  readFileSync(join(modules, "world-atlas", `countries-${scale}.json`), "utf8"),
);

// ISO 3166-1 numeric 826 is the United Kingdom of Great Britain and Northern Ireland.
const countries = topojson.feature(topology, topology.objects.countries);
const uk = countries.features.find((f) => f.id === "826");
if (!uk) throw new Error("no feature with id 826 (United Kingdom) in world-atlas");

// Ring area on the sphere, small-ring approximation (equirectangular about the ring's mean
// latitude); good to a few per cent at these sizes, which is all the islet filter needs.
const R = 6371.0088;
function ringAreaKm2(ring) {
  const lat0 = (ring.reduce((s, p) => s + p[1], 0) / ring.length) * (Math.PI / 180);
  let a = 0;
  for (let i = 0; i + 1 < ring.length; i++) {
    const [x1, y1] = ring[i];
    const [x2, y2] = ring[i + 1];
    a += x1 * y2 - x2 * y1;
  }
  const k = (Math.PI / 180) ** 2 * R * R * Math.cos(lat0);
  return Math.abs(a / 2) * k;
}

const round = (v) => Math.round(v * 1e4) / 1e4; // 1e-4° ≈ 11 m, far below a 30 km cell
const polys = uk.geometry.type === "Polygon" ? [uk.geometry.coordinates] : uk.geometry.coordinates;
const kept = [];
const dropped = [];
for (const poly of polys) {
  const area = ringAreaKm2(poly[0]);
  if (area < minKm2) {
    dropped.push(area);
    continue;
  }
  kept.push({ area, rings: poly.map((ring) => ring.map(([x, y]) => [round(x), round(y)])) });
}
kept.sort((a, b) => b.area - a.area);

const feature = {
  type: "Feature",
  id: "826",
  properties: {
    name: "United Kingdom",
    source: `Natural Earth 4.1.0 (per world-atlas's README) ${scale} Admin 0 countries via world-atlas ${atlasPkg.version}`,
    licence: "public domain (Natural Earth)",
    min_island_km2: minKm2,
    polygons_kept: kept.length,
    polygons_dropped: dropped.length,
  },
  geometry: { type: "MultiPolygon", coordinates: kept.map((p) => p.rings) },
};
const fc = { type: "FeatureCollection", features: [feature] };
writeFileSync(out, JSON.stringify(fc) + "\n");
console.error(
  `wrote ${out}: ${kept.length} polygons kept (largest ${kept
    .slice(0, 3)
    .map((p) => p.area.toFixed(0))
    .join(", ")} km²), ${dropped.length} under ${minKm2} km² dropped (${dropped
    .reduce((s, a) => s + a, 0)
    .toFixed(0)} km² in all)`,
);
