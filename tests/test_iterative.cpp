// The iterative solver (solvers/iterative.cpp): its moment space against the sample-space oracle, its
// convergence on noise-free data, the centre step a large hard iron needs, and the failures it reports.
#include <gtest/gtest.h>

#include "magbench/simulate/simulator.hpp"
#include "magbench/solvers/registry.hpp"
#include "tests/solver_support.hpp"

namespace magbench {
namespace {

TEST(Iterative, MomentSpaceMatchesTheSampleSpaceOracle) {
  json doc = scenario_doc(FitKind::kFull, 50.0, {{"samples", 500}});
  doc["noise"] = {{"sigma", 0.5}};
  const Recording rec = record(doc);
  const Solver& solver = find_solver("iterative");
  for (const FitKind kind : solver.fit_kinds()) {
    for (const char* update : {"update=consistent", "update=literal"}) {
      const SolverSummary<3> m = solver.solve(rec.raw, with_field(50.0, kind, {update}));
      const SolverSummary<3> s = solver.solve(rec.raw, with_field(50.0, kind, {update, "space=samples"}));
      ASSERT_TRUE(m.converged() && s.converged()) << m.BriefReport() << " / " << s.BriefReport();
      EXPECT_EQ(m.iterations, s.iterations);
      EXPECT_LT((m.calibration.offset - s.calibration.offset).norm(), 1e-10 * 50.0);
      EXPECT_LT((m.calibration.compensation_matrix - s.calibration.compensation_matrix).norm(), 1e-10);
    }
  }
}

TEST(Iterative, ConvergesInTwoUpdatesAndACheckOnNoiseFreeData) {
  const Recording rec = record(scenario_doc(FitKind::kFull, 50.0, {{"samples", 300}}));
  const SolverSummary<3> s = find_solver("iterative").solve(rec.raw, with_field(50.0, FitKind::kFull));
  ASSERT_TRUE(s.converged());
  // docs/algorithms.md#iterative: the first update fixes the centre exactly, the second the scale, the third is I.
  ASSERT_EQ(s.history.size(), 3u);
  EXPECT_LT(s.history[2].increment_norm, 1e-10);
  EXPECT_GT(s.history[0].increment_norm, 1e-3);
}

TEST(Iterative, HardIronBeyondTheFieldNeedsTheCentreStep) {
  json doc = scenario_doc(FitKind::kFull, 50.0, {{"samples", 300}});
  doc["sensor"]["hard_iron"] = {80.0, -60.0, 40.0};  // |B_hi| = 2.1 |B|
  const Recording rec = record(doc);
  const Solver& solver = find_solver("iterative");
  const SolverSummary<3> strict = solver.solve(rec.raw, with_field(50.0, FitKind::kFull, {"strict=on"}));
  EXPECT_EQ(strict.status, SolverStatus::kNumericalFailure);
  EXPECT_TRUE(contains(strict.message, "not positive definite")) << strict.message;
  EXPECT_TRUE(contains(strict.message, "hard iron exceeds the field"));
  const SolverSummary<3> robust = solver.solve(rec.raw, with_field(50.0, FitKind::kFull));
  ASSERT_TRUE(robust.converged()) << robust.BriefReport();
  EXPECT_LT(relative_offset_error(robust.calibration, rec.truth), 1e-9);
}

TEST(Iterative, ReportsNonConvergenceAndTheStreamWindowJitters) {
  json doc = scenario_doc(FitKind::kFull, 50.0, {{"samples", 1000}});
  doc["noise"] = {{"sigma", 0.5}};
  const Recording rec = record(doc);
  const Solver& solver = find_solver("iterative");
  const SolverSummary<3> capped = solver.solve(rec.raw, with_field(50.0, FitKind::kFull, {"max_iterations=1"}));
  EXPECT_EQ(capped.status, SolverStatus::kNoConvergence);
  EXPECT_TRUE(contains(capped.message, "no convergence")) << capped.message;
  EXPECT_EQ(capped.history.size(), 1u);
  // A new window of q = 50 samples each iteration re-fits from 50 samples: at 1 % noise it never settles
  // to 1e-3 (docs/algorithms.md#iterative, window=stream).
  const SolverSummary<3> stream = solver.solve(
      rec.raw,
      with_field(50.0, FitKind::kFull, {"window=stream", "window_size=50", "tolerance=1e-3", "max_iterations=100"}));
  EXPECT_NE(stream.status, SolverStatus::kConverged) << stream.BriefReport();
  // The literal eq. (7) update in raw counts stalls (docs/algorithms.md#iterative).
  json raw_counts = scenario_doc(FitKind::kFull, 1.0, {{"samples", 300}}, 1000.0);
  raw_counts["noise"] = {{"sigma", 5.0}};
  const Recording counts = record(raw_counts);
  const SolverSummary<3> literal = solver.solve(counts.raw, with_field(1.0, FitKind::kFull, {"update=literal"}));
  EXPECT_EQ(literal.status, SolverStatus::kNoConvergence) << literal.BriefReport();
  const SolverSummary<3> consistent = solver.solve(counts.raw, with_field(1.0, FitKind::kFull));
  EXPECT_TRUE(consistent.converged());
}

}  // namespace
}  // namespace magbench
