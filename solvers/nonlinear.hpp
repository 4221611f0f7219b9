// Nonlinear least squares on Ceres (ALGORITHMS.md section 9): the magnitude residual |W (y - o)| - F (or
// the squared one, |W (y - o)|^2 - F^2) over the paper's physical parameters (refinement.hpp: s, alpha,
// beta, gamma, o, with C = S N), by default divided by its first-order standard deviation |W^T u| for noise
// in the sensor frame (the Sampson weight: the maximum-likelihood residual to first order), optionally
// under a robust loss, started from any registered solver.
//
// All N residuals form one Ceres residual block with an analytic Jacobian written in one pass, and the
// 9 x 9 normal equations are solved densely: Ceres' per-block machinery would cost more than the residuals.
#pragma once

#include "magbench/solvers/refinement.hpp"

namespace magbench {

class NonlinearLeastSquaresSolver final : public RefinementSolver {
 public:
  using RefinementSolver::RefinementSolver;
  std::string name() const override { return "ceres"; }
  std::string description() const override {
    return "nonlinear least squares on Ceres over s, alpha, beta, gamma, o: Sampson-weighted magnitude residual, "
           "robust losses, uncertainties";
  }
  std::vector<OptionSpec> option_specs() const override;

 protected:
  SolverSummary<3> solve_spatial(const SolverInput<3>& input) const override;
  SolverSummary<2> solve_planar(const SolverInput<2>& input) const override;
};

}  // namespace magbench
