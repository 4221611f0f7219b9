// Properties every registered solver must have (solvers/registry.cpp): found by name, exact recovery,
// invariance to rotation where claimed and to the unit, numerics, failures, statistical efficiency and the
// real recordings. Solvers come from the registry; nothing here lists them (firmware emulations, which
// depend on absolute values as their firmware does, are skipped and have tests of their own).
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <cmath>
#include <iostream>
#include <memory>
#include <stdexcept>

#include "magbench/io/csv.hpp"
#include "magbench/models/cramer_rao.hpp"
#include "magbench/simulate/random.hpp"
#include "magbench/simulate/simulator.hpp"
#include "magbench/solvers/registry.hpp"
#include "magbench/solvers/sphere.hpp"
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

TEST(Registry, RegisterSolverRefusesNamesThatWouldBeAmbiguous) {
  const std::size_t before = registered_solvers().size();
  EXPECT_THROW(register_solver(nullptr), std::invalid_argument);
  EXPECT_THROW(register_solver(std::make_unique<SphereSolver>()), std::invalid_argument);  // "sphere" is taken
  EXPECT_EQ(registered_solvers().size(), before);
}

TEST(Registry, EverySolverRecoversNoiseFreeTruthToTheLastDigits) {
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

TEST(Registry, PlanarVersionsRecoverTheRing) {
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

TEST(Registry, FullSolversRecoverAHardIronTenTimesTheFieldInRawCounts) {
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

Matrix3 random_large_rotation(Random& rng) {
  return Eigen::AngleAxisd(rng.uniform(0.3, kPi), rng.unit_vector()).toRotationMatrix();
}

TEST(Registry, RotationInvarianceHoldsWhereClaimed) {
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
          const Matrix3 r = random_large_rotation(rng);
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

TEST(Registry, NonEllipsoidDataFailWithTheReason) {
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

// Full sphere, N = 1000, noise 0.1 % of the field: every full solver reaches the Cramer-Rao bound on offset
// and shape. 400 trials pin each RMS down to about 2 %, so a 10 % band cannot be met by luck.
TEST(Registry, FullSolversReachTheCramerRaoBoundOnTheFullSphere) {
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
TEST(Registry, EverySolverCalibratesTheRealRecordingsAndBeatsTheSphere) {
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

// A calibration does not depend on the unit of the readings: tesla (1e-5), microtesla or raw counts of
// a sensitive chip (1e4) give the same W and iterations, and the offset and field in that unit. Noisy
// data, so that an iteration has work to do and a tolerance that is absolute somewhere shows.
TEST(Registry, TheAnswerDoesNotDependOnTheUnit) {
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
