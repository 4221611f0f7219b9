#include "magbench/models/error_model.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace magbench {

Matrix3 nonorthogonality_matrix(double alpha_rad, double beta_rad, double gamma_rad) {
  const double ca = std::cos(alpha_rad), sa = std::sin(alpha_rad);
  const double cb = std::cos(beta_rad), sb = std::sin(beta_rad);
  const double cg = std::cos(gamma_rad), sg = std::sin(gamma_rad);
  Matrix3 n;
  n << ca * cg, sa * cg, sg,  //
      0.0, cb, sb,            //
      0.0, 0.0, 1.0;
  return n;
}

Matrix3 InstrumentParameters::matrix() const {
  return scale_factors.asDiagonal() * nonorthogonality_matrix(alpha_rad, beta_rad, gamma_rad);
}

InstrumentParameters decompose_instrument(const Matrix3& c) {
  const double lower = std::abs(c(1, 0)) + std::abs(c(2, 0)) + std::abs(c(2, 1));
  if (!c.allFinite() || lower > 1e-12 * c.norm() || c(0, 0) <= 0.0 || c(1, 1) <= 0.0 || c(2, 2) <= 0.0) {
    throw std::invalid_argument("decompose_instrument: C must be upper triangular with a positive diagonal");
  }
  InstrumentParameters p;
  p.scale_factors(0) = c.row(0).norm();
  p.scale_factors(1) = c.block<1, 2>(1, 1).norm();
  p.scale_factors(2) = c(2, 2);
  p.gamma_rad = std::asin(std::clamp(c(0, 2) / p.scale_factors(0), -1.0, 1.0));
  p.alpha_rad = std::atan2(c(0, 1), c(0, 0));
  p.beta_rad = std::atan2(c(1, 2), c(1, 1));
  return p;
}

Matrix3 SensorErrorModel::distortion_matrix() const { return instrument.matrix() * (Matrix3::Identity() + soft_iron); }

Vector3 SensorErrorModel::total_offset() const { return distortion_matrix() * hard_iron + zero_bias; }

Vector3 SensorErrorModel::measure(const Vector3& body_field) const {
  return distortion_matrix() * body_field + total_offset();
}

}  // namespace magbench
