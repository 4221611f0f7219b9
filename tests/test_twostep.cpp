// The twostep solver (solvers/twostep.cpp): Gauss-Newton on |W (y - b)|^2 - r^2 - mu from the
// trace-normalised ellipsoid fit: the minimum of that cost, its accuracy against the Cramer-Rao bound, its
// stopping test (the step in residual units against SolverOptions::tolerance), the noise bias term
// mu = sigma^2 tr(W^T W) and its refusals.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <Eigen/LU>
#include <cmath>

#include "magbench/simulate/simulator.hpp"
#include "magbench/solvers/registry.hpp"
#include "tests/solver_support.hpp"

namespace magbench {
namespace {

const Solver& twostep() { return find_solver("twostep"); }

// At 0.1 % noise on 2000 samples each parameter lies within 4 standard deviations of the Cramer-Rao bound
// (probability 6e-5 per parameter of a miss for an efficient solver).
TEST(TwoStep, RecoversTheCalibrationWithinTheCramerRaoBound) {
  const double sigma = 0.001 * kField;
  for (const int seed : {21, 22}) {
    const Recording rec = record(noisy_doc({{"samples", 2000}}, sigma, seed));
    const SolverSummary<3> s = twostep().solve(rec.raw, with_field(kField, FitKind::kFull));
    ASSERT_TRUE(s.converged()) << s.BriefReport();
    SCOPED_TRACE(fmt::format("seed {}", seed));
    expect_within_cramer_rao(s.calibration, rec, sigma, 4.0);
  }
}

// Noise-free, the start (the ellipsoid through the samples) is the answer: the first Gauss-Newton step is
// zero to rounding and passes the stopping test at once.
TEST(TwoStep, OnNoiseFreeDataTheFirstStepIsZeroAndStops) {
  const Recording rec = record(scenario_doc(FitKind::kFull, kField, {{"samples", 300}}));
  const SolverSummary<3> s = twostep().solve(rec.raw, with_field(kField, FitKind::kFull));
  ASSERT_TRUE(s.converged()) << s.BriefReport();
  EXPECT_EQ(s.iterations, 1);
  ASSERT_EQ(s.history.size(), 1u);
  EXPECT_LT(s.history[0].increment_norm, SolverOptions{}.tolerance);
  EXPECT_LT(relative_offset_error(s.calibration, rec.truth), 1e-9);
  EXPECT_LT(relative_metric_error(s.calibration.metric(), rec.truth.calibration().metric()), 1e-9);
}

// The stopping test: one record per iteration, every step but the last at or above the tolerance and the
// last below it; a looser tolerance stops sooner, on an answer within about its size of the tight one.
TEST(TwoStep, StopsAtTheFirstStepBelowTheTolerance) {
  const Recording rec = record(noisy_doc({{"samples", 1000}}, 0.02 * kField, 31));
  SolverOptions tight = with_field(kField, FitKind::kFull);
  const SolverSummary<3> s = twostep().solve(rec.raw, tight);
  ASSERT_TRUE(s.converged()) << s.BriefReport();
  ASSERT_GE(s.iterations, 2);  // noisy: the start is not the optimum
  ASSERT_EQ(s.history.size(), static_cast<std::size_t>(s.iterations));
  for (int k = 0; k + 1 < s.iterations; ++k) EXPECT_GE(s.history[k].increment_norm, tight.tolerance) << k;
  EXPECT_LT(s.history.back().increment_norm, tight.tolerance);
  // Gauss-Newton on a small-residual problem: the steps shrink.
  EXPECT_LT(s.history.back().increment_norm, s.history.front().increment_norm);

  SolverOptions loose = tight;
  loose.tolerance = 1e-3;
  const SolverSummary<3> early = twostep().solve(rec.raw, loose);
  ASSERT_TRUE(early.converged()) << early.BriefReport();
  EXPECT_LT(early.iterations, s.iterations);
  EXPECT_LT(early.history.back().increment_norm, 1e-3);
  EXPECT_LT(relative_metric_error(early.calibration.metric(), s.calibration.metric()), 1e-2);
}

// Capped before the stopping test passes: no convergence, said with the tolerance and the count, and the
// calibration is the last iterate (finite).
TEST(TwoStep, ReportsNoConvergenceAtTheIterationCap) {
  const Recording rec = record(noisy_doc({{"samples", 1000}}, 0.02 * kField, 31));
  SolverOptions options = with_field(kField, FitKind::kFull);
  options.max_iterations = 1;
  const SolverSummary<3> s = twostep().solve(rec.raw, options);
  EXPECT_EQ(s.status, SolverStatus::kNoConvergence) << s.BriefReport();
  EXPECT_TRUE(contains(s.message, "Gauss-Newton did not converge to 1e-10 in 1 iterations")) << s.message;
  EXPECT_EQ(s.iterations, 1);
  EXPECT_EQ(s.history.size(), 1u);
  EXPECT_TRUE(s.calibration.compensation_matrix.allFinite() && s.calibration.offset.allFinite());
}

// The cost the header documents, written out here (not from the solver): sum_i rho_i^2 with
// rho = |W (y - b)|^2 - F^2 - sigma^2 tr(W^T W), W symmetric (the field F only scales it by F^4).
double twostep_documented_cost(const Matrix3& w, const Vector3& b, const Samples<3>& y, double sigma) {
  const double mu = sigma * sigma * w.squaredNorm();
  double sum = 0.0;
  for (Eigen::Index i = 0; i < y.cols(); ++i) {
    const double rho = (w * (y.col(i) - b)).squaredNorm() - kField * kField - mu;
    sum += rho * rho;
  }
  return sum;
}

// Its answer is the minimum of that cost, with and without the bias term: along each of the 9 parameters (6 of
// the symmetric W, 3 of b) the cost is a parabola about the answer whose vertex sits at the answer.
TEST(TwoStep, ItsAnswerIsTheMinimumOfTheDocumentedCost) {
  const double sigma = 0.02 * kField;
  const Recording rec = record(noisy_doc({{"samples", 1000}}, sigma, 41));
  for (const double given : {0.0, sigma}) {
    const SolverSummary<3> s =
        twostep().solve(rec.raw, with_field(kField, FitKind::kFull, {fmt::format("sigma={}", given)}));
    ASSERT_TRUE(s.converged()) << s.BriefReport();
    const Calibration<3> symmetric = to_canonical<3>(s.calibration, CanonicalForm::kSymmetric);
    const int rows[6] = {0, 0, 0, 1, 1, 2}, cols[6] = {0, 1, 2, 1, 2, 2};
    for (int p = 0; p < 9; ++p) {
      const double h = p < 6 ? 1e-4 * symmetric.compensation_matrix(0, 0) : 1e-3;
      const auto cost_at = [&](double t) {
        Matrix3 w = symmetric.compensation_matrix;
        Vector3 b = symmetric.offset;
        if (p < 6) {
          w(rows[p], cols[p]) += t;
          if (rows[p] != cols[p]) w(cols[p], rows[p]) += t;
        } else {
          b(p - 6) += t;
        }
        return twostep_documented_cost(w, b, rec.raw, given);
      };
      const double minus = cost_at(-h), centre = cost_at(0.0), plus = cost_at(h);
      const double vertex = 0.5 * h * (minus - plus) / (plus - 2.0 * centre + minus);
      EXPECT_LT(std::abs(vertex), 1e-3 * h) << "sigma " << given << " parameter " << p;
    }
  }
}

// Noise raises the mean of |W (y - b)|^2 by sigma^2 tr(W^T W), so without the bias term W comes out short;
// given the true sigma the term takes that share out and W's scale comes nearer the truth. (Least squares on
// the squared magnitude also weighs each sample by its own magnitude, a bias of the same order the term does
// not address: here 0.84 % without and 0.49 % with it, at sigma = 5 % of the field; 20000 samples pin the
// scale down to about 0.04 %.)
TEST(TwoStep, TheSigmaOptionReducesTheNoiseBiasOfTheScale) {
  const double sigma = 0.05 * kField;
  const Recording rec = record(noisy_doc({{"samples", 20000}}, sigma, 41));
  const double true_scale = std::cbrt(rec.truth.calibration().metric().determinant());
  const auto scale_error = [&](std::vector<std::string> opts) {
    const SolverSummary<3> s = twostep().solve(rec.raw, with_field(kField, FitKind::kFull, std::move(opts)));
    EXPECT_TRUE(s.converged()) << s.BriefReport();
    return std::sqrt(std::cbrt(s.calibration.metric().determinant()) / true_scale) - 1.0;
  };
  const double biased = scale_error({});
  const double corrected = scale_error({fmt::format("sigma={}", sigma)});
  EXPECT_LT(biased, -0.002);  // short, by 5 times the spread at least
  EXPECT_GT(corrected, biased + 0.002);
  EXPECT_LT(std::abs(corrected), std::abs(biased));
}

TEST(TwoStep, RefusesFitKindsItLacksBadSigmaAndTooFewSamples) {
  const Recording rec = record(noisy_doc({{"samples", 300}}, 0.01 * kField, 51));
  for (const FitKind kind : {FitKind::kOffsetOnly, FitKind::kDiagonal}) {
    const SolverSummary<3> s = twostep().solve(rec.raw, with_field(kField, kind));
    EXPECT_EQ(s.status, SolverStatus::kInvalidInput);
    EXPECT_TRUE(
        contains(s.message, fmt::format("method 'twostep' does not fit '{}'; it fits: full", fit_kind_name(kind))))
        << s.message;
    const SolverSummary<2> planar = twostep().solve(Samples<2>(rec.raw.topRows<2>()), with_field(kField, kind));
    EXPECT_EQ(planar.status, SolverStatus::kInvalidInput);
  }
  for (const std::string bad : {"sigma=-1", "sigma=abc", "sigma=nan", "tolerance=1e-3"}) {
    const SolverSummary<3> s = twostep().solve(rec.raw, with_field(kField, FitKind::kFull, {bad}));
    EXPECT_EQ(s.status, SolverStatus::kInvalidInput) << bad;
    EXPECT_TRUE(contains(s.message, bad.substr(0, bad.find('=')))) << bad << ": " << s.message;
  }
  const SolverSummary<3> range = twostep().solve(rec.raw, with_field(kField, FitKind::kFull, {"sigma=-1"}));
  EXPECT_TRUE(contains(range.message, "a number in [0, ")) << range.message;
  const int unknowns = fit_unknowns(FitKind::kFull, 3);
  const Recording few = record(scenario_doc(FitKind::kFull, kField, {{"samples", unknowns - 1}}));
  const SolverSummary<3> s = twostep().solve(few.raw, with_field(kField, FitKind::kFull));
  EXPECT_EQ(s.status, SolverStatus::kInvalidInput);
  EXPECT_TRUE(contains(
      s.message, fmt::format("{} samples are too few for a full fit, which has {} unknowns", unknowns - 1, unknowns)))
      << s.message;
}

}  // namespace
}  // namespace magbench
