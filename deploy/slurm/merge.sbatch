#!/usr/bin/env bash
# Joins the shards in OUT (the --out the array was given) into what one machine would have
# written there; run after the array (deploy/slurm/submit.sh makes it wait for it). Extra
# arguments go to `acoustobots merge` (--rrd FILE for a sweep's worst cell, say).
#SBATCH --job-name=acoustobots-merge
#SBATCH --cpus-per-task=2
#SBATCH --time=00:30:00
#SBATCH --output=acoustobots-merge-%j.out
set -euo pipefail
: "${OUT:?set OUT to the folder that holds the shard-I-of-N folders}"
exec "${ACOUSTOBOTS:-acoustobots}" merge "$OUT" "$@"
