#!/usr/bin/env bash
# A compare sweep as N shards run by GNU Parallel, then merged (docs/sweeps.md):
#   scripts/sweep_parallel.sh EXPERIMENT.json N OUT_DIR [compare options, e.g. --trials 50 --threads 1]
# runs `magbench compare EXPERIMENT.json --shard i/N -o OUT_DIR/shards/i` for i = 1..N, as many at a time as
# GNU Parallel chooses (one per core by default), then `magbench merge OUT_DIR/shards/1 ... -o OUT_DIR`:
# OUT_DIR/results.csv, results.json and SUMMARY.md hold the bytes of the unsharded `compare -o OUT_DIR`.
# GNU Parallel's own options come from its PARALLEL variable, e.g. PARALLEL='-j 4' or, to spread the shards over
# machines that share this file system, PARALLEL='-S 8/host1,8/host2 --workdir .'; PARALLEL=--resume-failed
# reruns only the shards that failed or never ran in the last run (OUT_DIR/shards/parallel.log).
# MAGBENCH names the program (default: build/release/magbench of this checkout, else magbench on PATH).
# Exit status: 0, a failed shard's or merge's own (magbench's exit codes), or 2 for bad arguments here.
set -euo pipefail

usage() {
  echo "usage: scripts/sweep_parallel.sh EXPERIMENT.json N OUT_DIR [compare options]" >&2
  exit 2
}
[ $# -ge 3 ] || usage
experiment=$1 shards=$2 out=$3
shift 3
[[ "$shards" =~ ^[1-9][0-9]*$ ]] || { echo "sweep_parallel.sh: N '$shards': expected a whole number >= 1" >&2; exit 2; }
command -v parallel > /dev/null ||
  { echo "sweep_parallel.sh: GNU Parallel is not installed (Debian: apt-get install parallel)" >&2; exit 2; }

repo=$(cd "$(dirname "$0")/.." && pwd)
magbench=${MAGBENCH:-}
if [ -z "$magbench" ]; then
  magbench=$repo/build/release/magbench
  [ -x "$magbench" ] || magbench=magbench
fi
command -v "$magbench" > /dev/null || { echo "sweep_parallel.sh: '$magbench' is not a program" >&2; exit 2; }

mkdir -p "$out/shards"
# -q: every argument stays one argument (paths with spaces); {} is the shard's number.
# --halt now,fail=1: one failed shard stops the sweep with that shard's exit status; the trials.json of a shard
# that did not finish is never written (magbench writes its outputs as one set).
parallel -q --halt now,fail=1 --joblog "$out/shards/parallel.log" \
  "$magbench" compare "$experiment" --shard "{}/$shards" -o "$out/shards/{}" "$@" ::: $(seq 1 "$shards")
shard_dirs=()
for i in $(seq 1 "$shards"); do shard_dirs+=("$out/shards/$i"); done
"$magbench" merge "${shard_dirs[@]}" -o "$out"
