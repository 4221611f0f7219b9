// Robust calibration by rejection (docs/algorithms.md#robust): a fit of every sample, its residuals' robust
// spread (1.4826 MAD), the samples beyond `threshold` of those spreads rejected, the fit and the spread
// repeated on the samples kept until the kept set stops changing, then an efficient refinement (`ceres` by
// default) of the samples kept alone. Neither the noise nor the share of outliers is given: both are read
// off the residuals. Gross outliers then cost nothing but the samples they spoil, and the estimate reaches
// the Cramer-Rao bound of the inliers (bench/experiments/outliers.json).
// Mathematics: docs/algorithms.md#robust, (A.58)-(A.61).
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "magbench/solvers/solver.hpp"

namespace magbench {

// The options of `robust`, typed (docs/options.md).
struct RobustOptions {
  enum class Refinement { kCeres, kMl, kNone };

  // --opt init: the fit repeated on the kept samples (a registered solver that works in any units, not a
  // refinement's own iteration: als by default, consistent under noise and one pass over the samples).
  std::string init = "als";
  // --opt threshold: a sample is rejected when its residual (its distance from the fitted ellipsoid along
  // the normal, raw units) exceeds this many robust standard deviations of the kept samples' residuals.
  double threshold = 3.5;
  // --opt refine: the final fit of the kept samples alone: ceres (the Sampson-weighted magnitude residual),
  // ml (the orthogonal distance), or none (init's fit of the kept samples).
  Refinement refine = Refinement::kCeres;
  // --opt max_rounds: at most this many fits of the kept samples before the refinement; the kept set
  // usually settles in 3 to 6.
  int max_rounds = 30;
  // --opt uncertainty: the refinement's parameter standard deviations (ParameterUncertainty), of the kept
  // samples' fit.
  bool uncertainty = true;

  bool IsValid(std::string* why) const { return table().valid(*this, why); }
  // init's choices: the registered solvers that work in any units (but not robust itself), or `starts`.
  static OptionTable<RobustOptions> table();
  static OptionTable<RobustOptions> table(std::vector<std::string> starts);
  bool operator==(const RobustOptions&) const = default;
};

class RobustSolver final : public Solver {
 public:
  // The solvers it fits with (init, refine), handed in by whoever makes it (the registry hands in its own
  // list, as to the refinements: solvers/refinement.hpp), so that it looks nothing up by itself.
  using FitSolvers = std::function<const std::vector<std::unique_ptr<const Solver>>&()>;
  explicit RobustSolver(FitSolvers solvers) : solvers_(std::move(solvers)) {}

  std::string name() const override { return "robust"; }
  std::string description() const override {
    return "robust by rejection: residuals beyond 3.5 robust sd of a repeated als fit rejected, the noise and the "
           "outlier share read off the residuals, then ceres on the samples kept; reports how many it rejected";
  }
  std::vector<FitKind> fit_kinds() const override { return {FitKind::kFull, FitKind::kDiagonal}; }
  std::vector<OptionSpec> option_specs() const override;
  bool supports_planar() const override { return true; }
  bool reads_samples_once() const override { return false; }
  // The residuals, and so the kept set, are invariant; the full fits of als and ceres rotate with the data.
  bool rotation_invariant(const OptionValues& values, FitKind kind) const override;
  std::string float_precision_scope() const override;
  std::optional<WorkingMemory> working_memory(int buffer_samples, Precision precision) const override;

 protected:
  SolverSummary<3> solve_spatial(const SolverInput<3>& input) const override;
  SolverSummary<2> solve_planar(const SolverInput<2>& input) const override;

 private:
  template <int Dim>
  SolverSummary<Dim> solve_robust(const SolverInput<Dim>& input) const;
  const Solver& named(const std::string& name) const;

  FitSolvers solvers_;
};

}  // namespace magbench
