// The ceres solver (solvers/nonlinear.cpp): its answer is the minimum of the cost each option documents,
// the unweighted residual's failure on a cap, and robust losses against outliers.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>
#include <iostream>
#include <map>
#include <random>

#include "magbench/solvers/normal_sums.hpp"
#include "magbench/solvers/refinement.hpp"
#include "magbench/solvers/registry.hpp"
#include "tests/solver_support.hpp"

namespace magbench {
namespace {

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

TEST(Nonlinear, ItsAnswerIsTheMinimumOfTheDocumentedCost) {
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

// The normal equations' lane sums (solvers/normal_sums.hpp) are H = sum j j^T, g = sum j r and q = sum r^2 over
// every sample of every batch, whatever lane a sample falls in: against the per-sample sums written out here,
// on random rows over three batches (the last one partly zero padding, as the cost pads it).
TEST(Nonlinear, TheNormalSumsAreThePerSampleSums) {
  constexpr int P = 9, B = kNormalSumsBatch;
  std::mt19937_64 random(17);
  std::normal_distribution<double> normal(0.0, 1.0);
  NormalSums<P> sums;
  Eigen::Matrix<double, P, P> expected_h = Eigen::Matrix<double, P, P>::Zero();
  Eigen::Matrix<double, P, 1> expected_g = Eigen::Matrix<double, P, 1>::Zero();
  double expected_q = 0.0;
  for (int batch = 0; batch < 3; ++batch) {
    const int count = batch < 2 ? B : 23;
    double gradients[P * B] = {}, residuals[B] = {};
    for (int i = 0; i < count; ++i) {
      Eigen::Matrix<double, P, 1> j;
      for (int a = 0; a < P; ++a) gradients[a * B + i] = j(a) = normal(random);
      residuals[i] = normal(random);
      expected_h += j * j.transpose();
      expected_g += j * residuals[i];
      expected_q += residuals[i] * residuals[i];
    }
    sums.add(gradients, residuals);
  }
  Eigen::Matrix<double, P, P> h;
  Eigen::Matrix<double, P, 1> g;
  double q = 0.0;
  sums.finish(h, g, q);
  EXPECT_LT((h - expected_h).norm(), 1e-13 * expected_h.norm());
  EXPECT_LT((g - expected_g).norm(), 1e-13 * expected_g.norm());
  EXPECT_NEAR(q, expected_q, 1e-13 * expected_q);
  EXPECT_EQ(h, h.transpose());
}

// Each point Ceres evaluates is one pass over the samples (cost, gradient and Gauss-Newton matrix at once), and
// the uncertainty is read off the final point's Jacobian, kept by the cost: it adds no pass
// (algorithms.md#ceres; ceres::Covariance evaluated the problem once more).
TEST(Nonlinear, TheUncertaintyCostsNoPassOverTheSamples) {
  const Recording rec = record(noisy_doc({{"samples", 600}}, 0.5, 4));
  for (const char* method : {"ceres", "ml"}) {
    std::map<std::string, double> passes;
    for (const char* uncertainty : {"on", "off"}) {
      const SolverSummary<3> s = find_solver(method).solve(
          rec.raw, with_field(kField, FitKind::kFull, {fmt::format("uncertainty={}", uncertainty)}));
      ASSERT_TRUE(s.converged()) << s.BriefReport();
      ASSERT_EQ(s.uncertainty.has_value(), uncertainty == std::string("on")) << method;
      for (const auto& [key, value] : s.diagnostics) {
        if (key == "sample_passes") passes[uncertainty] = value;
      }
    }
    ASSERT_EQ(passes.size(), 2u) << method;
    EXPECT_GE(passes["off"], 2.0) << method;  // the start, and the candidate that shows convergence
    EXPECT_EQ(passes["on"], passes["off"]) << method;
  }
}

// Unweighted, the magnitude residual has no minimum on a cap: the ellipsoid flattens and the residuals go to
// zero. That must come out as a failure, never as a calibration.
TEST(Nonlinear, UnweightedOnACapReportsNoConvergence) {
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
TEST(Nonlinear, RobustLossesResistOutliers) {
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

}  // namespace
}  // namespace magbench
