#include "magbench/models/body_frame.hpp"

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace magbench {

BodyFrameMetrics evaluate_body_frame(const Calibration<3>& estimate, const Truth& truth) {
  if (!truth.alignment) throw std::invalid_argument("the truth has no body frame (a scenario without an imu section)");
  const Eigen::FullPivLU<Matrix3> lu(estimate.compensation_matrix);
  if (!lu.isInvertible() || !estimate.compensation_matrix.allFinite())
    throw std::invalid_argument("the calibration is singular");
  const Calibration<3> body = truth.body_calibration();
  BodyFrameMetrics m;
  // Rotation error: the rotation part U V^T (det +1) of W_est W_b^-1.
  const Eigen::JacobiSVD<Matrix3> svd(estimate.compensation_matrix * body.compensation_matrix.inverse(),
                                      Eigen::ComputeFullU | Eigen::ComputeFullV);
  Matrix3 fix = Matrix3::Identity();
  fix(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0.0 ? -1.0 : 1.0;
  m.rotation_error_deg =
      rad_to_deg(Eigen::AngleAxisd(Matrix3(svd.matrixU() * fix * svd.matrixV().transpose())).angle());

  // A level compass: heading psi, body field (B_h cos psi, -B_h sin psi, B_v), raw = W_b^-1 b + o; the heading
  // read back is atan2(-c_y, c_x) of the corrected vector, with no rotation fitted.
  const Matrix3 w_inverse = body.compensation_matrix.inverse();
  const double horizontal = truth.horizontal_field(), vertical = truth.field_vector(2);
  double sum_sq = 0.0;
  for (int h = 0; h < kMetricHeadings; ++h) {
    const double psi = 2.0 * kPi * h / kMetricHeadings;
    const Vector3 b(horizontal * std::cos(psi), -horizontal * std::sin(psi), vertical);
    const Vector3 c = estimate.compensation_matrix * (w_inverse * b + body.offset - estimate.offset);
    const double error = std::remainder(std::atan2(-c(1), c(0)) - psi, 2.0 * kPi);
    sum_sq += error * error;
    m.heading_max_error_deg = std::max(m.heading_max_error_deg, rad_to_deg(std::abs(error)));
  }
  m.heading_rms_error_deg = rad_to_deg(std::sqrt(sum_sq / kMetricHeadings));
  return m;
}

}  // namespace magbench
