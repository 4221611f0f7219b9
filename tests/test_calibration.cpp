#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

#include "magbench/models/calibration.hpp"

namespace magbench {
namespace {

Calibration<3> skewed_calibration() {
  Calibration<3> c;
  const Matrix3 rotation = Eigen::AngleAxisd(0.7, Vector3(1.0, -2.0, 0.5).normalized()).toRotationMatrix();
  Matrix3 w;
  w << 1.2, 0.1, -0.05, 0.0, 0.8, 0.2, 0.0, 0.0, 1.1;
  c.compensation_matrix = rotation * w;
  c.offset = Vector3(3.0, -1.0, 2.0);
  c.field_norm = 50.0;
  return c;
}

TEST(Calibration, AppliesTheOneConvention) {
  const Calibration<3> c = skewed_calibration();
  const Vector3 raw(10.0, 20.0, -5.0);
  EXPECT_LT((c.apply(raw) - c.compensation_matrix * (raw - c.offset)).norm(), 1e-15);
}

TEST(Calibration, CanonicalFormsKeepTheMetricAndHaveTheirShape) {
  const Calibration<3> c = skewed_calibration();
  const Calibration<3> sym = to_canonical(c, CanonicalForm::kSymmetric);
  const Calibration<3> upper = to_canonical(c, CanonicalForm::kUpperTriangular);
  EXPECT_LT((sym.metric() - c.metric()).norm(), 1e-13);
  EXPECT_LT((upper.metric() - c.metric()).norm(), 1e-13);
  EXPECT_LT((sym.compensation_matrix - sym.compensation_matrix.transpose()).norm(), 1e-14);
  EXPECT_GT(Eigen::SelfAdjointEigenSolver<Matrix3>(sym.compensation_matrix).eigenvalues().minCoeff(), 0.0);
  EXPECT_EQ(upper.compensation_matrix(1, 0), 0.0);
  EXPECT_EQ(upper.compensation_matrix(2, 0), 0.0);
  EXPECT_EQ(upper.compensation_matrix(2, 1), 0.0);
  EXPECT_GT(upper.compensation_matrix.diagonal().minCoeff(), 0.0);
  // Forms differ only by a rotation: corrected magnitudes agree.
  const Vector3 raw(30.0, -12.0, 44.0);
  EXPECT_NEAR(sym.apply(raw).norm(), c.apply(raw).norm(), 1e-12);
  EXPECT_NEAR(upper.apply(raw).norm(), c.apply(raw).norm(), 1e-12);
  // Round trip between the forms.
  const Calibration<3> back =
      to_canonical(to_canonical(sym, CanonicalForm::kUpperTriangular), CanonicalForm::kSymmetric);
  EXPECT_LT((back.compensation_matrix - sym.compensation_matrix).norm(), 1e-13);
}

TEST(Calibration, UpperFormInvertsToTheDistortion) {
  // For C upper triangular, W = C^{-1} is the Cholesky factor of its own metric.
  Matrix3 c;
  c << 1.1, 0.05, -0.02, 0.0, 0.9, 0.03, 0.0, 0.0, 1.05;
  const Calibration<3> truth = calibration_from_distortion(c, Vector3::Zero(), 1.0);
  const Matrix3 w = compensation_from_metric<3>(truth.metric(), CanonicalForm::kUpperTriangular);
  EXPECT_LT((w * c - Matrix3::Identity()).norm(), 1e-14);
}

TEST(Calibration, PlanarCanonicalForms) {
  Calibration<2> c;
  c.compensation_matrix << 0.0, 1.3, -0.9, 0.2;
  const Calibration<2> upper = to_canonical(c, CanonicalForm::kUpperTriangular);
  EXPECT_EQ(upper.compensation_matrix(1, 0), 0.0);
  EXPECT_LT((upper.metric() - c.metric()).norm(), 1e-14);
}

TEST(Calibration, RefusesNonPositiveDefiniteMetric) {
  Matrix3 indefinite = Matrix3::Identity();
  indefinite(2, 2) = -1.0;
  EXPECT_THROW(compensation_from_metric<3>(indefinite, CanonicalForm::kSymmetric), std::invalid_argument);
  EXPECT_THROW(compensation_from_metric<3>(indefinite, CanonicalForm::kUpperTriangular), std::invalid_argument);
  EXPECT_THROW(calibration_from_distortion(Matrix3::Zero(), Vector3::Zero(), 1.0), std::invalid_argument);
}

}  // namespace
}  // namespace magbench
