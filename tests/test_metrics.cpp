#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>

#include "magbench/models/metrics.hpp"
#include "magbench/simulate/random.hpp"

namespace magbench {
namespace {

Truth example_truth() {
  Truth t;
  t.distortion_matrix << 1.1, 0.05, -0.03, 0.02, 0.92, 0.04, -0.01, 0.03, 1.04;
  t.offset = Vector3(12.0, -8.0, 20.0);
  t.field_vector = 50.0 * Vector3(std::cos(deg_to_rad(60.0)), 0.0, std::sin(deg_to_rad(60.0)));
  return t;
}

Matrix3 random_rotation(Random& rng) {
  return Eigen::AngleAxisd(rng.uniform(0.0, kPi), rng.unit_vector()).toRotationMatrix();
}

void expect_same_metrics(const ErrorMetrics& a, const ErrorMetrics& b, double tol) {
  EXPECT_NEAR(a.offset_error, b.offset_error, tol);
  EXPECT_NEAR(a.offset_error_relative, b.offset_error_relative, tol);
  EXPECT_NEAR(a.shape_error, b.shape_error, tol);
  EXPECT_NEAR(a.gain_error, b.gain_error, tol);
  EXPECT_NEAR(a.magnitude_rms_error, b.magnitude_rms_error, tol);
  EXPECT_NEAR(a.heading_rms_error_deg, b.heading_rms_error_deg, tol);
  EXPECT_NEAR(a.heading_max_error_deg, b.heading_max_error_deg, tol);
}

TEST(Metrics, TruthScoresZero) {
  const Truth truth = example_truth();
  const ErrorMetrics m = evaluate_calibration(truth.calibration(), truth);
  expect_same_metrics(m, ErrorMetrics{}, 1e-12);
  const ErrorMetrics planar = evaluate_calibration(truth.planar_calibration(), truth);
  expect_same_metrics(planar, ErrorMetrics{}, 1e-11);
}

TEST(Metrics, InvariantToTheUnobservableRotation) {
  const Truth truth = example_truth();
  Calibration<3> estimate = truth.calibration();
  estimate.offset += Vector3(0.1, -0.2, 0.05);
  estimate.compensation_matrix(0, 1) += 0.01;
  estimate.compensation_matrix(2, 2) *= 1.02;
  const ErrorMetrics reference = evaluate_calibration(estimate, truth);
  EXPECT_GT(reference.heading_rms_error_deg, 0.01);
  Random rng(42);
  for (int k = 0; k < 20; ++k) {
    Calibration<3> rotated = estimate;
    rotated.compensation_matrix = random_rotation(rng) * estimate.compensation_matrix;
    expect_same_metrics(evaluate_calibration(rotated, truth), reference, 1e-9);
  }
}

TEST(Metrics, OffsetErrorIsTheDistance) {
  const Truth truth = example_truth();
  Calibration<3> estimate = truth.calibration();
  estimate.offset += Vector3(0.3, 0.0, -0.4);
  const ErrorMetrics m = evaluate_calibration(estimate, truth);
  EXPECT_NEAR(m.offset_error, 0.5, 1e-12);
  const double raw_radius = 50.0 * std::cbrt(truth.distortion_matrix.determinant());
  EXPECT_NEAR(m.offset_error_relative, 0.5 / raw_radius, 1e-12);
  EXPECT_NEAR(m.shape_error, 0.0, 1e-12);
}

TEST(Metrics, GainErrorSeesScaleAndShapeErrorDoesNot) {
  const Truth truth = example_truth();
  Calibration<3> estimate = truth.calibration();
  estimate.compensation_matrix *= 1.01;  // corrected magnitudes 1 % too large
  const ErrorMetrics m = evaluate_calibration(estimate, truth);
  EXPECT_NEAR(m.gain_error, 0.01, 1e-12);
  EXPECT_NEAR(m.shape_error, 0.0, 1e-12);
  EXPECT_NEAR(m.magnitude_rms_error, 0.5, 1e-9);
  EXPECT_NEAR(m.heading_rms_error_deg, 0.0, 1e-9);
}

TEST(Metrics, FitWithoutReferenceIsScoredInItsOwnUnits) {
  // A unit-determinant W with the fitted radius as its field is the truth, up to the unit choice.
  const Truth truth = example_truth();
  Calibration<3> estimate = truth.calibration();
  const double det = estimate.compensation_matrix.determinant();
  estimate.compensation_matrix /= std::cbrt(det);
  estimate.field_norm /= std::cbrt(det);
  expect_same_metrics(evaluate_calibration(estimate, truth), ErrorMetrics{}, 1e-11);
}

TEST(Metrics, PlanarInvariantToRotation) {
  const Truth truth = example_truth();
  Calibration<2> estimate = truth.planar_calibration();
  estimate.offset(0) += 0.2;
  estimate.compensation_matrix(0, 1) += 0.005;
  const ErrorMetrics reference = evaluate_calibration(estimate, truth);
  EXPECT_GT(reference.heading_max_error_deg, 0.1);
  for (double angle : {0.3, 1.7, -2.9}) {
    Calibration<2> rotated = estimate;
    rotated.compensation_matrix = Eigen::Rotation2Dd(angle).toRotationMatrix() * estimate.compensation_matrix;
    expect_same_metrics(evaluate_calibration(rotated, truth), reference, 1e-9);
  }
}

TEST(Metrics, RefusesSingularEstimates) {
  const Truth truth = example_truth();
  Calibration<3> estimate = truth.calibration();
  estimate.compensation_matrix.row(2).setZero();
  EXPECT_THROW(evaluate_calibration(estimate, truth), std::invalid_argument);
}

TEST(Metrics, FibonacciSphereIsUnitAndBalanced) {
  const Samples<3> u = fibonacci_sphere(kMetricTestDirections);
  EXPECT_LT((u.colwise().norm().array() - 1.0).abs().maxCoeff(), 1e-14);
  EXPECT_LT(u.rowwise().mean().norm(), 1e-3);
  EXPECT_LT((u * u.transpose() / u.cols() - Matrix3::Identity() / 3.0).norm(), 1e-3);
}

}  // namespace
}  // namespace magbench
