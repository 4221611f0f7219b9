// The Cramer-Rao bound (models/cramer_rao.cpp): the closed form for an ideal sensor, and no bound for planar data.
#include <gtest/gtest.h>

#include "magbench/models/cramer_rao.hpp"
#include "magbench/simulate/simulator.hpp"
#include "tests/solver_support.hpp"

namespace magbench {
namespace {

TEST(CramerRao, MatchesTheClosedFormForAnIdealSensor) {
  const Recording rec = record({{"sampling", {{"samples", 20000}}}, {"sensor", {{"hard_iron", {3, 4, 5}}}}});
  const double sigma = 0.05;
  const CramerRaoBound bound = cramer_rao_bound(rec.truth.calibration(), rec.raw, sigma);
  ASSERT_TRUE(bound.valid);
  // Var(o_j) >= 3 sigma^2 / N for C = I and uniform directions.
  for (int j = 0; j < 3; ++j) EXPECT_NEAR(bound.covariance(6 + j, 6 + j) / (3.0 * sigma * sigma / 20000), 1.0, 0.05);
  const Recording planar = record({{"sampling", {{"pattern", "planar"}, {"samples", 500}}}});
  EXPECT_FALSE(cramer_rao_bound(planar.truth.calibration(), planar.raw, sigma).valid);
}

}  // namespace
}  // namespace magbench
