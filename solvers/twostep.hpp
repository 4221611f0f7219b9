// TWOSTEP (Alonso & Shuster 2002; docs/algorithms.md#twostep), in its robust form for a constant reference
// magnitude: the centred first step degenerates there (I + E = 0 fits exactly), so step 2, Gauss-Newton on
// the squared-magnitude residual |W (y - b)|^2 - r^2 - mu with W symmetric, starts from the
// trace-normalised ellipsoid fit. mu = sigma^2 tr(W^T W) is the noise bias (sigma from --opt sigma, raw
// units; 0 by default). The residual is a quadratic in the samples, so the Gauss-Newton normal equations
// are sums of monomials of degree <= 4: every iteration runs on the one-pass moments.
// Mathematics: docs/algorithms.md#twostep, (A.32)-(A.34).
#pragma once

#include "magbench/solvers/solver.hpp"

namespace magbench {

// The options of `twostep`, typed (docs/options.md). Its stopping test has no --opt key: it travels as
// SolverOptions::tolerance and max_iterations, which set_method_options sets from it.
struct TwoStepOptions {
  // --opt sigma: the noise standard deviation per axis, raw units, of the bias term mu = sigma^2 tr(W^T W)
  // in the residual |W (y - b)|^2 - r^2 - mu.
  double sigma = 0.0;
  // SolverOptions::tolerance: stop when the Gauss-Newton step changes the residual by less than this,
  // sqrt(step^T J^T J step / N) / r^2 (the RMS change over the samples, in units of the field squared).
  double step_tolerance = kDefaultTolerance;
  // SolverOptions::max_iterations: the cap on Gauss-Newton steps.
  int max_iterations = kDefaultMaxIterations;

  bool IsValid(std::string* why) const { return table().valid(*this, why); }
  static OptionTable<TwoStepOptions> table();
  bool operator==(const TwoStepOptions&) const = default;
};

class TwoStepSolver final : public Solver {
 public:
  std::string name() const override { return "twostep"; }
  std::string description() const override {
    return "TWOSTEP (Alonso & Shuster 2002): Gauss-Newton on |W(y-b)|^2 - r^2 from an ellipsoid fit";
  }
  std::vector<FitKind> fit_kinds() const override { return {FitKind::kFull}; }
  std::vector<OptionSpec> option_specs() const override { return TwoStepOptions::table().specs(); }
  bool supports_planar() const override { return true; }
  bool rotation_invariant(const OptionValues&, FitKind) const override { return true; }

  // Counted in solvers/working_memory.cpp (docs/embedded.md).
  std::optional<WorkingMemory> working_memory(int buffer_samples, Precision precision) const override;

 protected:
  SolverSummary<3> solve_spatial(const SolverInput<3>& input) const override;
  SolverSummary<2> solve_planar(const SolverInput<2>& input) const override;
};

}  // namespace magbench
