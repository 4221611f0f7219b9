// The exact maximum-likelihood calibration (Vasconcelos et al. 2011, eq. 8; docs/algorithms.md#ml): an
// orthogonal-distance fit of the ellipsoid y = o + C F u to every sample over the 9 instrument parameters
// (refinement.hpp), noise isotropic in the sensor frame. By default (`--opt elimination=projection`) each
// sample's direction u_i is not an unknown: it is the sample's closest point on the current ellipsoid
// (variable projection, ml.cpp), so Ceres sees 9 unknowns and one signed distance per sample, an iteration
// O(N). `--opt elimination=schur` is the literal 2N + 9 formulation, the directions on Ceres'
// SphereManifold and eliminated by DENSE_SCHUR as in bundle adjustment; it reaches the same optimum.
// Mathematics: docs/algorithms.md#ml, (A.40)-(A.42).
#pragma once

#include "magbench/solvers/refinement.hpp"

namespace magbench {

// The options of `ml`, typed (docs/options.md): the refinement's (RefinementOptions: start, loss,
// uncertainty, the stopping test) and how the per-sample directions are eliminated.
struct MlOptions : RefinementOptions {
  enum class Elimination { kProjection, kSchur };

  // --opt elimination: each direction u_i at the sample's closest point on the current ellipsoid
  // (projection: 9 unknowns, one signed distance per sample), or the literal 2N + 9 unknowns with the
  // directions on Ceres' SphereManifold, eliminated by DENSE_SCHUR (schur). The same optimum.
  Elimination elimination = Elimination::kProjection;

  bool IsValid(std::string* why) const { return table().valid(*this, why); }
  // init's choices: those of the registered ml (the registry's solvers), or `starts`.
  static OptionTable<MlOptions> table();
  static OptionTable<MlOptions> table(std::vector<std::string> starts);
  bool operator==(const MlOptions&) const = default;
};

class MaximumLikelihoodSolver final : public RefinementSolver {
 public:
  using RefinementSolver::RefinementSolver;
  std::string name() const override { return "ml"; }
  std::string description() const override {
    return "exact maximum likelihood (Vasconcelos et al. 2011): orthogonal-distance fit on Ceres, each sample's "
           "direction its closest point on the ellipsoid (variable projection; --opt elimination=schur for the "
           "2N + 9 Schur form), uncertainties";
  }
  std::vector<OptionSpec> option_specs() const override { return MlOptions::table(start_names()).specs(); }

 protected:
  SolverSummary<3> solve_spatial(const SolverInput<3>& input) const override;
  SolverSummary<2> solve_planar(const SolverInput<2>& input) const override;
};

}  // namespace magbench
