#include <gtest/gtest.h>

#include <cmath>

#include "magbench/models/error_model.hpp"

namespace magbench {
namespace {

TEST(ErrorModelNonOrthogonality, ZeroAnglesGiveIdentity) {
  EXPECT_TRUE(nonorthogonality_matrix(0.0, 0.0, 0.0).isApprox(Matrix3::Identity(), 0.0));
}

TEST(ErrorModelNonOrthogonality, MatchesEquationTwoByHand) {
  // alpha = 30 deg, beta = 60 deg, gamma = 45 deg, worked out with exact values.
  const double r2 = std::sqrt(2.0), r3 = std::sqrt(3.0);
  Matrix3 expected;
  expected << (r3 / 2) * (r2 / 2), 0.5 * (r2 / 2), r2 / 2,  //
      0.0, 0.5, r3 / 2,                                     //
      0.0, 0.0, 1.0;
  const Matrix3 n = nonorthogonality_matrix(deg_to_rad(30.0), deg_to_rad(60.0), deg_to_rad(45.0));
  EXPECT_LT((n - expected).cwiseAbs().maxCoeff(), 1e-15);
}

TEST(ErrorModelNonOrthogonality, RowsAreUnitSensorAxes) {
  const Matrix3 n = nonorthogonality_matrix(0.02, -0.03, 0.05);
  for (int r = 0; r < 3; ++r) EXPECT_NEAR(n.row(r).norm(), 1.0, 1e-15);
  // Only beta tilts Y' out of OY, within the YOZ plane.
  EXPECT_NEAR(std::acos(n.row(1).dot(Vector3::UnitY())), 0.03, 1e-15);
}

TEST(ErrorModel, ComposesEquationFive) {
  SensorErrorModel m;
  m.instrument.scale_factors = Vector3(1.1, 0.9, 1.2);
  m.instrument.alpha_rad = 0.01;
  m.instrument.beta_rad = -0.02;
  m.instrument.gamma_rad = 0.03;
  m.soft_iron << 0.05, 0.01, 0.0, 0.02, -0.03, 0.01, 0.0, 0.01, 0.04;
  m.hard_iron = Vector3(10.0, -5.0, 3.0);
  m.zero_bias = Vector3(0.1, 0.2, -0.3);
  const Matrix3 sn = Vector3(1.1, 0.9, 1.2).asDiagonal() * nonorthogonality_matrix(0.01, -0.02, 0.03);
  const Matrix3 c = sn * (Matrix3::Identity() + m.soft_iron);
  EXPECT_LT((m.distortion_matrix() - c).norm(), 1e-15);
  EXPECT_LT((m.total_offset() - (c * m.hard_iron + m.zero_bias)).norm(), 1e-14);
  // Eq. (1) directly: S N (B + B_hi + C_si (B + B_hi)) + b_s.
  const Vector3 field(20.0, -30.0, 40.0);
  const Vector3 direct = sn * (field + m.hard_iron + m.soft_iron * (field + m.hard_iron)) + m.zero_bias;
  EXPECT_LT((m.measure(field) - direct).norm(), 1e-12);
}

TEST(ErrorModelInstrumentParameters, DecompositionRoundTrips) {
  InstrumentParameters p;
  p.scale_factors = Vector3(1234.0, 987.0, 1500.0);  // raw counts per field unit
  p.alpha_rad = deg_to_rad(1.5);
  p.beta_rad = deg_to_rad(-1.0);
  p.gamma_rad = deg_to_rad(2.0);
  const InstrumentParameters q = decompose_instrument(p.matrix());
  EXPECT_LT((q.scale_factors - p.scale_factors).norm(), 1e-10);
  EXPECT_NEAR(q.alpha_rad, p.alpha_rad, 1e-14);
  EXPECT_NEAR(q.beta_rad, p.beta_rad, 1e-14);
  EXPECT_NEAR(q.gamma_rad, p.gamma_rad, 1e-14);
}

TEST(ErrorModelInstrumentParameters, RefusesWhatIsNotSN) {
  Matrix3 lower = Matrix3::Identity();
  lower(2, 0) = 0.1;
  EXPECT_THROW(decompose_instrument(lower), std::invalid_argument);
  EXPECT_THROW(decompose_instrument(-Matrix3::Identity()), std::invalid_argument);
}

}  // namespace
}  // namespace magbench
