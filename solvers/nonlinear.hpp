// Nonlinear least squares on Ceres (docs/algorithms.md#ceres): the magnitude residual |W (y - o)| - F (or
// the squared one, |W (y - o)|^2 - F^2) over the paper's physical parameters (refinement.hpp: s, alpha,
// beta, gamma, o, with C = S N), by default divided by its first-order standard deviation |W^T u| for noise
// in the sensor frame (the Sampson weight: the maximum-likelihood residual to first order), optionally
// under a robust loss, started from any registered solver.
//
// All N residuals form one Ceres residual block with an analytic Jacobian written in one pass, and the
// 9 x 9 normal equations are solved densely: Ceres' per-block machinery would cost more than the residuals.
// Mathematics: docs/algorithms.md#ceres, (A.35)-(A.39).
#pragma once

#include "magbench/solvers/refinement.hpp"

namespace magbench {

// The options of `ceres`, typed (docs/options.md): the refinement's (RefinementOptions: start, loss,
// uncertainty, the stopping test) and the residual.
struct CeresOptions : RefinementOptions {
  enum class Residual { kMagnitude, kSquared };

  // --opt residual: r = |W (y - o)| - F (magnitude), or |W (y - o)|^2 - F^2 (squared), field units.
  Residual residual = Residual::kMagnitude;
  // --opt weighting: divide each residual by its first-order standard deviation |W^T u| (u = W (y - o) /
  // |W (y - o)|), for isotropic noise in the sensor frame (the Sampson weight).
  bool weighting = true;

  bool IsValid(std::string* why) const { return table().valid(*this, why); }
  // init's choices: those of the registered ceres (the registry's solvers), or `starts`.
  static OptionTable<CeresOptions> table();
  static OptionTable<CeresOptions> table(std::vector<std::string> starts);
  bool operator==(const CeresOptions&) const = default;
};

class NonlinearLeastSquaresSolver final : public RefinementSolver {
 public:
  using RefinementSolver::RefinementSolver;
  std::string name() const override { return "ceres"; }
  std::string description() const override {
    return "nonlinear least squares on Ceres over s, alpha, beta, gamma, o: Sampson-weighted magnitude residual, "
           "robust losses, uncertainties";
  }
  std::vector<OptionSpec> option_specs() const override { return CeresOptions::table(start_names()).specs(); }

 protected:
  SolverSummary<3> solve_spatial(const SolverInput<3>& input) const override;
  SolverSummary<2> solve_planar(const SolverInput<2>& input) const override;
};

}  // namespace magbench
