// Nonlinear least squares on Ceres (ALGORITHMS.md section 9): the magnitude residual |W (y - o)| - F (or
// the squared one, |W (y - o)|^2 - F^2) over the paper's physical parameters (refinement.hpp: s, alpha,
// beta, gamma, o, with C = S N), by default divided by its first-order standard deviation |W^T u| for noise
// in the sensor frame (the Sampson weight: the maximum-likelihood residual to first order), optionally
// under a robust loss, started from any registered solver.
//
// All N residuals form one Ceres residual block with an analytic Jacobian written in one pass, and the
// 9 x 9 normal equations are solved densely: Ceres' per-block machinery would cost more than the residuals.
#pragma once

#include "solvers/solver.hpp"

namespace magbench {

class NonlinearLeastSquaresSolver final : public Solver {
 public:
  std::string name() const override { return "ceres"; }
  std::string description() const override {
    return "nonlinear least squares on Ceres over s, alpha, beta, gamma, o: Sampson-weighted magnitude residual, "
           "robust losses, uncertainties";
  }
  std::vector<FitKind> fit_kinds() const override { return {FitKind::kFull, FitKind::kDiagonal}; }
  std::vector<OptionSpec> option_specs() const override;
  bool supports_planar() const override { return true; }
  bool reads_samples_once() const override { return false; }
  // Every residual depends on W^T W and o only, so the optimum rotates with the data (to the tolerance).
  bool rotation_invariant(const OptionValues&, FitKind kind) const override { return kind == FitKind::kFull; }

 protected:
  SolverSummary<3> solve_spatial(const SolverInput<3>& input) const override;
  SolverSummary<2> solve_planar(const SolverInput<2>& input) const override;
};

}  // namespace magbench
