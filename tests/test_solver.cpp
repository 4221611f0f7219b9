// What solvers/solver.cpp checks before any solver runs (check_samples and Solver::solve): non-finite,
// too few and degenerate samples, a fit kind the solver lacks and a bad reference field are refused with a
// message that says what to do. Shown through the sphere solver, the simplest that runs the checks.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <ostream>

#include "magbench/simulate/simulator.hpp"
#include "magbench/solvers/registry.hpp"
#include "tests/solver_support.hpp"

namespace magbench {
namespace {

struct Refusal {
  std::string name;
  std::function<Samples<3>()> samples;
  std::string message;
};
// gtest prints a parameter with this, rather than as the bytes of the struct.
void PrintTo(const Refusal& r, std::ostream* os) { *os << r.name; }

class SolverInputChecks : public ::testing::TestWithParam<Refusal> {};

TEST_P(SolverInputChecks, RefuseWithAMessageThatSaysWhatToDo) {
  const Refusal& r = GetParam();
  const SolverSummary<3> s = find_solver("sphere").solve(r.samples(), SolverOptions{});
  EXPECT_EQ(s.status, SolverStatus::kInvalidInput);
  EXPECT_TRUE(contains(s.message, r.message)) << s.message;
}

Samples<3> uniform(int n) { return record({{"sampling", {{"samples", n}}}}).raw; }

INSTANTIATE_TEST_SUITE_P(
    Degenerate, SolverInputChecks,
    ::testing::Values(
        Refusal{"NonFinite",
                [] {
                  Samples<3> y = uniform(50);
                  y(1, 7) = std::nan("");
                  return y;
                },
                "sample 8 has a non-finite y value"},
        Refusal{"Infinite",
                [] {
                  Samples<3> y = uniform(50);
                  y(2, 0) = HUGE_VAL;
                  return y;
                },
                "sample 1 has a non-finite z value"},
        Refusal{"TooFew", [] { return uniform(3); }, "3 samples are too few for a eye fit, which has 4 unknowns"},
        Refusal{"Plane",
                [] {
                  // A level turn: the horizontal channels circle, the vertical one is constant.
                  return record({{"sampling", {{"pattern", "planar"}, {"samples", 200}}}}).raw;
                },
                "samples span a plane"},
        Refusal{"Line",
                [] {
                  Samples<3> y(3, 100);
                  for (int i = 0; i < 100; ++i) y.col(i) = Vector3(1, 2, 3) * (i - 50.0) + Vector3(5, 5, 5);
                  return y;
                },
                "samples lie along a line"},
        Refusal{"Point",
                [] {
                  Samples<3> y(3, 100);
                  y.colwise() = Vector3(30.0, -20.0, 10.0);
                  return y;
                },
                "all samples are the same point"},
        Refusal{"Zeros", [] { return Samples<3>(Samples<3>::Zero(3, 100)); }, "all samples are the same point"},
        // Beyond what any magnetometer reports, where fourth powers leave the exponent range.
        Refusal{"Huge", [] { return Samples<3>(uniform(50) * 1e200); }, "readings reach"},
        Refusal{"Tiny", [] { return Samples<3>(uniform(50) * 1e-80); }, "the samples spread over only"}),
    [](const ::testing::TestParamInfo<Refusal>& info) { return info.param.name; });

TEST(SolverInputChecks, PlanarLineIsRefused) {
  Samples<2> y(2, 50);
  for (int i = 0; i < 50; ++i) y.col(i) = Vector<2>(1.0, -1.0) * i;
  const SolverSummary<2> s = find_solver("sphere").solve(y, SolverOptions{});
  EXPECT_EQ(s.status, SolverStatus::kInvalidInput);
  EXPECT_TRUE(contains(s.message, "samples lie along a line"));
}

TEST(SolverInputChecks, UnsupportedFitKindAndBadFieldAreRefused) {
  SolverOptions options;
  options.fit_kind = FitKind::kFull;
  SolverSummary<3> s = find_solver("sphere").solve(uniform(100), options);
  EXPECT_EQ(s.status, SolverStatus::kInvalidInput);
  EXPECT_TRUE(contains(s.message, "does not fit 'full'; it fits: eye"));
  options = SolverOptions{};
  options.field_norm = -1.0;
  s = find_solver("sphere").solve(uniform(100), options);
  EXPECT_EQ(s.status, SolverStatus::kInvalidInput);
  EXPECT_TRUE(contains(s.message, "reference field must be a positive number"));
}

}  // namespace
}  // namespace magbench
