// The sphere solver (solvers/sphere.cpp): the hard-iron-only fit, exact on noise-free data in any unit,
// efficient at the noise bound, its planar circle and its scaling to the reference field.
#include <gtest/gtest.h>

#include <Eigen/LU>
#include <cmath>

#include "magbench/simulate/simulator.hpp"
#include "magbench/solvers/registry.hpp"
#include "tests/solver_support.hpp"

namespace magbench {
namespace {

// Noise-free hard iron in arbitrary units, including raw counts with a hard iron 10x the field.
class SphereRecovers : public ::testing::TestWithParam<std::tuple<double, double>> {};

TEST_P(SphereRecovers, NoiseFreeOffsetToTheLastDigits) {
  const auto [field, hard_iron_ratio] = GetParam();
  const Vector3 hard_iron = hard_iron_ratio * field * Vector3(0.6, -0.48, 0.64);
  const Recording rec = record({{"field", {{"magnitude", field}}},
                                {"sensor", {{"hard_iron", {hard_iron(0), hard_iron(1), hard_iron(2)}}}},
                                {"sampling", {{"samples", 500}}}});
  const SolverSummary<3> s = find_solver("sphere").solve(rec.raw, SolverOptions{});
  ASSERT_TRUE(s.converged()) << s.BriefReport();
  EXPECT_LT((s.calibration.offset - rec.truth.offset).norm(), 1e-9 * field);
  EXPECT_NEAR(s.calibration.field_norm, field, 1e-9 * field);
  EXPECT_NEAR(s.calibration.compensation_matrix.determinant(), 1.0, 1e-12);
  EXPECT_LT(s.calibration.residual_rms(rec.raw), 1e-9 * field);
}

INSTANTIATE_TEST_SUITE_P(Units, SphereRecovers,
                         ::testing::Combine(::testing::Values(0.5, 500.0, 50000.0), ::testing::Values(0.3, 10.0)));

TEST(Sphere, RawCountsOfOrderTenThousand) {
  // 1500 counts per field unit and an offset of 1e4 counts, as a cheap sensor reports.
  const Recording rec =
      record({{"field", {{"magnitude", 1.0}}},
              {"sensor", {{"scale_factors", {1500, 1500, 1500}}, {"zero_bias", {12000, -8000, 9000}}}},
              {"sampling", {{"samples", 300}}}});
  SolverOptions options;
  options.field_norm = 1.0;
  const SolverSummary<3> s = find_solver("sphere").solve(rec.raw, options);
  ASSERT_TRUE(s.converged());
  EXPECT_LT((s.calibration.offset - rec.truth.offset).norm(), 1e-9 * 1500);
  EXPECT_NEAR(s.calibration.field_norm, 1.0, 0.0);
  EXPECT_NEAR(s.calibration.compensation_matrix(0, 0), 1.0 / 1500, 1e-9 / 1500);
}

TEST(Sphere, OffsetErrorMatchesTheNoiseBound) {
  // For C = I and uniform directions, RMS |offset error| >= 3 sigma / sqrt(N) (docs/algorithms.md (A.49));
  // the sphere fit is efficient there. 200 trials: the RMS is known to about 3 %.
  const int n = 1000, trials = 200;
  const double field = 50.0, sigma = 0.05;
  double sum_sq = 0.0;
  for (int t = 0; t < trials; ++t) {
    const Recording rec = record({{"seed", 100 + t},
                                  {"field", {{"magnitude", field}}},
                                  {"sensor", {{"hard_iron", {10, -20, 5}}}},
                                  {"noise", {{"sigma", sigma}}},
                                  {"sampling", {{"samples", n}}}});
    const SolverSummary<3> s = find_solver("sphere").solve(rec.raw, SolverOptions{});
    ASSERT_TRUE(s.converged());
    sum_sq += (s.calibration.offset - rec.truth.offset).squaredNorm();
  }
  const double bound = 3.0 * sigma / std::sqrt(n);
  EXPECT_NEAR(std::sqrt(sum_sq / trials) / bound, 1.0, 0.10);
}

TEST(Sphere, PlanarCircleFit) {
  const Recording rec = record({{"field", {{"vector", {20.0, 0.0, 45.0}}}},
                                {"sensor", {{"hard_iron", {7, -4, 3}}}},
                                {"sampling", {{"pattern", "planar"}, {"samples", 100}}}});
  SolverOptions options;
  options.field_norm = 20.0;
  const SolverSummary<2> s = find_solver("sphere").solve(Samples<2>(rec.raw.topRows<2>()), options);
  ASSERT_TRUE(s.converged()) << s.BriefReport();
  const Calibration<2> truth = rec.truth.planar_calibration();
  EXPECT_LT((s.calibration.offset - truth.offset).norm(), 1e-9 * 20.0);
  EXPECT_NEAR(s.calibration.field_norm, 20.0, 0.0);
  EXPECT_LT((s.calibration.compensation_matrix - Matrix<2>::Identity()).norm(), 1e-9);
}

TEST(Sphere, ScalesToTheReferenceField) {
  const Recording rec = record({{"field", {{"magnitude", 50.0}}}, {"sampling", {{"samples", 200}}}});
  SolverOptions options;
  options.field_norm = 0.5;  // the user's unit: gauss instead of microtesla
  const SolverSummary<3> s = find_solver("sphere").solve(rec.raw, options);
  ASSERT_TRUE(s.converged());
  EXPECT_EQ(s.calibration.field_norm, 0.5);
  EXPECT_NEAR(s.calibration.apply(rec.raw.col(0)).norm(), 0.5, 1e-12);
}

}  // namespace
}  // namespace magbench
