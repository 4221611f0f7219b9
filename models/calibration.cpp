#include "magbench/models/calibration.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/SVD>
#include <fmt/format.h>
#include <stdexcept>

namespace magbench {

template <int Dim>
Matrix<Dim> compensation_from_metric(const Matrix<Dim>& metric, CanonicalForm form) {
  if (!metric.allFinite()) throw std::invalid_argument("calibration metric W^T W is not finite");
  const Matrix<Dim> symmetric = 0.5 * (metric + metric.transpose());
  if (form == CanonicalForm::kUpperTriangular) {
    // M = L L^T with L lower triangular, so W = L^T is upper triangular with W^T W = M.
    const Eigen::LLT<Matrix<Dim>> llt(symmetric);
    if (llt.info() != Eigen::Success) {
      throw std::invalid_argument("calibration metric W^T W is not positive definite");
    }
    return llt.matrixU();
  }
  // Polar factor: the symmetric positive-definite square root of M.
  const Eigen::SelfAdjointEigenSolver<Matrix<Dim>> eig(symmetric);
  if (eig.info() != Eigen::Success || eig.eigenvalues().minCoeff() <= 0.0) {
    throw std::invalid_argument("calibration metric W^T W is not positive definite");
  }
  return eig.operatorSqrt();
}

template <int Dim>
std::string calibration_problem(const Calibration<Dim>& c) {
  constexpr double kSmallest = 1e-30, kLargest = 1e30;
  // W is the field over the readings' scale: both in 1e-30 .. 1e30, so its singular values in 1e-60 .. 1e60.
  constexpr double kSmallestGain = kSmallest * kSmallest, kLargestGain = kLargest * kLargest;
  if (!c.compensation_matrix.allFinite() || !c.offset.allFinite() || !std::isfinite(c.field_norm)) {
    return "the calibration has non-finite values";
  }
  if (!(c.field_norm >= kSmallest && c.field_norm <= kLargest)) {
    return fmt::format("the field {:g} is outside {:g} .. {:g}", c.field_norm, kSmallest, kLargest);
  }
  if (!(c.offset.cwiseAbs().maxCoeff() <= kLargest)) {
    return fmt::format("the offset reaches {:g}, beyond {:g}", c.offset.cwiseAbs().maxCoeff(), kLargest);
  }
  const Vector<Dim> sv = Eigen::JacobiSVD<Matrix<Dim>>(c.compensation_matrix).singularValues();  // largest first
  if (!(sv(0) > 0.0) || !(sv(Dim - 1) > 0.0)) {
    return fmt::format("the matrix W is singular (singular values {:g} .. {:g})", sv(0), sv(Dim - 1));
  }
  if (sv(0) > kLargestGain || sv(Dim - 1) < kSmallestGain) {
    return fmt::format("the matrix W has singular values {:g} .. {:g}, outside {:g} .. {:g}", sv(Dim - 1), sv(0),
                       kSmallestGain, kLargestGain);
  }
  if (sv(0) > kMaxConditionNumber * sv(Dim - 1)) {
    return fmt::format("the condition number {:.3g} of the matrix W exceeds {:g}: it is nearly singular",
                       sv(0) / sv(Dim - 1), kMaxConditionNumber);
  }
  return {};
}

template <int Dim>
Calibration<Dim> to_canonical(const Calibration<Dim>& calibration, CanonicalForm form) {
  Calibration<Dim> result = calibration;
  result.compensation_matrix = compensation_from_metric<Dim>(calibration.metric(), form);
  return result;
}

Calibration<3> calibration_from_distortion(const Matrix3& distortion_matrix, const Vector3& offset, double field_norm) {
  const Eigen::PartialPivLU<Matrix3> lu(distortion_matrix);
  if (!distortion_matrix.allFinite() || std::abs(lu.determinant()) <= 0.0) {
    throw std::invalid_argument("distortion matrix C is singular");
  }
  Calibration<3> calibration;
  calibration.compensation_matrix = lu.solve(Matrix3::Identity());  // W = C^{-1}: the truth itself
  calibration.offset = offset;
  calibration.field_norm = field_norm;
  return calibration;
}

template std::string calibration_problem<2>(const Calibration<2>&);
template std::string calibration_problem<3>(const Calibration<3>&);
template Calibration<2> to_canonical<2>(const Calibration<2>&, CanonicalForm);
template Calibration<3> to_canonical<3>(const Calibration<3>&, CanonicalForm);
template Matrix<2> compensation_from_metric<2>(const Matrix<2>&, CanonicalForm);
template Matrix<3> compensation_from_metric<3>(const Matrix<3>&, CanonicalForm);

}  // namespace magbench
