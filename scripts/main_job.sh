#!/usr/bin/env bash
# The main job: every committed scenario simulated, calibrated by every registered solver and scored, the
# Monte-Carlo bound ratios of every solver, then the benchmark ratios. Everything that varies from run to run
# (timings: each experiment's time.csv, the benchmarks, their ratios, the speed verdict and the timing plot)
# goes under results/timing/; every other file it writes holds the same bytes on every run.
#   scripts/main_job.sh          the committed, reduced-trial results in results/
#   scripts/main_job.sh --quick  the same deterministic files, without the benchmarks (results/timing/ keeps
#                                the committed benchmark files): what CI runs to check that a run changes
#                                nothing outside results/timing/
#   scripts/main_job.sh --full   ten times the trials of every experiment, everything under results/full/
# Needs a Release build (scripts/setup.sh).
set -euo pipefail
cd "$(dirname "$0")/.."

root=results
trials_factor=1
benchmarks=yes
case "${1:-}" in
  "") ;;
  --quick) benchmarks=no ;;
  --full) root=results/full; trials_factor=10 ;;
  *) echo "usage: scripts/main_job.sh [--quick|--full]" >&2; exit 2 ;;
esac

magbench=build/release/magbench
bench=build/release/bench/magbench_bench
python=/usr/bin/python3   # Debian's interpreter, which has the python3-* packages
raw_dir=build/quickstart  # raw samples are regenerated, not committed
out=$root/quickstart
mkdir -p "$raw_dir" "$out" "$root/timing"

mapfile -t methods < <("$magbench" methods | awk '{print $1}')
# The firmware emulations work in the firmware's units: they are given the scenario's (`methods --verbose`).
mapfile -t firmware_methods < <("$magbench" methods --verbose | awk '/^[^ ]/ {m = $1} /works in .*--units/ {print m}')
for scenario in simulate/scenarios/*.json; do
  name=$(basename "$scenario" .json)
  mkdir -p "$out/$name"
  "$magbench" simulate "$scenario" -o "$raw_dir/$name.csv" --truth "$out/$name/truth.json"
  planar=()
  noise=()
  if "$python" -c 'import json,sys; sys.exit(json.load(open(sys.argv[1]))["scenario"]["sampling"]["pattern"] != "planar")' \
      "$out/$name/truth.json"; then
    planar=(--planar)
  else
    # 3-D scenarios with noise: each error is also reported over its Cramer-Rao bound.
    sigma=$("$python" -c 'import json,sys; print(json.load(open(sys.argv[1]))["scenario"]["noise"]["sigma"])' "$out/$name/truth.json")
    if [ "$sigma" != "0.0" ]; then noise=(--noise "$sigma"); fi
  fi
  units=$("$python" -c 'import json,sys; print(json.load(open(sys.argv[1]))["scenario"]["units"])' "$out/$name/truth.json")
  for method in "${methods[@]}"; do
    unit_args=()
    if printf '%s\n' "${firmware_methods[@]}" | grep -qx -- "$method"; then unit_args=(--units "$units"); fi
    if "$magbench" calibrate --method "$method" "${planar[@]}" "${unit_args[@]}" "$raw_dir/$name.csv" -o "$out/$name/$method.json" \
        2> "$raw_dir/$name.$method.err"; then
      "$magbench" evaluate "$out/$name/$method.json" "$out/$name/truth.json" "${noise[@]}" -o "$out/$name/$method.eval.json"
    else
      # A refusal or failure is a result too: keep its message, drop stale outputs.
      rm -f "$out/$name/$method.json" "$out/$name/$method.eval.json"
      cp "$raw_dir/$name.$method.err" "$out/$name/$method.error.txt"
    fi
  done
done
"$python" scripts/summarise_quickstart.py "$out" > "$out/SUMMARY.md.tmp"
mv "$out/SUMMARY.md.tmp" "$out/SUMMARY.md"

# The experiments (bench/experiments/*.json): Monte Carlo of every solver, each error over its Cramer-Rao
# bound; results/<experiment>/ holds the same bytes on every run and thread count. Its time.csv (which
# compare writes beside them) varies: it moves to results/timing/<experiment>_time.csv.
for experiment in bench/experiments/*.json; do
  name=$(basename "$experiment" .json)
  trials=$("$python" -c 'import json,sys; print(json.load(open(sys.argv[1])).get("trials", 20) * int(sys.argv[2]))' \
    "$experiment" "$trials_factor")
  "$magbench" compare "$experiment" --trials "$trials" -o "$root/$name"
  mv "$root/$name/time.csv" "$root/timing/${name}_time.csv"
done

if [ "$benchmarks" = yes ]; then
  # Three runs of every benchmark: the tables report each ratio's worst run (scripts/bench_ratios.py), so that a
  # target is met only when every run meets it. bench_time.json is the first run, bench_time_2/_3.json the others.
  runs=()
  for run in 1 2 3; do
    file="$root/timing/bench_time$([ "$run" = 1 ] || echo "_$run").json"
    "$bench" --benchmark_min_time=0.05 --benchmark_repetitions=5 --benchmark_report_aggregates_only=true --benchmark_format=json --benchmark_out_format=json \
      --benchmark_out="$file.tmp" > /dev/null
    mv "$file.tmp" "$file"
    runs+=("$file")
  done
  "$python" scripts/bench_ratios.py "${runs[@]}" > "$root/timing/ratios_time.md.tmp"
  mv "$root/timing/ratios_time.md.tmp" "$root/timing/ratios_time.md"
fi
"$python" scripts/report.py "$root" "$raw_dir"
echo "main job done: $root/REPORT.md (with $root/<experiment>/, $out/, $root/timing/)"
