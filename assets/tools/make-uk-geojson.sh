#!/usr/bin/env bash
# Regenerates assets/uk.geojson from Natural Earth (via the npm package world-atlas).
# Installs the pinned npm packages into the git-ignored .cache/assets-tools first.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
cache="$root/.cache/assets-tools"
mkdir -p "$cache"
if [ ! -f "$cache/node_modules/world-atlas/package.json" ] ||
  [ ! -f "$cache/node_modules/topojson-client/package.json" ]; then
  (cd "$cache" && [ -f package.json ] || echo '{"private":true}' >"$cache/package.json")
  (cd "$cache" && npm install --no-audit --no-fund --no-save world-atlas@2.0.2 topojson-client@3.1.0)
fi
node "$here/make-uk-geojson.mjs" "$cache/node_modules" "$root/assets/uk.geojson" "${1:-50m}" "${2:-0}"
