// A solver that is another program (docs/external.md): `--method external:PATH` runs the executable PATH,
// without a shell and without a $PATH search, writes the samples to its standard input as CSV (header x,y,z,
// or x,y with --planar), passes --field F and --planar when they apply, and reads one JSON object from its
// standard output: "offset" and "matrix" (W, rows; corrected = W (raw - offset), models/calibration.hpp),
// optionally "field", "converged", "iterations". Any language, no linking: what a product team needs to
// rank its own calibrator beside these. The registry (registry.hpp) makes one per path on demand.
#pragma once

#include <string>

#include "magbench/solvers/solver.hpp"

namespace magbench {

inline constexpr const char* kExternalPrefix = "external:";

// The options every external solver takes, typed (docs/options.md).
struct ExternalOptions {
  // --opt timeout_s: the wall-clock limit of one run of the program, seconds; beyond it the program is
  // killed and the solve fails.
  double timeout_s = 60.0;

  bool IsValid(std::string* why) const { return table().valid(*this, why); }
  static OptionTable<ExternalOptions> table();
  bool operator==(const ExternalOptions&) const = default;
};
std::vector<OptionSpec> external_option_specs();

// Whether a solve runs another program (an ExternalSolver): its wall time is then that process's, its
// start-up and the data's transfer included, reported apart from (and not comparable with) in-process times.
bool runs_external_process(const Solver& solver);

// Whether a method name is "external:PATH".
bool is_external_method(const std::string& method);

// "external:PATH" with a relative PATH made relative to base_dir (an experiment's folder), lexically
// normalised; any other method name unchanged.
std::string resolve_external_method(const std::string& method, const std::string& base_dir);

class ExternalSolver final : public Solver {
 public:
  // Throws InputError when `program` is not an executable regular file.
  explicit ExternalSolver(std::string program);

  std::string name() const override { return kExternalPrefix + program_; }
  std::string description() const override;
  // What it fits is the program's business; full is what MagBench calls it.
  std::vector<FitKind> fit_kinds() const override { return {FitKind::kFull}; }
  std::vector<OptionSpec> option_specs() const override { return external_option_specs(); }
  bool supports_planar() const override { return true; }
  // Unknown: the program may read the samples any number of times.
  bool reads_samples_once() const override { return false; }
  std::string float_precision_scope() const override;

  const std::string& program() const { return program_; }

 protected:
  SolverSummary<3> solve_spatial(const SolverInput<3>& input) const override;
  SolverSummary<2> solve_planar(const SolverInput<2>& input) const override;

 private:
  template <int Dim>
  SolverSummary<Dim> run_program(const SolverInput<Dim>& input) const;

  std::string program_;
};

// What `magbench methods --verbose` prints about the protocol.
std::string external_protocol_summary();

}  // namespace magbench
