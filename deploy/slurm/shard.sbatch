#!/usr/bin/env bash
# One shard of an acoustobots batch as a Slurm array task: the array's task ids are the shard
# indices 0..SHARDS-1, so a failed shard can be resubmitted on its own. Arguments: the batch
# command as you would run it on one machine (stress, run --trials, train) with its --out.
#
#   SHARDS=16 sbatch --array=0-15 deploy/slurm/shard.sbatch \
#       stress scenarios/stress/trap-move-rate.toml --out /scratch/$USER/trap-move
#   # later, only the shards that failed (merge names them):
#   SHARDS=16 sbatch --array=3,7 deploy/slurm/shard.sbatch stress … --out /scratch/$USER/trap-move
#
# deploy/slurm/submit.sh submits the array and the merge after it in one go.
#SBATCH --job-name=acoustobots-shard
#SBATCH --cpus-per-task=8
#SBATCH --time=02:00:00
#SBATCH --output=acoustobots-%A_%a.out
set -euo pipefail
: "${SHARDS:?set SHARDS to the number of shards (the array is 0..SHARDS-1)}"
: "${SLURM_ARRAY_TASK_ID:?submit this as an array job: sbatch --array=0-$((SHARDS - 1)) $0 …}"
# rayon fills the cores Slurm gave the task, no more.
export RAYON_NUM_THREADS="${SLURM_CPUS_PER_TASK:-1}"
exec "${ACOUSTOBOTS:-acoustobots}" "$@" --shards "$SHARDS" --quiet
