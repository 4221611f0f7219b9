// Timing of every registered solver against the reference kernel, in the same run.
//
//   BM_Moments/<N>          the reference kernel (bench/reference_moments.cpp, as ../shared/bench/ gives it): the
//                           same 35 moments in a plain SoA loop; BM_Read/<N> a read-only pass over the same samples
//   kernel/moments/<N>      one pass accumulating the 35 moments of degree <= 4 (solvers/moment_kernel.hpp)
//   calibrate/<solver>/<N>  the solver's whole calibration of N samples (input checks included), N = 10^2 .. 10^7;
//                           solvers that pass over the samples every iteration (ceres, ml) up to N = 10^5; one
//                           thread
//   calibrate/<solver>/1000000/threads:2
//                           the single-pass solvers with the moment pass on 2 threads (SolverOptions::threads)
//   calibrate/<solver>/<N>/uncertainty:off
//                           a refinement without its default uncertainty, at N = 10^4 and 10^5
//   track/<solver>/<N>     `magbench track`'s streaming moments (solvers/streaming.hpp, half-life 250): N
//                           per-sample updates then one solve; counters update_ns (per sample) and solve_us
//                           (per solve) beside the total, at N = 10^3 and 10^5
//   io/read/<rows>          reading a CSV recording of that many rows (t,x,y,z at full precision) from a file,
//                           in bytes per second (the target is 100 MB/s or more)
//
// Each size's cases run next to each other (reference, kernel, solvers). Ratios to a kernel measured in the same
// run are what is compared across machines; absolute times are not.
#include <benchmark/benchmark.h>

#include <fmt/format.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <map>
#include <string>

#include "magbench/io/atomic_file.hpp"
#include "magbench/io/csv.hpp"

#include "magbench/compare/check.hpp"
#include "magbench/solvers/moment_kernel.hpp"
#include "magbench/solvers/registry.hpp"
#include "magbench/solvers/streaming.hpp"
#include "reference_cases.hpp"

namespace magbench {
namespace {

const std::vector<int> kSizes = {100, 1000, 10000, 100000, 1000000, 10000000};
// The single-pass solvers are also timed with the moment pass on kThreads threads at this size.
constexpr int kThreadedSize = 1000000;
constexpr int kThreads = 2;

// The regression gate's timing recording (compare/check.hpp) at N samples, simulated once per N.
const Samples<3>& samples_of_size(int n) {
  static std::map<int, Samples<3>> cache;
  auto it = cache.find(n);
  if (it == cache.end()) it = cache.emplace(n, timing_samples(n)).first;
  return it->second;
}

// N updates of the streaming moments with forgetting, then one solve, timed apart.
void register_track(int n) {
  for (const char* name : {"als", "ellipsoid", "merayo", "iterative"}) {
    const Solver* s = &find_solver(name);
    benchmark::RegisterBenchmark(fmt::format("track/{}/{}", name, n).c_str(), [s, n](benchmark::State& state) {
      const Samples<3>& y = samples_of_size(n);
      const SolverOptions options;
      double update_s = 0.0, solve_s = 0.0;
      for (auto _ : state) {
        StreamingCalibrator<3> calibrator(*s, options, 250.0);
        const auto start = std::chrono::steady_clock::now();
        for (Eigen::Index i = 0; i < y.cols(); ++i) calibrator.update(y.col(i));
        const auto updated = std::chrono::steady_clock::now();
        const SolverSummary<3> summary = calibrator.current();
        benchmark::DoNotOptimize(summary.calibration);
        update_s += std::chrono::duration<double>(updated - start).count();
        solve_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - updated).count();
      }
      const double iterations = static_cast<double>(state.iterations());
      state.counters["update_ns"] = 1e9 * update_s / (iterations * n);
      state.counters["solve_us"] = 1e6 * solve_s / iterations;
      state.SetItemsProcessed(state.iterations() * n);
    });
  }
}

// calibrate/...: the solver's whole calibration of the N samples of timing_samples with these options.
void register_calibrate(const std::string& name, const Solver& solver, int n, const SolverOptions& options) {
  const Solver* s = &solver;
  benchmark::RegisterBenchmark(name.c_str(), [s, n, options](benchmark::State& state) {
    const Samples<3>& y = samples_of_size(n);
    for (auto _ : state) {
      const SolverSummary<3> summary = s->solve(y, options);
      if (summary.status == SolverStatus::kInvalidInput) {
        state.SkipWithError(summary.message.c_str());
        break;
      }
      benchmark::DoNotOptimize(summary.calibration);
    }
    state.SetItemsProcessed(state.iterations() * n);
  });
}

bool has_option(const Solver& solver, const std::string& key) {
  for (const OptionSpec& spec : solver.option_specs()) {
    if (spec.key == key) return true;
  }
  return false;
}

// Each size's kernel is registered next to that size's solvers, so a ratio compares runs made moments
// apart, not minutes apart on a machine whose load drifts.
void register_all() {
  for (const int n : kSizes) {
    for (const ReferenceCase* reference : reference_cases()) {
      for (const std::int64_t size : reference->sizes) {
        // Named as the reference names it: BM_Moments/<N>.
        if (size == n) benchmark::RegisterBenchmark(reference->name.c_str(), reference->function)->Arg(n);
      }
    }
    benchmark::RegisterBenchmark(("kernel/moments/" + std::to_string(n)).c_str(), [n](benchmark::State& state) {
      const MomentKernel moments(samples_of_size(n));
      for (auto _ : state) benchmark::DoNotOptimize(moments.run());
      state.SetItemsProcessed(state.iterations() * n);
    });
    for (const auto& solver : registered_solvers()) {
      if (!solver->supports_spatial() || (n > 100000 && !solver->reads_samples_once())) continue;
      if (solver->working_units() != nullptr) continue;  // firmware emulations: timed with their units elsewhere
      const std::string name = "calibrate/" + solver->name() + "/" + std::to_string(n);
      register_calibrate(name, *solver, n, SolverOptions{});
      if (n == kThreadedSize && solver->reads_samples_once()) {
        SolverOptions threaded;
        threaded.threads = kThreads;
        register_calibrate(name + "/threads:" + std::to_string(kThreads), *solver, n, threaded);
      }
      // A refinement without its default uncertainty: what the covariance adds to the solve.
      if (has_option(*solver, "uncertainty") && (n == 10000 || n == 100000)) {
        SolverOptions without;
        without.method_options = {"uncertainty=off"};
        register_calibrate(name + "/uncertainty:off", *solver, n, without);
      }
    }
    if (n == 1000 || n == 100000) register_track(n);
  }
}

// A recording of `rows` rows as a sensor log would hold it, written once to a temporary file.
struct RecordingFile {
  explicit RecordingFile(int rows)
      : path((std::filesystem::temp_directory_path() / fmt::format("magbench_bench_{}_{}.csv", ::getpid(), rows))
                 .string()) {
    const Samples<3>& y = samples_of_size(100000);
    std::string text = "t,x,y,z\n";
    for (int i = 0; i < rows; ++i) {
      const auto c = y.col(i % y.cols());
      fmt::format_to(std::back_inserter(text), "{:.2f},{},{},{}\n", 0.02 * i, c(0), c(1), c(2));
    }
    bytes = text.size();
    write_file_atomically(path, text);
  }
  ~RecordingFile() { std::remove(path.c_str()); }
  std::string path;
  std::size_t bytes = 0;
};

void register_reader() {
  constexpr int kRows = 1000000;
  benchmark::RegisterBenchmark(("io/read/" + std::to_string(kRows)).c_str(), [](benchmark::State& state) {
    static const RecordingFile file(kRows);
    for (auto _ : state) benchmark::DoNotOptimize(read_samples(file.path, {{"x", "y", "z"}}).values.data());
    state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations()) * static_cast<std::int64_t>(file.bytes));
    state.SetItemsProcessed(state.iterations() * kRows);
  });
}

}  // namespace
}  // namespace magbench

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  magbench::register_all();
  magbench::register_reader();
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
