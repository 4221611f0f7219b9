#!/usr/bin/env bash
# The tests of scripts/sweep_parallel.sh (ctest SweepParallel.*; docs/sweeps.md): a sweep run as shards by GNU
# Parallel and merged holds the unsharded bytes, and a failing shard stops it with the shard's exit status.
# MAGBENCH names the program. GNU Parallel missing is a failure, not a skip: scripts/setup.sh test installs it.
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
: "${MAGBENCH:?set MAGBENCH to the magbench program}"
export MAGBENCH
if ! command -v parallel > /dev/null; then
  echo "test_sweep_parallel.sh: GNU Parallel is not installed (Debian package parallel; scripts/setup.sh test" \
    "installs it), so the sweep recipe cannot be tested" >&2
  exit 1
fi
fail() {
  echo "test_sweep_parallel.sh: $*" >&2
  exit 1
}

scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
experiment=$repo/bench/experiments/regression.json  # 2 cells x every solver x 5 trials
shards=4                                             # uneven: trials 0 and 4 in shard 1, one trial in the others

# Unsharded on two threads, shards on one each: neither the shard count nor the threads may move a byte.
"$MAGBENCH" compare "$experiment" --threads 2 -o "$scratch/whole" 2> /dev/null
# A space in the path: every argument must reach compare as one.
out="$scratch/swept out"
"$repo/scripts/sweep_parallel.sh" "$experiment" "$shards" "$out" --threads 1 2> "$scratch/sweep.err" ||
  fail "the sweep failed: $(cat "$scratch/sweep.err")"

# GNU Parallel ran each shard, once, successfully (its job log: a header line, then one line per job with the
# exit value in column 7).
[ "$(tail -n +2 "$out/shards/parallel.log" | awk -F'\t' '$7 == 0' | wc -l)" -eq "$shards" ] ||
  fail "parallel.log does not show $shards successful shards: $(cat "$out/shards/parallel.log")"
for ((i = 1; i <= shards; ++i)); do
  [ -f "$out/shards/$i/trials.json" ] || fail "shard $i wrote no trials.json"
done
for file in results.csv results.json SUMMARY.md; do
  cmp "$scratch/whole/$file" "$out/$file" || fail "$file differs from the unsharded run's"
done
# time.csv holds timings, which differ from run to run: the same rows.
[ "$(wc -l < "$out/time.csv")" -eq "$(wc -l < "$scratch/whole/time.csv")" ] || fail "time.csv has other rows"

# A failing shard (here every one: no such experiment) stops the sweep with magbench's exit status for bad
# input, and nothing is merged.
status=0
"$repo/scripts/sweep_parallel.sh" "$scratch/missing.json" 3 "$scratch/bad" 2> "$scratch/bad.err" || status=$?
[ "$status" -eq 2 ] || fail "a sweep of a missing experiment exited with $status, not 2"
grep -q "missing.json" "$scratch/bad.err" || fail "no message names the missing experiment: $(cat "$scratch/bad.err")"
[ ! -e "$scratch/bad/results.csv" ] || fail "a failed sweep wrote results.csv"
echo "test_sweep_parallel.sh: $shards shards through GNU Parallel, merged: the unsharded bytes"
