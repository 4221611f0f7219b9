// The ellipsoid solver (solvers/ellipsoid.cpp): Li's variant and its search over k.
#include <gtest/gtest.h>

#include "magbench/simulate/simulator.hpp"
#include "magbench/solvers/registry.hpp"
#include "tests/solver_support.hpp"

namespace magbench {
namespace {

TEST(Ellipsoid, LiSearchOverKLiftsTheAxisRatioLimit) {
  // Axis ratio 3, beyond what k = 4 can represent.
  json doc = {{"field", {{"magnitude", 1.0}}},
              {"sensor", {{"scale_factors", {700.0, 1100.0, 2100.0}}, {"zero_bias", {6000, 250, 3500}}}},
              {"sampling", {{"samples", 500}}}};
  const Recording rec = record(doc);
  const Solver& solver = find_solver("ellipsoid");
  const SolverSummary<3> fixed =
      solver.solve(rec.raw, with_field(1.0, FitKind::kFull, {"variant=li", "li_search=off"}));
  const SolverSummary<3> searched = solver.solve(rec.raw, with_field(1.0, FitKind::kFull, {"variant=li"}));
  ASSERT_TRUE(searched.converged()) << searched.BriefReport();
  EXPECT_LT(relative_metric_error(searched.calibration.metric(), rec.truth.calibration().metric()), 1e-9);
  ASSERT_TRUE(fixed.converged());
  EXPECT_GT(relative_metric_error(fixed.calibration.metric(), rec.truth.calibration().metric()), 1e-3);
}

}  // namespace
}  // namespace magbench
