#include "solvers/sphere.hpp"

#include <Eigen/Cholesky>
#include <cmath>

namespace magbench {
namespace {

// Minimises sum (|y - o|^2 - R^2)^2 over o and R. In coordinates z = (y - mean) / scale the normal
// equations decouple: k = mean |z|^2 and (sum z z^T) 2c = sum z |z|^2, with o = mean + scale c and
// R^2 = scale^2 (k + |c|^2). Centring and scaling first keeps raw counts and a large hard iron harmless.
template <int Dim>
SolverSummary<Dim> fit_sphere(const Samples<Dim>& y) {
  const double n = static_cast<double>(y.cols());
  const Vector<Dim> mean = y.rowwise().mean();
  double spread = 0.0;
  for (Eigen::Index i = 0; i < y.cols(); ++i) spread += (y.col(i) - mean).squaredNorm();
  const double scale = std::sqrt(spread / n);

  Matrix<Dim> scatter = Matrix<Dim>::Zero();
  Vector<Dim> third = Vector<Dim>::Zero();
  double second = 0.0;
  for (Eigen::Index i = 0; i < y.cols(); ++i) {
    const Vector<Dim> z = (y.col(i) - mean) / scale;
    const double z2 = z.squaredNorm();
    scatter.noalias() += z * z.transpose();
    third += z * z2;
    second += z2;
  }
  SolverSummary<Dim> summary;
  const Eigen::LLT<Matrix<Dim>> llt(scatter);
  if (llt.info() != Eigen::Success) {
    summary.status = SolverStatus::kNumericalFailure;
    summary.message = "the sample scatter matrix is not positive definite";
    return summary;
  }
  const Vector<Dim> centre = 0.5 * llt.solve(third);
  const double radius_squared = second / n + centre.squaredNorm();
  summary.status = SolverStatus::kConverged;
  summary.iterations = 1;
  summary.calibration.compensation_matrix = Matrix<Dim>::Identity();
  summary.calibration.offset = mean + scale * centre;
  summary.calibration.field_norm = scale * std::sqrt(radius_squared);
  return summary;
}

}  // namespace

SolverSummary<3> SphereSolver::solve_spatial(const Samples<3>& samples, const SolverOptions&, const OptionValues&,
                                             FitKind) const {
  return fit_sphere<3>(samples);
}

SolverSummary<2> SphereSolver::solve_planar(const Samples<2>& samples, const SolverOptions&, const OptionValues&,
                                             FitKind) const {
  return fit_sphere<2>(samples);
}

}  // namespace magbench
