#!/bin/bash
# One shard of a compare sweep, as one task of a Slurm job array (docs/sweeps.md). Submitted by submit.sh,
# which sets the array to 0-(N-1), the environment below, the log files and the dependent merge job.
# Task k runs shard k+1 of N = SLURM_ARRAY_TASK_COUNT: `magbench compare EXPERIMENT --shard k+1/N` into
# $MAGBENCH_OUT/shards/k+1/trials.json. Extra arguments go to compare (e.g. --trials 50).
#SBATCH --job-name=magbench-shard
#SBATCH --array=0-3
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
# Environment: MAGBENCH (the program), MAGBENCH_EXPERIMENT, MAGBENCH_OUT (absolute paths on a file system
# every node sees), MAGBENCH_SHARDS (N; needed when resubmitting only some tasks, e.g. --array=5, where
# SLURM_ARRAY_TASK_COUNT is no longer N).
set -euo pipefail
: "${MAGBENCH:?} ${MAGBENCH_EXPERIMENT:?} ${MAGBENCH_OUT:?} ${SLURM_ARRAY_TASK_ID:?not run as an array task}"
shards=${MAGBENCH_SHARDS:-}
if [ -z "$shards" ]; then
  # Without MAGBENCH_SHARDS the array itself says N: it must be 0..N-1, every task (a step or a subset would
  # leave shards out or number them wrongly).
  shards=$SLURM_ARRAY_TASK_COUNT
  if [ "$SLURM_ARRAY_TASK_MIN" -ne 0 ] || [ "$SLURM_ARRAY_TASK_MAX" -ne $((shards - 1)) ]; then
    echo "shard.sbatch: the array is $SLURM_ARRAY_TASK_MIN-$SLURM_ARRAY_TASK_MAX with $shards tasks," \
      "not 0-$((shards - 1)): set MAGBENCH_SHARDS to the number of shards" >&2
    exit 2
  fi
fi
shard=$((SLURM_ARRAY_TASK_ID + 1))
# Threads as allocated: the output does not depend on the thread count.
exec "$MAGBENCH" compare "$MAGBENCH_EXPERIMENT" --shard "$shard/$shards" --threads "${SLURM_CPUS_PER_TASK:-1}" \
  -o "$MAGBENCH_OUT/shards/$shard" "$@"
