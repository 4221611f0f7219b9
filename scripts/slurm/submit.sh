#!/usr/bin/env bash
# Submits a compare sweep to Slurm as a job array of N shards and a merge that waits for them (docs/sweeps.md):
#   scripts/slurm/submit.sh EXPERIMENT.json N OUT_DIR [compare options, e.g. --trials 50]
# Task k of the array runs `magbench compare EXPERIMENT.json --shard k+1/N -o OUT_DIR/shards/k+1`
# (shard.sbatch); the merge job (merge.sbatch, --dependency=afterok on the array) writes OUT_DIR/results.csv,
# results.json and SUMMARY.md with the bytes of the unsharded `compare -o OUT_DIR`. Logs: OUT_DIR/logs/.
# Prints "ARRAY_JOB_ID MERGE_JOB_ID" on stdout. OUT_DIR and the program must be on a file system every node sees.
# sbatch's options come from Slurm's own input variables (SBATCH_PARTITION, SBATCH_ACCOUNT, SBATCH_TIMELIMIT,
# ...); MAGBENCH names the program (default: build/release/magbench of this checkout, else magbench on PATH).
set -euo pipefail

usage() {
  echo "usage: scripts/slurm/submit.sh EXPERIMENT.json N OUT_DIR [compare options]" >&2
  exit 2
}
[ $# -ge 3 ] || usage
experiment=$1 shards=$2 out=$3
shift 3
[[ "$shards" =~ ^[1-9][0-9]*$ ]] || { echo "submit.sh: N '$shards': expected a whole number >= 1" >&2; exit 2; }
[ -f "$experiment" ] || { echo "submit.sh: $experiment: no such file" >&2; exit 2; }
command -v sbatch > /dev/null || { echo "submit.sh: sbatch not found (is this a Slurm login node?)" >&2; exit 2; }

here=$(cd "$(dirname "$0")" && pwd)
magbench=${MAGBENCH:-}
if [ -z "$magbench" ]; then
  magbench=$here/../../build/release/magbench
  [ -x "$magbench" ] || magbench=magbench
fi
magbench=$(command -v "$magbench") || { echo "submit.sh: '${MAGBENCH:-magbench}' is not a program" >&2; exit 2; }

# The jobs run elsewhere, later: every path absolute, the folders made now (Slurm does not make log folders).
mkdir -p "$out/shards" "$out/logs"
MAGBENCH=$(realpath "$magbench")
MAGBENCH_EXPERIMENT=$(realpath "$experiment")
MAGBENCH_OUT=$(realpath "$out")
MAGBENCH_SHARDS=$shards
export MAGBENCH MAGBENCH_EXPERIMENT MAGBENCH_OUT MAGBENCH_SHARDS

array=$(sbatch --parsable --export=ALL --array="0-$((shards - 1))" --output="$MAGBENCH_OUT/logs/shard-%a.out" \
  "$here/shard.sbatch" "$@")
array=${array%%;*}  # --parsable prints JOBID or JOBID;CLUSTER
# afterok on the array's id waits for every task; a failed task makes the dependency unsatisfiable, and
# --kill-on-invalid-dep=yes then cancels the merge instead of leaving it pending for ever.
merge=$(sbatch --parsable --export=ALL --dependency="afterok:$array" --kill-on-invalid-dep=yes \
  --output="$MAGBENCH_OUT/logs/merge.out" "$here/merge.sbatch")
merge=${merge%%;*}
echo "submit.sh: shards: job array $array (tasks 0-$((shards - 1))); merge: job $merge, after them" >&2
echo "$array $merge"
