#!/bin/bash
# The merge of a sharded compare sweep (docs/sweeps.md), submitted by submit.sh to start after every shard task
# succeeded (--dependency=afterok:<array job>): `magbench merge $MAGBENCH_OUT/shards/1 .. N -o $MAGBENCH_OUT`.
#SBATCH --job-name=magbench-merge
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
set -euo pipefail
: "${MAGBENCH:?} ${MAGBENCH_OUT:?} ${MAGBENCH_SHARDS:?}"
shard_dirs=()
for ((i = 1; i <= MAGBENCH_SHARDS; ++i)); do shard_dirs+=("$MAGBENCH_OUT/shards/$i"); done
exec "$MAGBENCH" merge "${shard_dirs[@]}" -o "$MAGBENCH_OUT"
