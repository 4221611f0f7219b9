// The regression gate: a baseline (results/baseline.json) records the figures of a small, fixed experiment,
// each solver's time over the reference moment kernel and each single-pass solver's speed-up on two threads;
// check reruns them and lists every figure that moved beyond the tolerance, every time ratio that grew by more
// than the allowed factor and every speed-up that fell by more than it.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "magbench/io/json_io.hpp"

namespace magbench {

struct CheckReport {
  std::vector<std::string> accuracy_changes;  // "cell, solver, figure: baseline X, now Y"
  std::vector<std::string> slowdowns;         // "solver: X kernel passes, baseline Y (limit Z)"
  std::vector<std::string> notes;             // what was checked
  bool passed() const { return accuracy_changes.empty() && slowdowns.empty(); }
};

// Refuses a baseline file whose keys or value types are wrong (file:line:column of the value), before any
// work: "trials" a whole number >= 1, "time_ratios" an object of positive numbers, and so on. Without
// `complete`, the figures and time ratios may be absent (check --update writes them).
void validate_baseline(const JsonDocument& baseline, bool complete);

// The recording every timing is made on, here and in the benchmarks (bench/bench_main.cpp), so that their
// ratios are of the same work: a scaled sensor with hard iron and noise (sigma 0.05 of a unit field),
// uniform directions, the default seed.
Samples<3> timing_samples(int count);

// Each solver's median calibration time over the median moment-kernel time (solvers/moment_kernel.hpp), on
// timing_samples(samples), the cases interleaved and repeated so that a loaded machine slows both alike.
nlohmann::json measure_time_ratios(int samples, int repetitions);

// Each single-pass solver's (the benchmarks' calibrate/<solver>/1000000/threads:2) wall time on one thread over its
// wall time on `threads` threads (SolverOptions::threads), on timing_samples(samples): the fastest of
// `repetitions` interleaved runs of each, since another process taking a core only ever adds time.
nlohmann::json measure_thread_speedups(int samples, int threads, int repetitions);

// Compares a rerun with the baseline document; `base_dir` resolves its experiment's path. Time ratios are
// only meaningful for the build the baseline was made with (Release), hence `check_times`.
CheckReport check_baseline(const nlohmann::json& baseline, const std::string& source, const std::string& base_dir,
                           bool check_times = true);

// The reading half of check_baseline, without a rerun: the baseline's settings, its figures against `now`
// (the "rows" of a comparison) and, when `timings` is given ({"time_ratios": {solver: passes},
// "small_time_ratios": {"100": {...}, "1000": {...}}, "cores": C, "thread_speedups": {solver: speed-up}}, as
// measured; without "thread_speedups", a machine of C < 2 cores, the baseline's speed-ups are not gated and a
// note says so), its time ratios against those. Throws InputError for a document that is not a baseline.
CheckReport compare_with_baseline(const nlohmann::json& baseline, const std::string& source, const nlohmann::json& now,
                                  const nlohmann::json* timings);

// A new baseline from the current code: the experiment's figures and the time ratios (at time_samples, and at
// N = 100 and 1000 as small_time_ratios), and the thread speed-ups at thread_samples (on a machine of fewer than
// 2 cores, those of `previous`, if any).
nlohmann::json make_baseline(const nlohmann::json& previous, const std::string& source, const std::string& base_dir);

}  // namespace magbench
