#!/usr/bin/env bash
# Submits a batch as a Slurm array of SHARDS shards, then its merge, which runs once every
# shard has succeeded (afterok). Usage:
#
#   deploy/slurm/submit.sh SHARDS OUT COMMAND…
#   deploy/slurm/submit.sh 16 /scratch/$USER/trap-move stress scenarios/stress/trap-move-rate.toml
#   deploy/slurm/submit.sh 8 /scratch/$USER/trials run scenarios/london-liverpool-edinburgh-maddpg.toml --trials 1000
#
# If a shard fails the merge does not start (Slurm cancels it as never satisfiable); resubmit
# the shards it names, then run deploy/slurm/merge.sbatch (or `acoustobots merge OUT`) alone.
# Extra sbatch options (partition, account, cores) go in SBATCH_ARGS.
set -euo pipefail
if [[ $# -lt 3 ]]; then
    sed -n '2,13p' "$0" >&2
    exit 2
fi
shards="$1" out="$2"
shift 2
here="$(cd "$(dirname "$0")" && pwd)"
# shellcheck disable=SC2086 # SBATCH_ARGS is a list of options
array=$(SHARDS="$shards" sbatch --parsable ${SBATCH_ARGS:-} --export=ALL,SHARDS="$shards" \
    --array="0-$((shards - 1))" "$here/shard.sbatch" "$@" --out "$out")
# shellcheck disable=SC2086
merge=$(sbatch --parsable ${SBATCH_ARGS:-} --export=ALL,OUT="$out" \
    --dependency="afterok:${array%%;*}" --kill-on-invalid-dep=yes "$here/merge.sbatch")
echo "array job ${array%%;*} (${shards} shards into $out), merge job $merge after it"
