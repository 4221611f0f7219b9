// The single-pass and iterative solvers of issue 3: exact recovery, invariance, numerics, failures and
// statistical efficiency. Solvers come from the registry; nothing here lists them.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <cmath>
#include <iostream>

#include "magbench/io/csv.hpp"
#include "magbench/models/cramer_rao.hpp"
#include "magbench/simulate/random.hpp"
#include "magbench/simulate/simulator.hpp"
#include "magbench/solvers/registry.hpp"
#include "tests/solver_support.hpp"

namespace magbench {
namespace {

struct Geometry {
  std::string name;
  json sampling;
};

const std::vector<Geometry> kGeometries = {
    {"sphere", {{"samples", 300}}},
    {"cap60", {{"pattern", "cap"}, {"samples", 300}, {"cap_half_angle_deg", 60.0}}},
};

TEST(LinearSolvers, RecoverNoiseFreeTruthToTheLastDigits) {
  int checked = 0;
  for (const auto& solver : registered_solvers()) {
    if (solver->working_units() != nullptr) continue;  // a firmware emulation: tests of its own
    if (!solver->supports_spatial()) continue;
    for (const FitKind kind : solver->fit_kinds()) {
      for (const auto& geometry : kGeometries) {
        for (const double field : {0.5, 500.0, 50000.0}) {
          const Recording rec = record(scenario_doc(kind, field, geometry.sampling));
          const SolverSummary<3> s = solver->solve(rec.raw, with_field(field, kind));
          const std::string where =
              fmt::format("{} {} {} field {}", solver->name(), fit_kind_name(kind), geometry.name, field);
          ASSERT_TRUE(s.converged()) << where << ": " << s.BriefReport();
          EXPECT_LT(relative_offset_error(s.calibration, rec.truth), 1e-9) << where;
          EXPECT_LT(relative_metric_error(s.calibration.metric(), rec.truth.calibration().metric()), 1e-9) << where;
          EXPECT_NEAR(s.calibration.field_norm, field, 1e-12 * field) << where;
          ++checked;
        }
      }
    }
  }
  EXPECT_GE(checked, 6 * 2 * 3 * 2);
}

TEST(LinearSolvers, PlanarVersionsRecoverTheRing) {
  int checked = 0;
  for (const auto& solver : registered_solvers()) {
    if (solver->working_units() != nullptr) continue;  // a firmware emulation: tests of its own
    if (!solver->supports_planar()) continue;
    for (const FitKind kind : solver->fit_kinds()) {
      for (const double field : {0.5, 500.0, 50000.0}) {
        json doc = scenario_doc(kind, field, {{"pattern", "planar"}, {"samples", 100}});
        doc["field"] = {{"vector", {0.5 * field, 0.0, 0.8 * field}}};
        const Recording rec = record(doc);
        const Calibration<2> truth = rec.truth.planar_calibration();
        const Samples<2> horizontal = rec.raw.topRows<2>();
        const SolverSummary<2> s = solver->solve(horizontal, with_field(truth.field_norm, kind));
        const std::string where = fmt::format("{} {} field {}", solver->name(), fit_kind_name(kind), field);
        ASSERT_TRUE(s.converged()) << where << ": " << s.BriefReport();
        const double raw_radius = truth.field_norm / std::sqrt(std::abs(truth.compensation_matrix.determinant()));
        EXPECT_LT((s.calibration.offset - truth.offset).norm() / raw_radius, 1e-9) << where;
        EXPECT_LT((s.calibration.metric() - truth.metric()).norm() / truth.metric().norm(), 1e-9) << where;
        ++checked;
      }
    }
  }
  EXPECT_GE(checked, 6 * 3);
}

TEST(LinearSolvers, HardIronTenTimesTheFieldInRawCounts) {
  // Raw counts of order 1e4: 1500 counts per field unit, hard iron 10x the field.
  json doc = scenario_doc(FitKind::kFull, 1.0, {{"samples", 500}}, 1500.0);
  doc["sensor"]["hard_iron"] = {6.0, -8.0, 0.0};
  const Recording rec = record(doc);
  ASSERT_GT(rec.truth.offset.norm(), 9.0 * 1500.0);
  int checked = 0;
  for (const auto& solver : registered_solvers()) {
    if (solver->working_units() != nullptr) continue;  // a firmware emulation: tests of its own
    if (solver->fit_kinds().front() != FitKind::kFull) continue;
    ++checked;
    const SolverSummary<3> s = solver->solve(rec.raw, with_field(1.0, FitKind::kFull));
    ASSERT_TRUE(s.converged()) << solver->name() << ": " << s.BriefReport();
    EXPECT_LT(relative_offset_error(s.calibration, rec.truth), 1e-9) << solver->name();
    EXPECT_LT(relative_metric_error(s.calibration.metric(), rec.truth.calibration().metric()), 1e-9) << solver->name();
  }
  EXPECT_GE(checked, 7);  // ellipsoid, merayo, als, iterative, twostep, ceres, ml
}

Matrix3 random_rotation(Random& rng) {
  return Eigen::AngleAxisd(rng.uniform(0.3, kPi), rng.unit_vector()).toRotationMatrix();
}

TEST(LinearSolvers, RotationInvarianceHoldsWhereClaimed) {
  json doc = scenario_doc(FitKind::kFull, 50.0, {{"samples", 400}});
  doc["noise"] = {{"sigma", 0.5}};
  const Recording rec = record(doc);
  Random rng(9);
  int invariant = 0, not_invariant = 0;
  for (const auto& solver : registered_solvers()) {
    if (solver->working_units() != nullptr) continue;  // a firmware emulation: tests of its own
    for (const FitKind kind : solver->fit_kinds()) {
      // Each option that changes the normalisation is tried too.
      std::vector<std::vector<std::string>> option_sets = {{}};
      if (solver->name() == "ellipsoid") option_sets.insert(option_sets.end(), {{"variant=svd"}, {"variant=li"}});
      if (solver->name() == "als") option_sets.push_back({"sigma=0.5"});
      if (solver->name() == "iterative") option_sets.push_back({"update=literal"});
      for (const auto& opts : option_sets) {
        if (!opts.empty() && opts[0] == "variant=li" && kind != FitKind::kFull) continue;
        const OptionValues values = OptionValues::parse(solver->option_specs(), opts, solver->name());
        const SolverOptions options = with_field(50.0, kind, opts);
        const SolverSummary<3> s = solver->solve(rec.raw, options);
        ASSERT_TRUE(s.converged()) << solver->name();
        double worst = 0.0;
        for (int trial = 0; trial < 3; ++trial) {
          const Matrix3 r = random_rotation(rng);
          const SolverSummary<3> t = solver->solve(Samples<3>(r * rec.raw), options);
          ASSERT_TRUE(t.converged());
          worst = std::max({worst, (t.calibration.offset - r * s.calibration.offset).norm() / 50.0,
                            relative_metric_error(t.calibration.metric(), r * s.calibration.metric() * r.transpose())});
        }
        const std::string where =
            fmt::format("{} {} {}", solver->name(), fit_kind_name(kind), opts.empty() ? "" : opts[0]);
        if (solver->rotation_invariant(values, kind)) {
          EXPECT_LT(worst, 1e-9) << where << " claims rotation invariance";
          ++invariant;
        } else {
          EXPECT_GT(worst, 1e-9) << where << " is invariant: say so in rotation_invariant()";
          ++not_invariant;
        }
      }
    }
  }
  EXPECT_GT(invariant, 0);
  EXPECT_GT(not_invariant, 0);
}

TEST(LinearSolvers, NonEllipsoidDataFailWithTheReason) {
  // Points on the hyperboloid x^2 + y^2 - z^2 = 1: no ellipsoid fits them.
  Random rng(3);
  Samples<3> y(3, 400);
  for (int i = 0; i < 400; ++i) {
    const double t = rng.uniform(-1.0, 1.0), phi = rng.uniform(0.0, 2.0 * kPi);
    y.col(i) = Vector3(std::cosh(t) * std::cos(phi), std::cosh(t) * std::sin(phi), std::sinh(t));
  }
  for (const auto& solver : registered_solvers()) {
    if (solver->working_units() != nullptr) continue;  // a firmware emulation: tests of its own
    if (solver->name() == "sphere") continue;          // a sphere always exists: a least-squares sphere is its answer
    const SolverSummary<3> s = solver->solve(y, SolverOptions{});
    EXPECT_EQ(s.status, SolverStatus::kNumericalFailure) << solver->name() << ": " << s.BriefReport();
    // The reason: the fitted quadric (or the iteration's increment) is indefinite, so no ellipsoid.
    EXPECT_TRUE(contains(s.message, "ellipsoid")) << solver->name() << ": " << s.message;
    EXPECT_TRUE(contains(s.message, "eigenvalues -")) << solver->name() << ": " << s.message;
  }
}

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
  // ALGORITHMS.md 1.3: the first update fixes the centre exactly, the second the scale, the third is I.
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
  // to 1e-3 (ALGORITHMS.md 1.4).
  const SolverSummary<3> stream = solver.solve(
      rec.raw,
      with_field(50.0, FitKind::kFull, {"window=stream", "window_size=50", "tolerance=1e-3", "max_iterations=100"}));
  EXPECT_NE(stream.status, SolverStatus::kConverged) << stream.BriefReport();
  // The literal eq. (7) update in raw counts stalls (ALGORITHMS.md 1.3).
  json raw_counts = scenario_doc(FitKind::kFull, 1.0, {{"samples", 300}}, 1000.0);
  raw_counts["noise"] = {{"sigma", 5.0}};
  const Recording counts = record(raw_counts);
  const SolverSummary<3> literal = solver.solve(counts.raw, with_field(1.0, FitKind::kFull, {"update=literal"}));
  EXPECT_EQ(literal.status, SolverStatus::kNoConvergence) << literal.BriefReport();
  const SolverSummary<3> consistent = solver.solve(counts.raw, with_field(1.0, FitKind::kFull));
  EXPECT_TRUE(consistent.converged());
}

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

// Full sphere, N = 1000, noise 0.1 % of the field: every full solver reaches the Cramer-Rao bound on offset
// and shape. 400 trials pin each RMS down to about 2 %, so a 10 % band cannot be met by luck.
TEST(LinearSolvers, ReachTheCramerRaoBoundOnTheFullSphere) {
  const int trials = 400, n = 1000;
  const double field = 50.0, sigma = 0.001 * field;
  std::vector<std::pair<const Solver*, std::array<double, 2>>> sums;
  for (const auto& solver : registered_solvers()) {
    if (solver->working_units() != nullptr) continue;  // a firmware emulation: tests of its own
    if (solver->fit_kinds().front() == FitKind::kFull) sums.push_back({solver.get(), {0.0, 0.0}});
  }
  ASSERT_GE(sums.size(), 7u);  // ellipsoid, merayo, als, iterative, twostep, ceres, ml
  double bound_offset = 0.0, bound_shape = 0.0;
  for (int t = 0; t < trials; ++t) {
    json doc = scenario_doc(FitKind::kFull, field, {{"samples", n}});
    doc["seed"] = 1000 + t;
    doc["noise"] = {{"sigma", sigma}};
    const Recording rec = record(doc);
    const Calibration<3> truth = rec.truth.calibration();
    const Samples<3> noise_free = rec.truth.noise_free_readings(rec.body_field);
    const CramerRaoBound bound = cramer_rao_bound(truth, noise_free, sigma);
    bound_offset += bound.offset_rms * bound.offset_rms;
    bound_shape += bound.shape_rms * bound.shape_rms;
    const Matrix3 true_shape = truth.metric() / std::cbrt(truth.metric().determinant());
    for (auto& [solver, sum] : sums) {
      const SolverSummary<3> s = solver->solve(rec.raw, with_field(field, FitKind::kFull));
      ASSERT_TRUE(s.converged()) << solver->name();
      const Matrix3 shape = s.calibration.metric() / std::cbrt(s.calibration.metric().determinant());
      sum[0] += (s.calibration.offset - truth.offset).squaredNorm();
      sum[1] += std::pow(relative_metric_error(shape, true_shape), 2);
    }
  }
  for (const auto& [solver, sum] : sums) {
    std::cout << fmt::format("{:<10} RMS error / Cramer-Rao bound: offset {:.3f}, shape {:.3f}\n", solver->name(),
                             std::sqrt(sum[0] / bound_offset), std::sqrt(sum[1] / bound_shape));
    EXPECT_NEAR(std::sqrt(sum[0] / bound_offset), 1.0, 0.10) << solver->name() << " offset";
    EXPECT_NEAR(std::sqrt(sum[1] / bound_shape), 1.0, 0.10) << solver->name() << " shape";
  }
}

// Real recordings (tests/data, with their provenance and licences): every solver calibrates them, and every
// full calibration leaves a smaller corrected-magnitude spread than the hard-iron-only sphere.
TEST(RealRecordings, EverySolverCalibratesThemAndBeatsTheSphere) {
  for (const char* file : {"qmc5883l-tumble/filtered_raw_data.csv", "accmag-tumble/acc_mag_log.csv"}) {
    const SampleTable table =
        read_samples(std::string(MAGBENCH_SOURCE_DIR) + "/tests/data/" + file, {{"mx", "my", "mz"}});
    const Samples<3> raw = table.values;
    const SolverSummary<3> sphere = find_solver("sphere").solve(raw, SolverOptions{});
    ASSERT_TRUE(sphere.converged()) << file;
    const double sphere_spread = sphere.calibration.residual_rms(raw) / sphere.calibration.field_norm;
    for (const auto& solver : registered_solvers()) {
      if (solver->working_units() != nullptr) continue;  // a firmware emulation: tests of its own
      const SolverSummary<3> s = solver->solve(raw, SolverOptions{});
      ASSERT_TRUE(s.converged()) << solver->name() << " on " << file << ": " << s.BriefReport();
      if (solver->fit_kinds().front() != FitKind::kFull) continue;
      const double spread = s.calibration.residual_rms(raw) / s.calibration.field_norm;
      EXPECT_LT(spread, 0.5 * sphere_spread) << solver->name() << " on " << file;
    }
  }
}

}  // namespace
}  // namespace magbench

namespace magbench {
namespace {

TEST(Moments, OnePassMatchesDirectSumsAboutTheMean) {
  // Raw counts far from the origin: the pass about the first sample, recentred, equals direct sums.
  json doc = scenario_doc(FitKind::kFull, 1.0, {{"samples", 2000}}, 1500.0);
  doc["noise"] = {{"sigma", 3.0}};
  const Samples<3> y = record(doc).raw;
  Moments<3> m;
  ASSERT_TRUE(normalised_moments<3>(y, m));
  const Vector3 mean = y.rowwise().mean();
  const double scale = std::sqrt((y.colwise() - mean).squaredNorm() / y.cols());
  EXPECT_LT((m.centre - mean).norm(), 1e-12 * mean.norm());
  EXPECT_NEAR(m.scale, scale, 1e-12 * scale);
  for (int a = 0; a <= 4; ++a) {
    for (int b = 0; a + b <= 4; ++b) {
      for (int c = 0; a + b + c <= 4; ++c) {
        double direct = 0.0;
        for (Eigen::Index i = 0; i < y.cols(); ++i) {
          const Vector3 u = (y.col(i) - mean) / scale;
          direct += std::pow(u(0), a) * std::pow(u(1), b) * std::pow(u(2), c);
        }
        EXPECT_NEAR(m(a, b, c), direct, 1e-9 * y.cols()) << a << b << c;
      }
    }
  }
  Samples<3> bad = y;
  bad(0, 5) = std::nan("");
  EXPECT_FALSE(normalised_moments<3>(bad, m));
}

TEST(Moments, AffineMapTransformsTheScatter) {
  const Samples<3> y = record(scenario_doc(FitKind::kFull, 50.0, {{"samples", 200}})).raw;
  Moments<3> m;
  ASSERT_TRUE(normalised_moments<3>(y, m));
  Matrix3 a;
  a << 0.9, 0.1, -0.2, 0.05, 1.1, 0.3, -0.1, 0.2, 0.8;
  const Vector3 t(0.3, -0.5, 0.2);
  const QuadricMatrix<3> map = affine_quadric_map<3>(a, t);
  // phi(a u + t) = map phi(u) for every normalised sample u.
  for (Eigen::Index i = 0; i < 20; ++i) {
    const Vector3 u = (y.col(i) - m.centre) / m.scale;
    const auto phi = [](const Vector3& x) {
      QuadricVector<3> p;
      p << x(0) * x(0), x(1) * x(1), x(2) * x(2), 2 * x(0) * x(1), 2 * x(0) * x(2), 2 * x(1) * x(2), x(0), x(1), x(2),
          1.0;
      return p;
    };
    EXPECT_LT((phi(a * u + t) - map * phi(u)).norm(), 1e-13);
  }
}

}  // namespace
}  // namespace magbench
