// The sensor error model of the seed paper (Wang et al., eqs. 1-5):
//   B_s = S N (B + B_hi + B_si) + b_s + v,   B_si = C_si (B + B_hi)
//       = C B + b + v,   C = S N (I + C_si),   b = C B_hi + b_s.
#pragma once

#include "magbench/models/types.hpp"

namespace magbench {

// Eq. (2): rows are the sensor axes X', Y', Z' in an orthogonal frame with Z' = Z and Y' in the YOZ
// plane. alpha: azimuth of the projection of X' on XOY; beta: angle between OY and OY';
// gamma: elevation of X' above the XOY plane. Angles in radians.
Matrix3 nonorthogonality_matrix(double alpha_rad, double beta_rad, double gamma_rad);

// The paper's instrument parameters: what an upper-triangular C = S N holds.
struct InstrumentParameters {
  Vector3 scale_factors = Vector3::Ones();
  double alpha_rad = 0.0;
  double beta_rad = 0.0;
  double gamma_rad = 0.0;

  // S N, upper triangular with positive diagonal.
  Matrix3 matrix() const;
};

// Decomposes an upper-triangular C with positive diagonal into S and N (docs/algorithms.md (A.7)):
// s1 = |C_1,:|, gamma = asin(C13 / s1), alpha = atan2(C12, C11), s2 = |C_2,2:3|, beta = atan2(C23, C22),
// s3 = C33. Throws std::invalid_argument when C is not of that form.
InstrumentParameters decompose_instrument(const Matrix3& upper_triangular_c);

struct SensorErrorModel {
  InstrumentParameters instrument;      // S and N
  Vector3 zero_bias = Vector3::Zero();  // b_s, field units
  Vector3 hard_iron = Vector3::Zero();  // B_hi, field units, constant in the sensor frame
  Matrix3 soft_iron = Matrix3::Zero();  // C_si, dimensionless

  // Eq. (5): C = S N (I + C_si).
  Matrix3 distortion_matrix() const;
  // Eq. (5): b = C B_hi + b_s.
  Vector3 total_offset() const;
  // Noise-free reading of a body-frame field: C B + b (eq. 4).
  Vector3 measure(const Vector3& body_field) const;
};

}  // namespace magbench
