#include <fmt/format.h>
#include <gtest/gtest.h>

#include <Eigen/LU>
#include <cmath>
#include <functional>
#include <ostream>

#include "magbench/simulate/random.hpp"
#include "magbench/simulate/simulator.hpp"
#include "magbench/solvers/registry.hpp"

namespace magbench {
namespace {

Recording record(const nlohmann::json& doc) { return simulate(scenario_from_json(doc, "test")); }

bool contains(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

TEST(Registry, FindsByNameAndListsTheRestOnAMiss) {
  ASSERT_FALSE(registered_solvers().empty());
  for (const auto& solver : registered_solvers()) {
    EXPECT_EQ(&find_solver(solver->name()), solver.get());
    EXPECT_FALSE(solver->description().empty());
    EXPECT_FALSE(solver->fit_kinds().empty());
  }
  try {
    find_solver("no-such-method");
    FAIL() << "expected an error";
  } catch (const InputError& e) {
    EXPECT_TRUE(contains(e.what(), "no method named 'no-such-method'"));
    EXPECT_TRUE(contains(e.what(), "sphere"));
  }
}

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

struct Refusal {
  std::string name;
  std::function<Samples<3>()> samples;
  std::string message;
};
// gtest prints a parameter with this, rather than as the bytes of the struct.
void PrintTo(const Refusal& r, std::ostream* os) { *os << r.name; }

class InputChecks : public ::testing::TestWithParam<Refusal> {};

TEST_P(InputChecks, RefuseWithAMessageThatSaysWhatToDo) {
  const Refusal& r = GetParam();
  const SolverSummary<3> s = find_solver("sphere").solve(r.samples(), SolverOptions{});
  EXPECT_EQ(s.status, SolverStatus::kInvalidInput);
  EXPECT_TRUE(contains(s.message, r.message)) << s.message;
}

Samples<3> uniform(int n) { return record({{"sampling", {{"samples", n}}}}).raw; }

INSTANTIATE_TEST_SUITE_P(
    Degenerate, InputChecks,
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

TEST(InputChecks, PlanarLineIsRefused) {
  Samples<2> y(2, 50);
  for (int i = 0; i < 50; ++i) y.col(i) = Vector<2>(1.0, -1.0) * i;
  const SolverSummary<2> s = find_solver("sphere").solve(y, SolverOptions{});
  EXPECT_EQ(s.status, SolverStatus::kInvalidInput);
  EXPECT_TRUE(contains(s.message, "samples lie along a line"));
}

TEST(InputChecks, UnsupportedFitKindAndBadFieldAreRefused) {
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

TEST(Options, ParsedAgainstTheDeclaration) {
  const std::vector<OptionSpec> specs = {
      {"update", OptionSpec::Kind::kChoice, "consistent", "offset update", {"consistent", "literal"}, 0, 0, ""},
      {"window", OptionSpec::Kind::kInteger, "10", "window size", {}, 10, 1000, ""},
      {"scale", OptionSpec::Kind::kReal, "1.5", "loss scale", {}, 0, 1e9, "auto"}};
  const OptionValues defaults = OptionValues::parse(specs, {}, "m");
  EXPECT_EQ(defaults.text("update"), "consistent");
  EXPECT_EQ(defaults.integer("window"), 10);
  const OptionValues given = OptionValues::parse(specs, {"update=literal", "window=20", "scale=0.25"}, "m");
  EXPECT_EQ(given.text("update"), "literal");
  EXPECT_EQ(given.integer("window"), 20);
  EXPECT_EQ(given.real("scale"), 0.25);
  EXPECT_TRUE(OptionValues::parse(specs, {"scale=auto"}, "m").is_special("scale", specs[2]));
  const auto message = [&](const std::string& assignment) {
    try {
      OptionValues::parse(specs, {assignment}, "m");
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_TRUE(contains(message("nope=1"), "method 'm' has no option 'nope'; its options: update, window, scale"));
  EXPECT_TRUE(contains(message("update=both"), "expected one of consistent, literal"));
  EXPECT_TRUE(contains(message("window=9"), "a whole number in [10, 1000]"));
  EXPECT_TRUE(contains(message("window=12.5"), "a whole number"));
  EXPECT_TRUE(contains(message("scale=abc"), "a number in [0, 1000000000] or auto"));
  EXPECT_TRUE(contains(message("update"), "expected update=VALUE"));
  EXPECT_TRUE(contains(message("x=1"), "method 'm' has no option 'x'"));
}

// A calibration does not depend on the unit of the readings: tesla (1e-5), microtesla or raw counts of
// a sensitive chip (1e4) give the same W and iterations, and the offset and field in that unit. Noisy
// data, so that an iteration has work to do and a tolerance that is absolute somewhere shows.
TEST(EverySolver, TheAnswerDoesNotDependOnTheUnit) {
  const Recording rec = record({{"seed", 12},
                                {"field", {{"magnitude", 50.0}}},
                                {"sensor", {{"scale_factors", {1.1, 0.93, 1.02}}, {"hard_iron", {30, -12, 8}}}},
                                {"noise", {{"sigma", 0.5}}},
                                {"sampling", {{"samples", 400}}}});
  for (const auto& solver : registered_solvers()) {
    if (solver->working_units() != nullptr) continue;  // a firmware emulation: tests of its own
    const SolverSummary<3> base = solver->solve(rec.raw, SolverOptions{});
    ASSERT_TRUE(base.converged()) << solver->name() << ": " << base.BriefReport();
    for (const double unit : {1e-6, 1e-2, 1e3}) {
      const SolverSummary<3> s = solver->solve(Samples<3>(rec.raw * unit), SolverOptions{});
      const std::string where = fmt::format("{} at unit {:g}", solver->name(), unit);
      ASSERT_TRUE(s.converged()) << where << ": " << s.BriefReport();
      EXPECT_EQ(s.iterations, base.iterations) << where;
      EXPECT_LT((s.calibration.offset / unit - base.calibration.offset).norm(), 1e-9 * 50.0) << where;
      EXPECT_NEAR(s.calibration.field_norm / unit, base.calibration.field_norm, 1e-9 * 50.0) << where;
      EXPECT_LT((s.calibration.metric() - base.calibration.metric()).norm(), 1e-9) << where;
      ASSERT_EQ(s.uncertainty.has_value(), base.uncertainty.has_value()) << where;
      if (!s.uncertainty) continue;
      EXPECT_LT((s.uncertainty->offset / unit - base.uncertainty->offset).norm(),
                1e-9 * base.uncertainty->offset.norm())
          << where;
      EXPECT_LT((s.uncertainty->scale_factors - base.uncertainty->scale_factors).norm(),
                1e-9 * base.uncertainty->scale_factors.norm())
          << where;
      EXPECT_NEAR(s.uncertainty->residual_sigma / unit, base.uncertainty->residual_sigma,
                  1e-9 * base.uncertainty->residual_sigma)
          << where;
    }
    // And over every reference field the solvers accept, at the ends of their range, with the readings in
    // those units too: W scales with the field over the unit, nothing else moves.
    SolverOptions at_50;
    at_50.field_norm = 50.0;
    const SolverSummary<3> given = solver->solve(rec.raw, at_50);
    ASSERT_TRUE(given.converged()) << solver->name() << ": " << given.BriefReport();
    for (const double unit : {1e-6, 1.0, 1e3}) {
      for (const double field : {kSmallestField, kLargestField}) {
        SolverOptions options;
        options.field_norm = field;
        const Samples<3> raw = rec.raw * unit;
        const SolverSummary<3> s = solver->solve(raw, options);
        const std::string where = fmt::format("{} at unit {:g}, field {:g}", solver->name(), unit, field);
        ASSERT_TRUE(s.converged()) << where << ": " << s.BriefReport();
        EXPECT_EQ(s.iterations, given.iterations) << where;
        EXPECT_LT((s.calibration.offset / unit - given.calibration.offset).norm(), 1e-9 * 50.0) << where;
        EXPECT_NEAR(s.calibration.field_norm / field, 1.0, 1e-12) << where;
        const Matrix3 metric = s.calibration.metric() * (unit * unit / (field * field));
        EXPECT_LT((metric - given.calibration.metric() / 2500.0).norm(),
                  1e-9 * given.calibration.metric().norm() / 2500.0)
            << where;
        EXPECT_NEAR(s.calibration.residual_rms(raw) / field, given.calibration.residual_rms(rec.raw) / 50.0, 1e-9)
            << where;
      }
    }
  }
}

}  // namespace
}  // namespace magbench
