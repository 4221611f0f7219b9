// The merayo solver (solvers/merayo.cpp): the quadric normalised by A11 = 1, fitted by linear least squares
// (|y1|^2 regressed on the other monomials), its accuracy against the Cramer-Rao bound, its eye fit (the
// sphere fit) and its refusals.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <Eigen/LU>
#include <Eigen/QR>
#include <cmath>

#include "magbench/simulate/simulator.hpp"
#include "magbench/solvers/registry.hpp"
#include "tests/solver_support.hpp"

namespace magbench {
namespace {

const Solver& merayo() { return find_solver("merayo"); }

// A full distortion on the full sphere, noise 1 % of the field: far from the truth, so that an answer equal
// to the regression below is not merely equal to the truth.
Recording noisy_sphere(int seed, double sigma = 0.01 * kField, int samples = 600) {
  return record(noisy_doc({{"samples", samples}}, sigma, seed));
}

// The regression written out from the samples (not from the solver's moments) and solved by QR: with
// q(u) = u^T A u + b^T u + c and A11 = 1, minimise sum_i q(u_i)^2, i.e. regress -u1^2 on u2^2, u3^2,
// 2 u1 u2, 2 u1 u3, 2 u2 u3, u1, u2, u3, 1. u = (y - mean) / s: a translation and a scale map (A, b, c)
// linearly with A11 = 1 kept (up to the common factor s^2 of every residual), so the minimiser is the one in
// raw units. Returns the offset and the metric W^T W for the corrected magnitude `field`.
std::pair<Vector3, Matrix3> least_squares_with_a11_one(const Samples<3>& y, double field) {
  const Vector3 mean = y.rowwise().mean();
  const double s = std::sqrt((y.colwise() - mean).squaredNorm() / y.cols());
  Eigen::MatrixXd design(y.cols(), 9);
  Eigen::VectorXd target(y.cols());
  for (Eigen::Index i = 0; i < y.cols(); ++i) {
    const Vector3 u = (y.col(i) - mean) / s;
    design.row(i) << u(1) * u(1), u(2) * u(2), 2 * u(0) * u(1), 2 * u(0) * u(2), 2 * u(1) * u(2), u(0), u(1), u(2), 1.0;
    target(i) = -u(0) * u(0);
  }
  const Eigen::VectorXd beta = design.colPivHouseholderQr().solve(target);
  Matrix3 a;
  a << 1.0, beta(2), beta(3), beta(2), beta(0), beta(4), beta(3), beta(4), beta(1);
  const Vector3 b = beta.segment<3>(5);
  // q(u) = (u - u0)^T A (u - u0) - k: the ellipsoid (y - o)^T A (y - o) = k s^2, o = mean + s u0.
  const Vector3 u0 = -0.5 * a.inverse() * b;
  const double k = u0.dot(a * u0) - beta(8);
  return {mean + s * u0, a * (field * field / (k * s * s))};
}

TEST(Merayo, IsTheLinearLeastSquaresFitWithA11One) {
  for (const int seed : {1, 2, 3}) {
    const Recording rec = noisy_sphere(seed);
    const SolverSummary<3> s = merayo().solve(rec.raw, with_field(kField, FitKind::kFull));
    ASSERT_TRUE(s.converged()) << s.BriefReport();
    EXPECT_EQ(s.iterations, 1);  // one linear solve, no iteration
    const auto [offset, metric] = least_squares_with_a11_one(rec.raw, kField);
    EXPECT_LT((s.calibration.offset - offset).norm() / kField, 1e-9) << "seed " << seed;
    EXPECT_LT(relative_metric_error(s.calibration.metric(), metric), 1e-9) << "seed " << seed;
    // It is the fit of its own normalisation, not the truth: the noise moves it by far more.
    EXPECT_GT(relative_metric_error(s.calibration.metric(), rec.truth.calibration().metric()), 1e-4);
  }
}

// At 0.1 % noise on 2000 samples the algebraic fit's bias is far below its spread: each parameter lies within
// 4 standard deviations of the Cramer-Rao bound (a miss has probability 6e-5 per parameter for an efficient
// solver; registry's FullSolversReachTheCramerRaoBoundOnTheFullSphere measures the efficiency over trials).
TEST(Merayo, RecoversTheCalibrationWithinTheCramerRaoBound) {
  const double sigma = 0.001 * kField;
  for (const int seed : {11, 12}) {
    const Recording rec = noisy_sphere(seed, sigma, 2000);
    const SolverSummary<3> s = merayo().solve(rec.raw, with_field(kField, FitKind::kFull));
    ASSERT_TRUE(s.converged()) << s.BriefReport();
    SCOPED_TRACE(fmt::format("seed {}", seed));
    expect_within_cramer_rao(s.calibration, rec, sigma, 4.0);
  }
}

// With A = a I and a = A11 = 1 the regression is |y|^2 + b^T y + c ~ 0: the algebraic sphere fit, which is
// what the sphere solver minimises (solvers/sphere.cpp).
TEST(Merayo, EyeFitIsTheSphereFit) {
  const Recording rec = noisy_sphere(4);
  const SolverSummary<3> eye = merayo().solve(rec.raw, with_field(kField, FitKind::kOffsetOnly));
  const SolverSummary<3> sphere = find_solver("sphere").solve(rec.raw, with_field(kField, FitKind::kOffsetOnly));
  ASSERT_TRUE(eye.converged() && sphere.converged()) << eye.BriefReport() << " / " << sphere.BriefReport();
  EXPECT_LT((eye.calibration.offset - sphere.calibration.offset).norm() / kField, 1e-12);
  EXPECT_LT(relative_metric_error(eye.calibration.metric(), sphere.calibration.metric()), 1e-12);
  const Matrix3 w = eye.calibration.compensation_matrix;
  EXPECT_LT((w - w(0, 0) * Matrix3::Identity()).norm(), 1e-12 * w(0, 0));  // W = g I
}

// The diagonal fit keeps W diagonal, and is exact where the sensor has per-axis gains only.
TEST(Merayo, DiagonalFitHasADiagonalW) {
  const Recording rec = record(scenario_doc(FitKind::kDiagonal, kField, {{"samples", 300}}));
  const SolverSummary<3> s = merayo().solve(rec.raw, with_field(kField, FitKind::kDiagonal));
  ASSERT_TRUE(s.converged()) << s.BriefReport();
  const Matrix3 w = s.calibration.compensation_matrix;
  EXPECT_LT((w - Matrix3(w.diagonal().asDiagonal())).norm(), 1e-12 * w.norm());
  EXPECT_LT(relative_offset_error(s.calibration, rec.truth), 1e-9);
  EXPECT_LT(relative_metric_error(s.calibration.metric(), rec.truth.calibration().metric()), 1e-9);
}

TEST(Merayo, RefusesTooFewAndDegenerateSamplesAndOptionsItLacks) {
  for (const FitKind kind : merayo().fit_kinds()) {
    const int unknowns = fit_unknowns(kind, 3);
    const Recording rec = record(scenario_doc(kind, kField, {{"samples", unknowns - 1}}));
    const SolverSummary<3> s = merayo().solve(rec.raw, with_field(kField, kind));
    EXPECT_EQ(s.status, SolverStatus::kInvalidInput) << fit_kind_name(kind);
    EXPECT_TRUE(contains(s.message, fmt::format("{} samples are too few for a {} fit, which has {} unknowns",
                                                unknowns - 1, fit_kind_name(kind), unknowns)))
        << s.message;
  }
  const Recording level_turn = record(scenario_doc(FitKind::kFull, kField, {{"pattern", "planar"}, {"samples", 200}}));
  const SolverSummary<3> plane = merayo().solve(level_turn.raw, with_field(kField, FitKind::kFull));
  EXPECT_EQ(plane.status, SolverStatus::kInvalidInput);
  EXPECT_TRUE(contains(plane.message, "samples span a plane")) << plane.message;
  // It has no options of its own: the noise sigma of als or twostep is refused by name.
  const Recording rec = noisy_sphere(5);
  const SolverSummary<3> option = merayo().solve(rec.raw, with_field(kField, FitKind::kFull, {"sigma=0.5"}));
  EXPECT_EQ(option.status, SolverStatus::kInvalidInput);
  EXPECT_TRUE(contains(option.message, "method 'merayo' has no option 'sigma'")) << option.message;
}

}  // namespace
}  // namespace magbench
