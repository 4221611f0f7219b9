// The exact maximum-likelihood calibration (Vasconcelos et al. 2011, eq. 8; ALGORITHMS.md section 8): an
// orthogonal-distance fit of the ellipsoid y = o + C F u to every sample, with the 9 instrument parameters
// (refinement.hpp) and one unit direction u_i per sample on Ceres' SphereManifold, 2N + 9 unknowns. The
// directions are eliminated first by a Schur complement (DENSE_SCHUR, as in bundle adjustment), so an
// iteration costs O(N). Noise: isotropic in the sensor frame.
#pragma once

#include "solvers/refinement.hpp"

namespace magbench {

class MaximumLikelihoodSolver final : public RefinementSolver {
 public:
  std::string name() const override { return "ml"; }
  std::string description() const override {
    return "exact maximum likelihood (Vasconcelos et al. 2011): orthogonal-distance fit on Ceres, Schur-eliminated "
           "directions, uncertainties";
  }
  std::vector<OptionSpec> option_specs() const override;

 protected:
  SolverSummary<3> solve_spatial(const SolverInput<3>& input) const override;
  SolverSummary<2> solve_planar(const SolverInput<2>& input) const override;
};

}  // namespace magbench
