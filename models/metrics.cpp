#include "magbench/models/metrics.hpp"

#include <Eigen/LU>
#include <Eigen/SVD>
#include <cmath>
#include <stdexcept>

namespace magbench {
namespace {

// Unit-determinant version of a positive-definite metric M.
template <int Dim>
Matrix<Dim> unit_determinant(const Matrix<Dim>& metric) {
  const double det = metric.determinant();
  if (!(det > 0.0)) throw std::invalid_argument("calibration matrix is singular");
  return metric / std::pow(det, 1.0 / Dim);
}

// Proper rotation R minimising sum |R x_k - t_k|^2 (Kabsch).
template <int Dim>
Matrix<Dim> best_fit_rotation(const Samples<Dim>& from, const Samples<Dim>& to) {
  const Matrix<Dim> h = from * to.transpose();
  const Eigen::JacobiSVD<Matrix<Dim>> svd(h, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Matrix<Dim> d = Matrix<Dim>::Identity();
  d(Dim - 1, Dim - 1) = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0.0 ? -1.0 : 1.0;
  return svd.matrixV() * d * svd.matrixU().transpose();
}

double wrap_degrees(double degrees) { return std::remainder(degrees, 360.0); }

// Body-frame field of a level compass at heading psi: Rz(psi)^T B (north, east, down axes).
Vector3 level_body_field(const Vector3& world, double psi) {
  const double c = std::cos(psi), s = std::sin(psi);
  return {c * world(0) + s * world(1), -s * world(0) + c * world(1), world(2)};
}

// Fills the heading metrics from corrected (field-scaled) samples of the level compass ring.
template <int Dim>
void heading_errors(const Samples<Dim>& corrected, const Samples<Dim>& body, ErrorMetrics& metrics) {
  const Samples<Dim> aligned = best_fit_rotation<Dim>(corrected, body) * corrected;
  double sum_sq = 0.0, worst = 0.0;
  for (Eigen::Index k = 0; k < aligned.cols(); ++k) {
    const double estimated = std::atan2(-aligned(1, k), aligned(0, k));
    const double truth = std::atan2(-body(1, k), body(0, k));
    const double error = std::abs(wrap_degrees(rad_to_deg(estimated - truth)));
    sum_sq += error * error;
    worst = std::max(worst, error);
  }
  metrics.heading_rms_error_deg = std::sqrt(sum_sq / static_cast<double>(aligned.cols()));
  metrics.heading_max_error_deg = worst;
}

template <int Dim>
void shape_offset_gain(const Calibration<Dim>& estimate, const Calibration<Dim>& truth, ErrorMetrics& m) {
  if (const std::string problem = calibration_problem(estimate); !problem.empty()) throw std::invalid_argument(problem);
  const Matrix<Dim> true_shape = unit_determinant<Dim>(truth.metric());
  m.shape_error = (unit_determinant<Dim>(estimate.metric()) - true_shape).norm() / true_shape.norm();
  m.offset_error = (estimate.offset - truth.offset).norm();
  const double true_gain = std::pow(std::abs(truth.compensation_matrix.determinant()), 1.0 / Dim);
  const double raw_radius = truth.field_norm / true_gain;
  m.offset_error_relative = m.offset_error / raw_radius;
  const double estimated_gain = std::pow(std::abs(estimate.compensation_matrix.determinant()), 1.0 / Dim);
  m.gain_error = (estimated_gain / estimate.field_norm) / (true_gain / truth.field_norm) - 1.0;
}

template <int Dim>
double magnitude_rms(const Calibration<Dim>& estimate, double true_field, const Samples<Dim>& raw) {
  const double rescale = true_field / estimate.field_norm;
  const Eigen::ArrayXd error = estimate.apply(raw).colwise().norm().array() * rescale - true_field;
  return std::sqrt(error.square().mean());
}

}  // namespace

Samples<3> fibonacci_sphere(int count) {
  Samples<3> u(3, count);
  const double golden_angle = kPi * (3.0 - std::sqrt(5.0));
  for (int k = 0; k < count; ++k) {
    const double z = 1.0 - (2.0 * k + 1.0) / count;
    const double r = std::sqrt(1.0 - z * z);
    u.col(k) << r * std::cos(golden_angle * k), r * std::sin(golden_angle * k), z;
  }
  return u;
}

Samples<3> Truth::noise_free_readings(const Samples<3>& body_field) const {
  return (distortion_matrix * body_field).colwise() + offset;
}

Calibration<3> Truth::calibration() const {
  return calibration_from_distortion(distortion_matrix, offset, field_norm());
}

Calibration<3> Truth::body_calibration() const {
  Calibration<3> cal = calibration();
  if (alignment) cal.compensation_matrix = *alignment * cal.compensation_matrix;
  return cal;
}

Calibration<2> Truth::planar_calibration() const {
  const Matrix<2> c2 = distortion_matrix.topLeftCorner<2, 2>();
  const Eigen::PartialPivLU<Matrix<2>> lu(c2);
  if (!(std::abs(lu.determinant()) > 0.0) || !(horizontal_field() > 0.0)) {
    throw std::invalid_argument("planar truth needs a horizontal field and a regular horizontal block of C");
  }
  Calibration<2> planar;
  planar.compensation_matrix = lu.solve(Matrix<2>::Identity());
  planar.offset = offset.head<2>() + distortion_matrix.block<2, 1>(0, 2) * field_vector(2);
  planar.field_norm = horizontal_field();
  return planar;
}

template <>
ErrorMetrics evaluate_calibration<3>(const Calibration<3>& estimate, const Truth& truth) {
  ErrorMetrics metrics;
  const Calibration<3> true_calibration = truth.calibration();
  shape_offset_gain<3>(estimate, true_calibration, metrics);
  const double field = truth.field_norm();
  const Samples<3> fresh_raw = truth.noise_free_readings(field * fibonacci_sphere(kMetricTestDirections));
  metrics.magnitude_rms_error = magnitude_rms<3>(estimate, field, fresh_raw);

  Samples<3> body(3, kMetricHeadings);
  for (int k = 0; k < kMetricHeadings; ++k)
    body.col(k) = level_body_field(truth.field_vector, 2.0 * kPi * k / kMetricHeadings);
  const Samples<3> raw = truth.noise_free_readings(body);
  const Samples<3> corrected = estimate.apply(raw) * (field / estimate.field_norm);
  heading_errors<3>(corrected, body, metrics);
  return metrics;
}

template <>
ErrorMetrics evaluate_calibration<2>(const Calibration<2>& estimate, const Truth& truth) {
  ErrorMetrics metrics;
  const Calibration<2> true_calibration = truth.planar_calibration();
  shape_offset_gain<2>(estimate, true_calibration, metrics);
  const double field = true_calibration.field_norm;

  Samples<2> body(2, kMetricHeadings);
  for (int k = 0; k < kMetricHeadings; ++k) {
    body.col(k) = level_body_field(truth.field_vector, 2.0 * kPi * k / kMetricHeadings).head<2>();
  }
  // The level ring is exact for the 2-D model, so it also serves as the fresh magnitude test set.
  const Matrix<2> c2 = truth.distortion_matrix.topLeftCorner<2, 2>();
  const Samples<2> raw = (c2 * body).colwise() + true_calibration.offset;
  metrics.magnitude_rms_error = magnitude_rms<2>(estimate, field, raw);
  const Samples<2> corrected = estimate.apply(raw) * (field / estimate.field_norm);
  heading_errors<2>(corrected, body, metrics);
  return metrics;
}

}  // namespace magbench
