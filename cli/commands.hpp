// The subcommands of the `magbench` program. Each returns the process exit code:
// 0 success, 1 a solver that failed or did not converge, 2 bad input (a message on stderr).
#pragma once

#include <optional>
#include <string>
#include <vector>

namespace magbench::cli {

inline constexpr int kExitSolverFailed = 1;
inline constexpr int kExitBadInput = 2;

struct SimulateArgs {
  std::string scenario_path;
  std::optional<unsigned long long> seed;
  std::optional<int> samples;
  std::vector<std::string> overrides;  // --set path=value
  std::string output_path;             // -o; stdout when empty
  std::string truth_path;              // --truth; not written when empty
};

struct CalibrateArgs {
  std::string input_path;
  std::string method;
  std::optional<double> field;
  std::optional<std::string> fit;
  bool planar = false;
  std::vector<std::string> columns;
  std::vector<std::string> options;  // --opt key=value
  std::string canonical = "symmetric";
  std::string output_path;  // -o; stdout when empty
  bool timing = false;
};

struct EvaluateArgs {
  std::string calibration_path;
  std::string truth_path;
  std::optional<double> noise_sigma;  // raw units; adds the Cramer-Rao bounds
  std::string output_path;
};

struct CompareArgs {
  std::string experiment_path;
  int trials = 0;   // 0: the experiment's
  int threads = 0;  // 0: every core
  std::string output_dir;  // -o; the Markdown summary on stdout when empty
  std::string shard;       // "i/n": run that slice of the trials and write trials.json only
};

struct MergeArgs {
  std::vector<std::string> shard_dirs;
  std::string output_dir;
};

struct CheckArgs {
  std::string baseline_path;
  bool update = false;  // rewrite the baseline from the current code instead of checking
};

int run_simulate(const SimulateArgs& args);
int run_check(const CheckArgs& args);
int run_compare(const CompareArgs& args);
int run_merge(const MergeArgs& args);
int run_calibrate(const CalibrateArgs& args);
int run_evaluate(const EvaluateArgs& args);
int run_methods(bool verbose);

// Writes text to a file atomically, or to stdout when path is empty.
void emit(const std::string& path, const std::string& text);

}  // namespace magbench::cli
