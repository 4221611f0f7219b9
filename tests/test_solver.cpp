// solvers/solver.cpp: what it checks before any solver runs (check_samples and Solver::solve: non-finite,
// too few and degenerate samples, a fit kind the solver lacks and a bad reference field are refused with a
// message that says what to do; shown through the sphere solver, the simplest that runs the checks), the form
// Solver::solve returns W in (SolverOptions::canonical_form) and the summary's FullReport.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <functional>
#include <optional>
#include <ostream>
#include <string>

#include "magbench/models/calibration.hpp"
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

const Recording& noisy_uniform_recording() {
  static const Recording rec = [] {
    json doc = scenario_doc(FitKind::kFull, kField, {{"pattern", "uniform"}, {"samples", 600}});
    doc["noise"] = {{"sigma", 0.05}};
    doc["seed"] = 11;
    return record(doc);
  }();
  return rec;
}

SolverOptions in_form(std::optional<CanonicalForm> form) {
  SolverOptions options = with_field(kField, FitKind::kFull);
  options.canonical_form = form;
  return options;
}

bool is_upper_triangular(const Matrix3& w) {
  return w(1, 0) == 0.0 && w(2, 0) == 0.0 && w(2, 1) == 0.0 && (w.diagonal().array() > 0.0).all();
}

// Every solver, whatever form it computes W in, returns the requested one: by default the symmetric one, as
// `calibrate` writes it, bit for bit to_canonical of W as solved (so the CLI's bytes did not move).
TEST(SolverCanonicalForm, EverySolverReturnsTheRequestedForm) {
  const Recording& rec = noisy_uniform_recording();
  for (const char* name : {"sphere", "merayo", "ellipsoid", "als", "iterative", "twostep", "ceres", "ml"}) {
    SCOPED_TRACE(name);
    const Solver& solver = find_solver(name);
    SolverOptions options = in_form(CanonicalForm::kSymmetric);
    if (solver.fit_kinds().front() != FitKind::kFull) options.fit_kind.reset();
    const SolverSummary<3> solved = solver.solve(rec.raw, [&] {
      SolverOptions o = options;
      o.canonical_form.reset();
      return o;
    }());
    ASSERT_TRUE(solved.converged()) << solved.message;
    EXPECT_FALSE(solved.canonical_form.has_value());

    const SolverSummary<3> defaulted = solver.solve(rec.raw, [&] {
      SolverOptions o = options;
      o.canonical_form = SolverOptions{}.canonical_form;
      return o;
    }());
    ASSERT_EQ(defaulted.canonical_form, std::optional(CanonicalForm::kSymmetric));
    const Matrix3 symmetric = defaulted.calibration.compensation_matrix;
    EXPECT_EQ(symmetric, to_canonical(solved.calibration, CanonicalForm::kSymmetric).compensation_matrix);
    EXPECT_LE((symmetric - symmetric.transpose()).norm(), 1e-14 * symmetric.norm());
    EXPECT_EQ(defaulted.calibration.offset, solved.calibration.offset);
    EXPECT_EQ(defaulted.calibration.field_norm, solved.calibration.field_norm);

    options.canonical_form = CanonicalForm::kUpperTriangular;
    const SolverSummary<3> upper = solver.solve(rec.raw, options);
    ASSERT_EQ(upper.canonical_form, std::optional(CanonicalForm::kUpperTriangular));
    EXPECT_TRUE(is_upper_triangular(upper.calibration.compensation_matrix)) << upper.calibration.compensation_matrix;
    EXPECT_LE((upper.calibration.metric() - solved.calibration.metric()).norm(),
              1e-12 * solved.calibration.metric().norm());
  }
}

// solve_moments applies the form too: the streaming answer is the batch answer, form included.
TEST(SolverCanonicalForm, SolveMomentsReturnsTheRequestedForm) {
  const Recording& rec = noisy_uniform_recording();
  const Solver& solver = find_solver("als");
  const SolverOptions options = in_form(CanonicalForm::kUpperTriangular);
  Moments<3> moments;
  ASSERT_EQ(check_samples<3>(rec.raw, FitKind::kFull, options.degeneracy_ratio, moments), "");
  const SolverSummary<3> streamed = solver.solve_moments(moments, rec.raw.cols(), options);
  const SolverSummary<3> batch = solver.solve(rec.raw, options);
  ASSERT_TRUE(streamed.converged()) << streamed.message;
  EXPECT_EQ(streamed.canonical_form, std::optional(CanonicalForm::kUpperTriangular));
  EXPECT_EQ(streamed.calibration.compensation_matrix, batch.calibration.compensation_matrix);
}

// A planar fit in the upper form: W's lower entry zero.
TEST(SolverCanonicalForm, PlanarFitsTakeTheFormToo) {
  json doc = scenario_doc(FitKind::kFull, kField, {{"pattern", "planar"}, {"samples", 300}});
  const Samples<3> raw3 = record(doc).raw;
  const Samples<2> raw = raw3.topRows<2>();
  SolverOptions options;
  options.field_norm = kField;
  options.canonical_form = CanonicalForm::kUpperTriangular;
  const SolverSummary<2> s = find_solver("ellipsoid").solve(raw, options);
  ASSERT_TRUE(s.converged()) << s.message;
  EXPECT_EQ(s.canonical_form, std::optional(CanonicalForm::kUpperTriangular));
  EXPECT_EQ(s.calibration.compensation_matrix(1, 0), 0.0);
}

// A refused input has no calibration, so no form.
TEST(SolverCanonicalForm, RefusedInputHasNoForm) {
  const Samples<3> two = Samples<3>::Random(3, 2);
  const SolverSummary<3> s = find_solver("als").solve(two, SolverOptions{});
  EXPECT_EQ(s.status, SolverStatus::kInvalidInput);
  EXPECT_FALSE(s.canonical_form.has_value());
}

// FullReport holds everything the summary does: each item's value is in it, at the precision of the JSON
// output for the calibration.
TEST(SolverFullReport, HoldsTheCalibrationRefinementAndUncertainty) {
  const SolverSummary<3> s =
      find_solver("ceres").solve(noisy_uniform_recording().raw, in_form(CanonicalForm::kSymmetric));
  ASSERT_TRUE(s.converged()) << s.message;
  ASSERT_TRUE(s.refinement && s.uncertainty);
  const std::string report = s.FullReport();
  for (const std::string& part :
       {std::string("converged"), std::string("full"), std::to_string(s.samples), std::string("symmetric"),
        fmt::format("{:.17g}", s.calibration.field_norm), fmt::format("{:.17g}", s.calibration.offset(2)),
        fmt::format("{:.17g}", s.calibration.compensation_matrix(1, 2)), s.refinement->initialisation,
        s.refinement->termination, s.refinement->brief_report, fmt::format("{:.6g}", s.uncertainty->residual_sigma),
        fmt::format("{:.17g}", s.uncertainty->offset(0))}) {
    EXPECT_NE(report.find(part), std::string::npos) << "missing '" << part << "' in\n" << report;
  }
  EXPECT_NE(report.find(s.BriefReport().substr(0, 9)), std::string::npos);  // "converged"
  // One line per item: more lines than the brief report's one.
  EXPECT_GE(std::count(report.begin(), report.end(), '\n'), 15);
}

TEST(SolverFullReport, HoldsTheHistoryAndDiagnostics) {
  const Recording& rec = noisy_uniform_recording();
  const SolverSummary<3> iterative = find_solver("iterative").solve(rec.raw, in_form(CanonicalForm::kSymmetric));
  ASSERT_TRUE(iterative.converged()) << iterative.message;
  ASSERT_FALSE(iterative.history.empty());
  const std::string report = iterative.FullReport();
  EXPECT_NE(report.find(fmt::format("{} records", iterative.history.size())), std::string::npos) << report;
  EXPECT_NE(report.find(fmt::format("{:.6g}", iterative.history.back().increment_norm)), std::string::npos) << report;
  EXPECT_NE(report.find(std::to_string(iterative.iterations)), std::string::npos) << report;

  const SolverSummary<3> als = find_solver("als").solve(rec.raw, in_form(std::nullopt));
  ASSERT_TRUE(als.converged()) << als.message;
  ASSERT_FALSE(als.diagnostics.empty());
  const std::string als_report = als.FullReport();
  EXPECT_NE(als_report.find("as solved"), std::string::npos) << als_report;
  for (const auto& [key, value] : als.diagnostics) {
    EXPECT_NE(als_report.find(key), std::string::npos) << als_report;
    EXPECT_NE(als_report.find(fmt::format("{:.17g}", value)), std::string::npos) << als_report;
  }
}

TEST(SolverFullReport, HoldsTheFirmwareValuesAndAFailuresMessage) {
  SolverOptions options = in_form(CanonicalForm::kSymmetric);
  options.fit_kind.reset();
  options.data_units = "uT";
  const SolverSummary<3> s = find_solver("ardupilot").solve(noisy_uniform_recording().raw, options);
  ASSERT_TRUE(s.firmware.has_value()) << s.message;
  const std::string report = s.FullReport();
  EXPECT_NE(report.find(s.firmware->firmware), std::string::npos) << report;
  for (const auto& [key, value] : s.firmware->values) EXPECT_NE(report.find(key), std::string::npos) << report;
  for (const auto& [key, count] : s.firmware->counts) {
    EXPECT_NE(report.find(fmt::format("{} ", key)), std::string::npos) << report;
    EXPECT_NE(report.find(std::to_string(count)), std::string::npos) << report;
  }

  const Samples<3> two = Samples<3>::Zero(3, 2);
  const SolverSummary<3> refused = find_solver("als").solve(two, SolverOptions{});
  ASSERT_FALSE(refused.message.empty());
  EXPECT_NE(refused.FullReport().find(refused.message), std::string::npos);
  EXPECT_NE(refused.FullReport().find("invalid_input"), std::string::npos);
}

}  // namespace
}  // namespace magbench
