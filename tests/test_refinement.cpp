// The nonlinear solvers on Ceres (issue 4): the optimum of the documented cost, the two ML formulations,
// efficiency against the Cramer-Rao bound, partial coverage, outliers, a poor start and the reported
// uncertainties. Statistical tests use fixed seeds and enough trials that a band cannot be met by luck.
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

constexpr double kField = 50.0;

json noisy_doc(const json& sampling, double sigma, int seed) {
  json doc = scenario_doc(FitKind::kFull, kField, sampling);
  doc["noise"] = {{"sigma", sigma}};
  doc["seed"] = seed;
  return doc;
}

// The cost each ceres option documents, written out here from the formulas (not from the solver):
// magnitude |x| - F or squared |x|^2 - F^2, x = W (y - o), divided by |W^T d rho/dx| when weighted.
double documented_cost(const Matrix3& w, const Vector3& o, const Samples<3>& y, bool squared, bool weighted) {
  double sum = 0.0;
  for (Eigen::Index i = 0; i < y.cols(); ++i) {
    const Vector3 x = w * (y.col(i) - o);
    const double n = x.norm();
    double r = squared ? n * n - kField * kField : n - kField;
    if (weighted) r /= (w.transpose() * (squared ? Vector3(2.0 * x) : Vector3(x / n))).norm();
    sum += r * r;
  }
  return sum;
}

TEST(Ceres, ItsAnswerIsTheMinimumOfTheDocumentedCost) {
  // The full sphere: on a cap the unweighted residuals have no minimum (a flattening ellipsoid drives them
  // to zero; ceres reports that as no convergence), which is why the weighting is on by default.
  const Recording rec = record(noisy_doc({{"samples", 600}}, 0.5, 4));
  for (const char* residual : {"magnitude", "squared"}) {
    for (const char* weighting : {"on", "off"}) {
      const std::vector<std::string> opts = {fmt::format("residual={}", residual),
                                             fmt::format("weighting={}", weighting)};
      const SolverSummary<3> s = find_solver("ceres").solve(rec.raw, with_field(kField, FitKind::kFull, opts));
      ASSERT_TRUE(s.converged()) << s.BriefReport();
      const bool squared = residual == std::string("squared"), weighted = weighting == std::string("on");
      const Calibration<3> upper = to_canonical<3>(s.calibration, CanonicalForm::kUpperTriangular);
      // Along each of the 9 parameters the cost is a parabola about the answer: its vertex must sit at the
      // answer, to a small share of a step comparable to the statistical uncertainty.
      for (int k = 0; k < 9; ++k) {
        const double h = k < 6 ? 1e-4 * upper.compensation_matrix(0, 0) : 1e-3;
        const auto cost_at = [&](double t) {
          Matrix3 w = upper.compensation_matrix;
          Vector3 o = upper.offset;
          if (k < 6) {
            w(upper_row<3>(k), upper_col<3>(k)) += t;
          } else {
            o(k - 6) += t;
          }
          return documented_cost(w, o, rec.raw, squared, weighted);
        };
        const double minus = cost_at(-h), centre = cost_at(0.0), plus = cost_at(h);
        const double vertex = 0.5 * h * (minus - plus) / (plus - 2.0 * centre + minus);
        EXPECT_LT(std::abs(vertex), 1e-3 * h) << residual << " weighting " << weighting << " parameter " << k;
      }
    }
  }
}

// Every parameter of the two agrees to a thousandth of its standard deviation: on a cap the cost is so flat
// along some directions that Ceres' relative cost tolerance stops both within 1e-8 of each other, not 1e-12.
template <int Dim>
void expect_same_optimum(const SolverSummary<Dim>& a, const SolverSummary<Dim>& b, const std::string& where) {
  ASSERT_TRUE(a.converged() && b.converged()) << where << ": " << a.BriefReport() << " / " << b.BriefReport();
  ASSERT_TRUE(a.uncertainty && b.uncertainty) << where;
  const ParameterVector<Dim> ta = parameters_of<Dim>(a.calibration), tb = parameters_of<Dim>(b.calibration);
  const ParameterUncertainty<Dim>& u = *b.uncertainty;
  ParameterVector<Dim> sd;
  sd << u.scale_factors, u.nonorthogonality_deg * (kPi / 180.0), u.offset;
  for (int k = 0; k < kInstrumentParameters<Dim>; ++k) {
    if (sd(k) == 0.0) {
      EXPECT_EQ(ta(k), tb(k)) << where << " parameter " << k << " is fixed";  // a diagonal fit's angles
      continue;
    }
    EXPECT_LT(std::abs(ta(k) - tb(k)), 1e-3 * sd(k)) << where << " parameter " << k;
    EXPECT_NEAR(a.uncertainty->offset.norm() / u.offset.norm(), 1.0, 1e-3) << where;
  }
}

TEST(Ml, ProjectionAndSchurFormulationsReachTheSameOptimum) {
  const Solver& ml = find_solver("ml");
  for (const json& sampling :
       {json{{"samples", 300}}, json{{"pattern", "cap"}, {"samples", 300}, {"cap_half_angle_deg", 60.0}}}) {
    const Recording rec = record(noisy_doc(sampling, 0.5, 7));
    for (const FitKind kind : {FitKind::kFull, FitKind::kDiagonal}) {
      expect_same_optimum<3>(ml.solve(rec.raw, with_field(kField, kind, {"elimination=projection"})),
                             ml.solve(rec.raw, with_field(kField, kind, {"elimination=schur"})),
                             fmt::format("{} {}", sampling.dump(), fit_kind_name(kind)));
    }
  }
  // Planar: the ellipse version of both.
  const Samples<2> horizontal = record(noisy_doc({{"pattern", "planar"}, {"samples", 200}}, 0.5, 8)).raw.topRows<2>();
  expect_same_optimum<2>(ml.solve(horizontal, with_field(30.0, FitKind::kFull, {"elimination=projection"})),
                         ml.solve(horizontal, with_field(30.0, FitKind::kFull, {"elimination=schur"})), "planar");
}

// `magbench methods` describes the formulation that runs by default: the description names the default of
// the elimination option as the method and the other one as the alternative.
TEST(Ml, DescriptionNamesTheDefaultFormulation) {
  const Solver& ml = find_solver("ml");
  std::string default_elimination;
  for (const OptionSpec& spec : ml.option_specs()) {
    if (spec.key == "elimination") default_elimination = spec.default_value;
  }
  ASSERT_EQ(default_elimination, "projection");
  const std::string text = ml.description();
  EXPECT_NE(text.find("variable projection"), std::string::npos) << text;
  EXPECT_NE(text.find("elimination=schur"), std::string::npos) << text;
  EXPECT_EQ(text.find("Schur-eliminated"), std::string::npos) << text;
}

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

// Unweighted, the magnitude residual has no minimum on a cap: the ellipsoid flattens and the residuals go to
// zero. That must come out as a failure, never as a calibration.
TEST(Ceres, UnweightedOnACapReportsNoConvergence) {
  const Recording rec =
      record(noisy_doc({{"pattern", "cap"}, {"samples", 1000}, {"cap_half_angle_deg", 60.0}}, 0.5, 61));
  SolverOptions options = with_field(kField, FitKind::kFull, {"weighting=off"});
  options.max_iterations = 50;
  const SolverSummary<3> s = find_solver("ceres").solve(rec.raw, options);
  EXPECT_EQ(s.status, SolverStatus::kNoConvergence) << s.BriefReport();
  EXPECT_LT(s.calibration.residual_rms(rec.raw), 0.1 * 0.5)
      << "the residuals shrink far below the noise: the degenerate direction";
  const SolverSummary<3> weighted = find_solver("ceres").solve(rec.raw, with_field(kField, FitKind::kFull));
  EXPECT_TRUE(weighted.converged()) << weighted.BriefReport();
  EXPECT_NEAR(weighted.calibration.residual_rms(rec.raw), 0.5, 0.05);
}

// 5 % of the samples replaced by gross errors (10 sigma to half the field): a robust loss keeps the offset
// error within 2x of its outlier-free value; plain least squares does not.
TEST(Ceres, RobustLossesResistOutliers) {
  const int trials = 40;
  std::map<std::string, double> sums;
  for (int t = 0; t < trials; ++t) {
    json doc = noisy_doc({{"samples", 1000}}, 0.005 * kField, 70000 + t);
    const Recording clean = record(doc);
    doc["noise"]["outlier_fraction"] = 0.05;
    const Recording dirty = record(doc);
    ASSERT_EQ(dirty.outlier_indices.size(), 50u);
    const auto offset_error = [&](const Recording& rec, std::vector<std::string> opts) {
      const SolverSummary<3> s =
          find_solver("ceres").solve(rec.raw, with_field(kField, FitKind::kFull, std::move(opts)));
      EXPECT_TRUE(s.converged()) << s.BriefReport();
      return (s.calibration.offset - rec.truth.offset).squaredNorm();
    };
    sums["clean"] += offset_error(clean, {});
    sums["plain"] += offset_error(dirty, {});
    for (const char* loss : {"huber", "cauchy", "soft_l1"})
      sums[loss] += offset_error(dirty, {fmt::format("loss={}", loss)});
  }
  const double clean = std::sqrt(sums["clean"] / trials);
  std::cout << fmt::format(
      "offset RMS error: no outliers {:.4f}; with 5 % outliers: plain {:.4f}, huber {:.4f}, "
      "cauchy {:.4f}, soft_l1 {:.4f}\n",
      clean, std::sqrt(sums["plain"] / trials), std::sqrt(sums["huber"] / trials), std::sqrt(sums["cauchy"] / trials),
      std::sqrt(sums["soft_l1"] / trials));
  EXPECT_GT(std::sqrt(sums["plain"] / trials), 2.0 * clean);
  for (const char* loss : {"huber", "cauchy", "soft_l1"})
    EXPECT_LT(std::sqrt(sums[loss] / trials), 2.0 * clean) << loss;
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
