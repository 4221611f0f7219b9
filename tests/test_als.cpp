// The ALS solver (solvers/als.cpp): its estimate of the noise.
#include <gtest/gtest.h>

#include "magbench/simulate/simulator.hpp"
#include "magbench/solvers/registry.hpp"
#include "tests/solver_support.hpp"

namespace magbench {
namespace {

TEST(Als, EstimatesTheNoise) {
  json doc = scenario_doc(FitKind::kFull, 50.0, {{"samples", 5000}});
  doc["noise"] = {{"sigma", 0.5}};
  const Recording rec = record(doc);
  const SolverSummary<3> s = find_solver("als").solve(rec.raw, with_field(50.0, FitKind::kFull));
  ASSERT_TRUE(s.converged());
  ASSERT_FALSE(s.diagnostics.empty());
  EXPECT_EQ(s.diagnostics[0].first, "noise_sigma");
  // sd of a variance estimate from 3N residuals is about sqrt(2/(3N)): 1.2 %; allow 5 of them.
  EXPECT_NEAR(s.diagnostics[0].second, 0.5, 0.5 * 0.06);
}

}  // namespace
}  // namespace magbench
