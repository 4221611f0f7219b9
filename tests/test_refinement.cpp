// What the two nonlinear solvers on Ceres share (solvers/refinement.cpp, ceres and ml): efficiency against the
// Cramer-Rao bound, partial coverage, a poor start, the reported uncertainties and the report.
// Statistical tests use fixed seeds and enough trials that a band cannot be met by luck.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <map>

#include "magbench/models/cramer_rao.hpp"
#include "magbench/solvers/nonlinear.hpp"
#include "magbench/solvers/refinement.hpp"
#include "magbench/solvers/sphere.hpp"
#include "magbench/solvers/registry.hpp"
#include "tests/solver_support.hpp"

namespace magbench {
namespace {

struct Method {
  std::string solver;
  std::vector<std::string> options;
  std::string label() const { return options.empty() ? solver : solver + " " + options.front(); }
};

struct BoundRatios {
  double offset = 0.0, shape = 0.0;  // RMS error over RMS bound
  int failures = 0;
};

// Monte Carlo of each method against the Cramer-Rao bound of each trial's own directions.
std::map<std::string, BoundRatios> ratios_to_bound(const json& sampling, double sigma, int trials, int first_seed,
                                                   const std::vector<Method>& methods, double inclination_deg = 60.0) {
  std::map<std::string, std::array<double, 2>> sums;
  std::map<std::string, BoundRatios> out;
  double bound_offset = 0.0, bound_shape = 0.0;
  for (int t = 0; t < trials; ++t) {
    json doc = noisy_doc(sampling, sigma, first_seed + t);
    doc["field"]["inclination_deg"] = inclination_deg;
    const Recording rec = record(doc);
    const Calibration<3> truth = rec.truth.calibration();
    const Samples<3> noise_free = rec.truth.noise_free_readings(rec.body_field);
    const CramerRaoBound bound = cramer_rao_bound(truth, noise_free, sigma);
    EXPECT_TRUE(bound.valid);
    bound_offset += bound.offset_rms * bound.offset_rms;
    bound_shape += bound.shape_rms * bound.shape_rms;
    const Matrix3 true_shape = truth.metric() / std::cbrt(truth.metric().determinant());
    for (const Method& m : methods) {
      const SolverSummary<3> s = find_solver(m.solver).solve(rec.raw, with_field(kField, FitKind::kFull, m.options));
      if (!s.converged()) {
        ++out[m.label()].failures;
        continue;
      }
      const Matrix3 shape = s.calibration.metric() / std::cbrt(s.calibration.metric().determinant());
      sums[m.label()][0] += (s.calibration.offset - truth.offset).squaredNorm();
      sums[m.label()][1] += std::pow(relative_metric_error(shape, true_shape), 2);
    }
  }
  for (const Method& m : methods) {
    BoundRatios& r = out[m.label()];
    const double done = trials - r.failures;
    r.offset = std::sqrt(sums[m.label()][0] / done / (bound_offset / trials));
    r.shape = std::sqrt(sums[m.label()][1] / done / (bound_shape / trials));
  }
  return out;
}

void print(const std::string& geometry, const std::map<std::string, BoundRatios>& ratios) {
  for (const auto& [label, r] : ratios) {
    if (std::isfinite(r.offset)) {
      std::cout << fmt::format("{:<8} {:<20} RMS error / Cramer-Rao bound: offset {:.3f}, shape {:.3f}, failures {}\n",
                               geometry, label, r.offset, r.shape, r.failures);
    } else {
      std::cout << fmt::format("{:<8} {:<20} failed in every trial\n", geometry, label);
    }
  }
}

// Full sphere, N = 1000, sigma = 0.1 %: both within 5 % of the bound. 1000 trials pin the offset ratio down
// to about 1.3 % and the shape ratio to under 1 %.
TEST(Refinement, ReachesTheCramerRaoBoundOnTheFullSphere) {
  const auto ratios = ratios_to_bound({{"samples", 1000}}, 0.001 * kField, 1000, 50000, {{"ceres", {}}, {"ml", {}}});
  print("sphere", ratios);
  for (const auto& [label, r] : ratios) {
    EXPECT_EQ(r.failures, 0) << label;
    EXPECT_NEAR(r.offset, 1.0, 0.05) << label;
    EXPECT_NEAR(r.shape, 1.0, 0.05) << label;
  }
}

// A 60-degree cap and a ring (yaw all round, pitch and roll within +-20 degrees, inclination 58.5 degrees) at
// sigma = 1 %: the paper's iteration gives no calibration in any trial (its increment stays indefinite);
// ALS stays within 1.5x the bound, and the weighted NLS and ML, refining its answer, do at least as well.
TEST(Refinement, StaysNearTheBoundWhereThePapersIterationFails) {
  const int trials = 200;
  const std::vector<Method> methods = {{"ceres", {}}, {"ml", {}}, {"iterative", {}}, {"als", {}}};
  const std::vector<std::pair<std::string, json>> geometries = {
      {"cap60", {{"pattern", "cap"}, {"samples", 1000}, {"cap_half_angle_deg", 60.0}}},
      {"ring", {{"pattern", "planar"}, {"samples", 1000}, {"tilt_wobble_deg", 20.0}}}};
  for (const auto& [name, sampling] : geometries) {
    const auto ratios = ratios_to_bound(sampling, 0.01 * kField, trials, 60000, methods, 58.5);
    print(name, ratios);
    EXPECT_EQ(ratios.at("iterative").failures, trials) << name;
    const BoundRatios& linear = ratios.at("als");
    EXPECT_EQ(linear.failures, 0) << name;
    EXPECT_LT(linear.offset, 1.5) << name;
    EXPECT_LT(linear.shape, 1.5) << name;
    for (const char* label : {"ceres", "ml"}) {
      const BoundRatios& r = ratios.at(label);
      EXPECT_EQ(r.failures, 0) << name << " " << label;
      EXPECT_LT(r.offset, 1.5) << name << " " << label;
      EXPECT_LT(r.shape, 1.5) << name << " " << label;
      EXPECT_LE(r.offset, linear.offset) << name << " " << label << " against als";
      EXPECT_LE(r.shape, linear.shape) << name << " " << label << " against als";
    }
  }
}

// From the identity and zero offset (W = g I, the gain putting the RMS magnitude at the field) with a hard
// iron of twice the field, in field units and in raw counts: the same optimum as from ALS. (The issue allows
// "or reports that it did not converge"; both solvers measured here reach it every time, so that is asserted.)
TEST(Refinement, APoorStartReachesTheSameOptimum) {
  for (int seed = 1; seed <= 6; ++seed) {
    const double gain = seed == 6 ? 1500.0 : 1.0;  // the last in raw counts of order 1e5
    json doc = scenario_doc(FitKind::kFull, kField, {{"samples", 800}}, gain);
    doc["noise"] = {{"sigma", 0.005 * kField * gain}};
    doc["seed"] = 80000 + seed;
    doc["sensor"]["hard_iron"] = {1.2 * kField, -1.0 * kField, 1.1 * kField};
    const Recording rec = record(doc);
    ASSERT_GT(rec.truth.offset.norm(), 1.9 * kField * gain);
    for (const char* solver : {"ceres", "ml"}) {
      const std::string where = fmt::format("{} seed {}", solver, seed);
      const SolverSummary<3> good = find_solver(solver).solve(rec.raw, with_field(kField, FitKind::kFull));
      const SolverSummary<3> poor =
          find_solver(solver).solve(rec.raw, with_field(kField, FitKind::kFull, {"init=identity"}));
      ASSERT_TRUE(good.converged()) << where << ": " << good.BriefReport();
      ASSERT_TRUE(poor.converged()) << where << ": " << poor.BriefReport();
      EXPECT_EQ(poor.refinement->initialisation, "identity");
      EXPECT_GT(poor.iterations, good.iterations) << where;  // it did start far away
      EXPECT_LT((poor.calibration.offset - good.calibration.offset).norm() / (kField * gain), 1e-8) << where;
      EXPECT_LT(relative_metric_error(poor.calibration.metric(), good.calibration.metric()), 1e-8) << where;
    }
  }
}

// Over 200 trials the spread of each parameter matches the standard deviation the solver reports, to 20 %
// (200 trials estimate a standard deviation to about 5 %).
TEST(Refinement, ReportedUncertaintiesMatchTheSpread) {
  const int trials = 200;
  for (const char* solver : {"ceres", "ml"}) {
    std::array<double, 9> sum{}, sum_sq{}, reported{};
    for (int t = 0; t < trials; ++t) {
      const Recording rec = record(noisy_doc({{"samples", 500}}, 0.01 * kField, 90000 + t));
      const SolverSummary<3> s = find_solver(solver).solve(rec.raw, with_field(kField, FitKind::kFull));
      ASSERT_TRUE(s.converged() && s.uncertainty) << s.BriefReport();
      const ParameterVector<3> theta = parameters_of<3>(s.calibration);
      const ParameterUncertainty<3>& u = *s.uncertainty;
      for (int k = 0; k < 9; ++k) {
        sum[k] += theta(k);
        sum_sq[k] += theta(k) * theta(k);
        reported[k] += k < 3 ? u.scale_factors(k) : k < 6 ? deg_to_rad(u.nonorthogonality_deg(k - 3)) : u.offset(k - 6);
      }
    }
    for (int k = 0; k < 9; ++k) {
      const double mean = sum[k] / trials;
      const double spread = std::sqrt((sum_sq[k] - trials * mean * mean) / (trials - 1));
      EXPECT_NEAR(spread / (reported[k] / trials), 1.0, 0.2) << solver << " parameter " << k;
    }
  }
}

TEST(Refinement, ReportsCeresSummaryAndRefusesBadOptions) {
  const Recording rec = record(noisy_doc({{"samples", 300}}, 0.25, 3));
  const SolverSummary<3> s = find_solver("ceres").solve(
      rec.raw, with_field(kField, FitKind::kFull, {"init=ellipsoid", "loss=huber", "loss_scale=0.5"}));
  ASSERT_TRUE(s.converged() && s.refinement);
  EXPECT_EQ(s.refinement->termination, "CONVERGENCE");
  EXPECT_EQ(s.refinement->initialisation, "ellipsoid");
  EXPECT_EQ(s.refinement->loss, "huber");
  EXPECT_DOUBLE_EQ(s.refinement->loss_scale, 0.5);
  EXPECT_LE(s.refinement->final_cost, s.refinement->initial_cost);
  EXPECT_TRUE(contains(s.refinement->brief_report, "Ceres Solver Report"));
  const SolverSummary<3> bad = find_solver("ceres").solve(rec.raw, with_field(kField, FitKind::kFull, {"init=ceres"}));
  EXPECT_EQ(bad.status, SolverStatus::kInvalidInput);
  EXPECT_TRUE(contains(bad.message, "init")) << bad.message;
  const SolverSummary<3> capped = find_solver("ceres").solve(rec.raw, [] {
    SolverOptions o = with_field(kField, FitKind::kFull, {"init=identity"});
    o.max_iterations = 1;
    return o;
  }());
  EXPECT_EQ(capped.status, SolverStatus::kNoConvergence) << capped.BriefReport();
}

// A refinement starts from the solvers it is handed, not from a registry it looks up itself: made with a list
// of its own, it offers those (and identity) for --opt init, starts from the one named and refuses the others.
TEST(Refinement, StartsFromTheSolversItIsGiven) {
  static const std::vector<std::unique_ptr<const Solver>> starts = [] {
    std::vector<std::unique_ptr<const Solver>> list;
    list.push_back(std::make_unique<SphereSolver>());
    return list;
  }();
  const NonlinearLeastSquaresSolver ceres([]() -> const std::vector<std::unique_ptr<const Solver>>& { return starts; });
  const std::vector<OptionSpec> specs = ceres.option_specs();
  const auto init = std::find_if(specs.begin(), specs.end(), [](const OptionSpec& o) { return o.key == "init"; });
  ASSERT_NE(init, specs.end());
  EXPECT_EQ(init->choices, (std::vector<std::string>{"sphere", "identity"}));

  const Recording rec = record(noisy_doc({{"samples", 300}}, 0.25, 3));
  const SolverOptions from_sphere = with_field(kField, FitKind::kFull, {"init=sphere"});
  const SolverSummary<3> s = ceres.solve(rec.raw, from_sphere);
  ASSERT_TRUE(s.converged() && s.refinement) << s.BriefReport();
  EXPECT_EQ(s.refinement->initialisation, "sphere");
  // The same start as the registered ceres given init=sphere: the same calibration to the bit.
  const SolverSummary<3> registered = find_solver("ceres").solve(rec.raw, from_sphere);
  EXPECT_EQ(s.calibration.compensation_matrix, registered.calibration.compensation_matrix);
  EXPECT_EQ(s.calibration.offset, registered.calibration.offset);
  const SolverSummary<3> other = ceres.solve(rec.raw, with_field(kField, FitKind::kFull, {"init=ellipsoid"}));
  EXPECT_EQ(other.status, SolverStatus::kInvalidInput);
  EXPECT_TRUE(contains(other.message, "init")) << other.message;
}

}  // namespace
}  // namespace magbench
