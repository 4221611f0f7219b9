#include "magbench/compare/check.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <limits>
#include <set>
#include <ctime>
#include <cmath>
#include <filesystem>
#include <functional>
#include <set>
#include <stdexcept>
#include <thread>

#include "magbench/compare/experiment.hpp"
#include "magbench/io/json_io.hpp"
#include "magbench/models/statistics.hpp"
#include "magbench/simulate/simulator.hpp"
#include "magbench/solvers/moment_kernel.hpp"
#include "magbench/solvers/registry.hpp"

namespace magbench {
namespace {

using nlohmann::json;

// Results are deterministic, so the tolerance only absorbs rounding differences between compilers.
constexpr double kDefaultRelativeTolerance = 1e-6;
constexpr double kDefaultSlowdown = 1.5;
// The thread speed-up is gated where the benchmarks measure it (calibrate/<solver>/1000000/threads:2).
constexpr int kDefaultThreadSamples = 1000000;
constexpr int kGateThreads = 2;
// Two chunks of the moment pass (solvers/moment_pass.hpp), the fewest that two threads can share.
constexpr int kSmallestThreadSamples = 10000;

struct Settings {
  std::string experiment_path;
  int trials = 5;
  int time_samples = 10000;
  int time_repetitions = 7;
  double tolerance = kDefaultRelativeTolerance;
  double max_slowdown = kDefaultSlowdown;
  int thread_samples = kDefaultThreadSamples;
};

Settings settings_of(const json& baseline, const std::string& source) {
  if (!baseline.is_object() || !baseline.contains("experiment") || !baseline["experiment"].is_string()) {
    throw InputError(fmt::format(
        "{}: expected a baseline object with \"experiment\" (a path), see README: regression gate", source));
  }
  Settings s;
  s.experiment_path = baseline["experiment"].get<std::string>();
  s.trials = baseline.value("trials", s.trials);
  s.time_samples = baseline.value("time_samples", s.time_samples);
  s.time_repetitions = baseline.value("time_repetitions", s.time_repetitions);
  s.tolerance = baseline.value("tolerance", s.tolerance);
  s.max_slowdown = baseline.value("max_slowdown", s.max_slowdown);
  s.thread_samples = baseline.value("thread_samples", s.thread_samples);
  if (s.trials < 1 || s.time_samples < 100 || s.time_repetitions < 1 || !(s.tolerance >= 0.0) ||
      !(s.max_slowdown > 1.0) || s.thread_samples < kSmallestThreadSamples) {
    throw InputError(
        fmt::format("{}: trials >= 1, time_samples >= 100, time_repetitions >= 1, tolerance >= 0, "
                    "max_slowdown > 1 and thread_samples >= {} are required",
                    source, kSmallestThreadSamples));
  }
  return s;
}

// Where a value of the baseline is wrong, and how.
[[noreturn]] void refuse(const JsonDocument& doc, const std::string& pointer, const std::string& what) {
  if (pointer.empty()) throw InputError(fmt::format("{}: {}", doc.where(pointer), what));  // the whole document
  throw InputError(fmt::format("{}: \"{}\": {}", doc.where(pointer), pointer.substr(1), what));
}

void require_whole(const JsonDocument& doc, const std::string& key, std::uint64_t low, std::uint64_t high) {
  if (!doc.value.contains(key)) return;
  const json& v = doc.value[key];
  if (!is_whole_number(v) || v.get<std::uint64_t>() < low || v.get<std::uint64_t>() > high) {
    refuse(doc, "/" + key, fmt::format("expected a whole number in {} .. {}, found {}", low, high, v.dump()));
  }
}

void require_number(const JsonDocument& doc, const std::string& pointer, const json& v, double low, bool low_open) {
  if (!v.is_number() || !(v.get<double>() > low || (!low_open && v.get<double>() == low))) {
    refuse(doc, pointer, fmt::format("expected a number {} {:g}, found {}", low_open ? ">" : ">=", low, v.dump()));
  }
}

json figures_now(const Settings& s, const std::string& base_dir) {
  const std::filesystem::path path = std::filesystem::path(base_dir) / s.experiment_path;
  const Experiment e = experiment_from_json(read_json_file(path.string()), path.string(), path.parent_path().string());
  return comparison_json(e.name, e.description, run_comparison(e, {s.trials, 0, 1, 1, {}}))["rows"];
}

// CPU time of the calling thread: unlike wall time it does not grow when another process takes the core,
// which on a shared 2-core machine hits a long solver run more often than a short kernel run.
double seconds_of(const std::function<void()>& run) {
  timespec start{}, end{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &start);
  run();
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &end);
  return static_cast<double>(end.tv_sec - start.tv_sec) + 1e-9 * static_cast<double>(end.tv_nsec - start.tv_nsec);
}

// Each solver of the baseline's `then` ({solver: kernel passes}) against `now`: a solver no longer registered, or
// one whose ratio grew beyond max_slowdown times the baseline's, is a slowdown.
void gate_time_ratios(const json& then, const json& now, int samples, double max_slowdown, CheckReport& report) {
  for (const auto& [solver, value] : then.items()) {
    if (!now.contains(solver)) {
      report.slowdowns.push_back(fmt::format("{}: in the baseline but no longer registered", solver));
      continue;
    }
    const double then_ratio = value.get<double>(), now_ratio = now[solver].get<double>();
    if (now_ratio > max_slowdown * then_ratio) {
      report.slowdowns.push_back(fmt::format("{}: {:.3g} kernel passes at N = {}, baseline {:.3g} (limit {:.3g})",
                                             solver, now_ratio, samples, then_ratio, max_slowdown * then_ratio));
    }
  }
}

// Each solver of the baseline's `then` ({solver: speed-up of kGateThreads threads over one}) against `now`: a
// solver no longer timed with threads, or one whose speed-up fell below the baseline's over max_slowdown (the
// threaded solve grew by more than max_slowdown relative to the one-thread solve), is a slowdown.
void gate_thread_speedups(const json& then, const json& now, int samples, double max_slowdown, CheckReport& report) {
  for (const auto& [solver, value] : then.items()) {
    if (!now.contains(solver)) {
      report.slowdowns.push_back(
          fmt::format("{}: in the baseline's thread_speedups but no longer a registered single-pass solver", solver));
      continue;
    }
    const double then_speedup = value.get<double>(), now_speedup = now[solver].get<double>();
    if (now_speedup < then_speedup / max_slowdown) {
      report.slowdowns.push_back(
          fmt::format("{}: {:.3g}x faster on {} threads than on one at N = {}, baseline {:.3g}x (limit {:.3g}x)",
                      solver, now_speedup, kGateThreads, samples, then_speedup, then_speedup / max_slowdown));
    }
  }
}

// The sizes below time_samples at which the fixed cost of a solve (its small algebra, checks and allocations)
// dominates: gated apart, because at N = 10^4 the pass over the data hides it.
constexpr int kSmallTimeSamples[] = {100, 1000};

// The cores the thread gate sees; below kGateThreads it does not measure (two threads on one core only share it).
int machine_cores() { return static_cast<int>(std::thread::hardware_concurrency()); }

// with_threads: the thread speed-ups too (check measures them only when the baseline gates them).
json measure_timings(const Settings& s, bool with_threads) {
  json timings = {{"time_ratios", measure_time_ratios(s.time_samples, s.time_repetitions)}};
  for (const int samples : kSmallTimeSamples) {
    timings["small_time_ratios"][std::to_string(samples)] = measure_time_ratios(samples, s.time_repetitions);
  }
  timings["cores"] = machine_cores();
  if (with_threads && machine_cores() >= kGateThreads) {
    timings["thread_speedups"] = measure_thread_speedups(s.thread_samples, kGateThreads, s.time_repetitions);
  }
  return timings;
}

}  // namespace

// `node` at `at`: an object of solver: a number > 0 (a time ratio or a speed-up), else refused with `expected`.
void require_solver_numbers(const JsonDocument& doc, const std::string& at, const json& node,
                            const std::string& expected) {
  if (!node.is_object()) refuse(doc, at, expected);
  for (const auto& [solver, value] : node.items()) require_number(doc, at + "/" + solver, value, 0.0, true);
}

void validate_baseline(const JsonDocument& doc, bool complete) {
  const json& b = doc.value;
  if (!b.is_object()) refuse(doc, "", "expected a baseline object (README: regression gate)");
  static const std::set<std::string> known = {"experiment",        "trials",           "tolerance",      "max_slowdown",
                                              "time_samples",      "time_repetitions", "figures",        "time_ratios",
                                              "small_time_ratios", "thread_samples",   "thread_speedups"};
  for (const auto& [key, value] : b.items()) {
    if (!known.count(key)) refuse(doc, "/" + key, fmt::format("unknown key; the keys are {}", fmt::join(known, ", ")));
  }
  if (!b.contains("experiment") || !b["experiment"].is_string())
    refuse(doc, "/experiment", "expected the experiment's path, a string");
  require_whole(doc, "trials", 1, std::numeric_limits<int>::max());
  require_whole(doc, "time_samples", 100, 100000000);
  require_whole(doc, "time_repetitions", 1, 100000);
  require_whole(doc, "thread_samples", kSmallestThreadSamples, 100000000);
  if (b.contains("tolerance")) require_number(doc, "/tolerance", b["tolerance"], 0.0, false);
  if (b.contains("max_slowdown")) require_number(doc, "/max_slowdown", b["max_slowdown"], 1.0, true);
  if (b.contains("thread_speedups")) {
    require_solver_numbers(
        doc, "/thread_speedups", b["thread_speedups"],
        fmt::format("expected an object of solver: speed-up on {} threads (`magbench check --update`)", kGateThreads));
  }
  if (!complete && !b.contains("figures") && !b.contains("time_ratios")) return;
  if (!b.contains("figures") || !b["figures"].is_array())
    refuse(doc, "/figures", "expected an array of rows (write it with `magbench check --update`)");
  for (std::size_t i = 0; i < b["figures"].size(); ++i) {
    const json& row = b["figures"][i];
    const std::string at = fmt::format("/figures/{}", i);
    if (!row.is_object() || !row.contains("cell") || !row["cell"].is_object() || !row.contains("solver") ||
        !row["solver"].is_string()) {
      refuse(doc, at, "expected a row object with \"cell\" (an object), \"solver\" (a string) and its figures");
    }
    for (const auto& [key, value] : row.items()) {
      if (key != "cell" && key != "solver" && !value.is_number())
        refuse(doc, at + "/" + key, fmt::format("expected a number, found {}", value.dump()));
    }
  }
  require_solver_numbers(doc, "/time_ratios", b.contains("time_ratios") ? b["time_ratios"] : json(),
                         "expected an object of solver: time ratio (write it with `magbench check --update`)");
  if (!b.contains("small_time_ratios")) return;
  if (!b["small_time_ratios"].is_object()) {
    refuse(doc, "/small_time_ratios", "expected an object of N: {solver: time ratio} (`magbench check --update`)");
  }
  for (const auto& [key, ratios] : b["small_time_ratios"].items()) {
    const std::string samples = key;  // a structured binding cannot be captured before C++20's clang 16
    const std::string at = "/small_time_ratios/" + samples;
    if (std::none_of(std::begin(kSmallTimeSamples), std::end(kSmallTimeSamples),
                     [&](int n) { return std::to_string(n) == samples; })) {
      refuse(doc, at, fmt::format("expected one of the sizes {}", fmt::join(kSmallTimeSamples, ", ")));
    }
    require_solver_numbers(doc, at, ratios, "expected an object of solver: time ratio");
  }
}

Samples<3> timing_samples(int count) {
  const json doc = {{"sensor", {{"scale_factors", {1.08, 0.95, 1.03}}, {"hard_iron", {12.0, -8.0, 20.0}}}},
                    {"noise", {{"sigma", 0.05}}},
                    {"sampling", {{"samples", count}}}};
  return simulate(scenario_from_json(doc, "timing")).raw;
}

json measure_time_ratios(int samples, int repetitions) {
  const Samples<3> y = timing_samples(samples);
  const MomentKernel moments(y);
  // Below N = 10^4 a solve lasts microseconds: each timing repeats it so that it spans about 10^4 samples' work.
  const int calls = std::max(1, 10000 / samples);
  std::vector<double> kernel;
  std::vector<std::vector<double>> solver_times(registered_solvers().size());
  for (int r = 0; r < repetitions; ++r) {
    // Each repetition times the kernel, then every solver, so drifts of the machine's speed hit all alike.
    kernel.push_back(seconds_of([&] {
                       for (int k = 0; k < 10 * calls; ++k) {
                         if (!(moments.run() > 0.0)) throw std::logic_error("empty moments");
                       }
                     }) /
                     (10.0 * calls));
    for (std::size_t s = 0; s < registered_solvers().size(); ++s) {
      if (registered_solvers()[s]->working_units() != nullptr) continue;  // a firmware emulation: no units here
      solver_times[s].push_back(seconds_of([&] {
                                  for (int k = 0; k < calls; ++k) registered_solvers()[s]->solve(y, SolverOptions{});
                                }) /
                                calls);
    }
  }
  json ratios = json::object();
  const double k = median_high(kernel);
  for (std::size_t s = 0; s < registered_solvers().size(); ++s) {
    if (solver_times[s].empty()) continue;
    ratios[registered_solvers()[s]->name()] = median_high(solver_times[s]) / k;
  }
  return ratios;
}

json measure_thread_speedups(int samples, int threads, int repetitions) {
  const Samples<3> y = timing_samples(samples);
  SolverOptions one, many;
  many.threads = threads;
  std::vector<const Solver*> solvers;
  for (const auto& solver : registered_solvers()) {
    // The benchmarks' calibrate/<solver>/1000000/threads:2: the solvers whose time is the pass that threads share.
    if (solver->supports_spatial() && solver->reads_samples_once() && solver->working_units() == nullptr)
      solvers.push_back(solver.get());
  }
  // Wall time (threads are what is measured; the calling thread's CPU time would not see the other's work),
  // the fastest of the repetitions: another process taking a core only adds time, so the fastest is the run
  // least disturbed, on a shared machine as on a quiet one. The two cases alternate so that drifts hit both.
  const auto wall_seconds = [&](const Solver& solver, const SolverOptions& options) {
    const auto start = std::chrono::steady_clock::now();
    if (!solver.solve(y, options).converged()) throw std::logic_error(solver.name() + " failed on timing_samples");
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  };
  std::vector<double> fastest_one(solvers.size(), std::numeric_limits<double>::infinity()), fastest_many = fastest_one;
  for (int r = 0; r < repetitions; ++r) {
    for (std::size_t s = 0; s < solvers.size(); ++s) {
      fastest_one[s] = std::min(fastest_one[s], wall_seconds(*solvers[s], one));
      fastest_many[s] = std::min(fastest_many[s], wall_seconds(*solvers[s], many));
    }
  }
  json speedups = json::object();
  for (std::size_t s = 0; s < solvers.size(); ++s) speedups[solvers[s]->name()] = fastest_one[s] / fastest_many[s];
  return speedups;
}

CheckReport compare_with_baseline(const json& baseline, const std::string& source, const json& now,
                                  const json* timings) {
  const Settings s = settings_of(baseline, source);
  CheckReport report;
  if (!baseline.contains("figures") || !baseline["figures"].is_array() || !baseline.contains("time_ratios")) {
    throw InputError(
        fmt::format("{}: no \"figures\" or \"time_ratios\": write it with `magbench check --update`", source));
  }
  const json& then = baseline["figures"];
  std::size_t figures_checked = 0;
  if (now.size() != then.size()) {
    report.accuracy_changes.push_back(
        fmt::format("the experiment has {} rows, the baseline {}", now.size(), then.size()));
  }
  for (std::size_t i = 0; i < std::min(now.size(), then.size()); ++i) {
    const std::string where = fmt::format("{} {}", now[i]["cell"].dump(), now[i]["solver"].get<std::string>());
    if (now[i]["cell"] != then[i]["cell"] || now[i]["solver"] != then[i]["solver"]) {
      report.accuracy_changes.push_back(fmt::format("row {}: {} where the baseline has {} {}", i + 1, where,
                                                    then[i]["cell"].dump(), then[i]["solver"].dump()));
      continue;
    }
    // Every figure of either row: one the baseline has and the code no longer gives (or gives as null, e.g.
    // a bound that became infinite) is a change too.
    std::set<std::string> keys;
    for (const json* row : {&now[i], &then[i]}) {
      for (const auto& [key, value] : row->items()) {
        if (key != "cell" && key != "solver") keys.insert(key);
      }
    }
    for (const std::string& key : keys) {
      ++figures_checked;
      const json a = then[i].value(key, json()), b = now[i].value(key, json());
      if (a.is_null() && b.is_null()) continue;
      if (!a.is_number() || !b.is_number()) {
        report.accuracy_changes.push_back(fmt::format("{} {}: baseline {}, now {}", where, key, a.dump(), b.dump()));
        continue;
      }
      const double x = a.get<double>(), y = b.get<double>();
      if (!(std::abs(x - y) <= s.tolerance * std::max(std::abs(x), std::abs(y)) + 1e-300)) {
        report.accuracy_changes.push_back(fmt::format("{} {}: baseline {:.9g}, now {:.9g}", where, key, x, y));
      }
    }
  }
  report.notes.push_back(fmt::format("{} figures of {} rows ({} trials per cell) within {:g} relative", figures_checked,
                                     now.size(), s.trials, s.tolerance));

  if (timings == nullptr) return report;
  gate_time_ratios(baseline["time_ratios"], timings->value("time_ratios", json::object()), s.time_samples,
                   s.max_slowdown, report);
  report.notes.push_back(fmt::format("{} time ratios at N = {} within {:g}x of the baseline",
                                     baseline["time_ratios"].size(), s.time_samples, s.max_slowdown));
  if (baseline.contains("small_time_ratios")) {
    const json now_small = timings->value("small_time_ratios", json::object());
    for (const auto& [samples, then] : baseline["small_time_ratios"].items()) {
      gate_time_ratios(then, now_small.value(samples, json::object()), std::stoi(samples), s.max_slowdown, report);
      report.notes.push_back(
          fmt::format("{} time ratios at N = {} within {:g}x of the baseline", then.size(), samples, s.max_slowdown));
    }
  }
  if (baseline.contains("thread_speedups")) {
    if (timings->contains("thread_speedups")) {
      gate_thread_speedups(baseline["thread_speedups"], (*timings)["thread_speedups"], s.thread_samples, s.max_slowdown,
                           report);
      report.notes.push_back(
          fmt::format("{} thread speed-ups ({} threads over one, N = {}) within {:g}x of the baseline",
                      baseline["thread_speedups"].size(), kGateThreads, s.thread_samples, s.max_slowdown));
    } else {
      report.notes.push_back(fmt::format("thread speed-ups not gated: this machine has {} core(s), the gate needs {}",
                                         timings->value("cores", 0), kGateThreads));
    }
  }
  return report;
}

CheckReport check_baseline(const json& baseline, const std::string& source, const std::string& base_dir,
                           bool check_times) {
  const Settings s = settings_of(baseline, source);
  if (!baseline.contains("figures") || !baseline["figures"].is_array() || !baseline.contains("time_ratios")) {
    throw InputError(
        fmt::format("{}: no \"figures\" or \"time_ratios\": write it with `magbench check --update`", source));
  }
  const json now = figures_now(s, base_dir);
  const json timings = check_times ? measure_timings(s, baseline.contains("thread_speedups")) : json();
  return compare_with_baseline(baseline, source, now, check_times ? &timings : nullptr);
}

json make_baseline(const json& previous, const std::string& source, const std::string& base_dir) {
  const Settings s = settings_of(previous, source);
  json out = {{"experiment", s.experiment_path},   {"trials", s.trials},
              {"tolerance", s.tolerance},          {"max_slowdown", s.max_slowdown},
              {"time_samples", s.time_samples},    {"time_repetitions", s.time_repetitions},
              {"thread_samples", s.thread_samples}};
  out["figures"] = figures_now(s, base_dir);
  json timings = measure_timings(s, true);
  // On a machine with too few cores there is nothing to measure: the previous speed-ups are kept, not dropped.
  if (!timings.contains("thread_speedups") && previous.contains("thread_speedups"))
    timings["thread_speedups"] = previous["thread_speedups"];
  timings.erase("cores");
  out.update(timings);
  return out;
}

}  // namespace magbench
