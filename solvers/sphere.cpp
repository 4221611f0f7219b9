#include "magbench/solvers/sphere.hpp"

#include <Eigen/Cholesky>

#include "magbench/solvers/quadric.hpp"
#include <cmath>

namespace magbench {
namespace {

// Minimises sum (|y - o|^2 - R^2)^2 over o and R. In the normalised coordinates z of the moments (mean
// zero) the normal equations decouple: k = mean |z|^2 and (sum z z^T) 2c = sum z |z|^2, with
// o = centre + scale c and R^2 = scale^2 (k + |c|^2).
template <int Dim>
SolverSummary<Dim> fit_sphere(const Moments<Dim>& m) {
  const Matrix<Dim> scatter = second_moments<Dim>(m);
  Vector<Dim> third = Vector<Dim>::Zero();  // sum z |z|^2
  for (int j = 0; j < Dim; ++j) {
    for (int l = 0; l < Dim; ++l) {
      int e[3] = {0, 0, 0};
      ++e[j];
      e[l] += 2;
      third(j) += m(e[0], e[1], e[2]);
    }
  }
  const double second = scatter.trace();  // sum |z|^2
  const Eigen::LLT<Matrix<Dim>> llt(scatter);
  if (llt.info() != Eigen::Success) {
    return SolverSummary<Dim>::Failure(SolverStatus::kNumericalFailure,
                                       "the sample scatter matrix is not positive definite");
  }
  SolverSummary<Dim> summary;
  const Vector<Dim> centre = 0.5 * llt.solve(third);
  const double radius_squared = second / m.count + centre.squaredNorm();
  summary.status = SolverStatus::kConverged;
  summary.iterations = 1;
  summary.calibration.compensation_matrix = Matrix<Dim>::Identity();
  summary.calibration.offset = m.centre + m.scale * centre;
  summary.calibration.field_norm = m.scale * std::sqrt(radius_squared);
  return summary;
}

}  // namespace

SolverSummary<3> SphereSolver::solve_spatial(const SolverInput<3>& input) const { return fit_sphere<3>(input.moments); }

SolverSummary<2> SphereSolver::solve_planar(const SolverInput<2>& input) const { return fit_sphere<2>(input.moments); }

}  // namespace magbench
