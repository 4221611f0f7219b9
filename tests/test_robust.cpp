// The robust solver (solvers/robust.cpp, docs/algorithms.md#robust): on gross outliers it lands where a fit
// of the inliers alone lands, reads the noise off the residuals, says how many samples it rejected, and
// refuses what it cannot fit. Its registry-wide properties (exact recovery, rotation, units, the bound on
// clean data): tests/test_registry.cpp.
#include <gtest/gtest.h>

#include <algorithm>

#include "magbench/solvers/registry.hpp"
#include "magbench/solvers/robust.hpp"
#include "tests/solver_support.hpp"

namespace magbench {
namespace {

double diagnostic(const SolverSummary<3>& s, const std::string& key) {
  const auto it =
      std::find_if(s.diagnostics.begin(), s.diagnostics.end(), [&](const auto& d) { return d.first == key; });
  EXPECT_NE(it, s.diagnostics.end()) << key;
  return it == s.diagnostics.end() ? -1.0 : it->second;
}

// The outliers experiment's recording (bench/experiments/outliers.json): full sphere, N = 1000, noise 0.5 %
// of the field, here 20 % gross errors (10 sigma to half the field).
json outlier_doc(int seed, double share) {
  json doc = noisy_doc({{"samples", 1000}}, 0.25, seed);
  doc["noise"]["outlier_fraction"] = share;
  return doc;
}

Samples<3> inliers_of(const Recording& rec) {
  Samples<3> out(3, rec.raw.cols() - static_cast<Eigen::Index>(rec.outlier_indices.size()));
  Eigen::Index k = 0;
  for (Eigen::Index i = 0; i < rec.raw.cols(); ++i) {
    if (!std::binary_search(rec.outlier_indices.begin(), rec.outlier_indices.end(), static_cast<int>(i)))
      out.col(k++) = rec.raw.col(i);
  }
  return out;
}

// Against ceres on the inliers alone (an oracle told which samples are outliers): robust's calibration is
// within a fraction of the inliers' Cramer-Rao bound of it, while least squares of every sample is many bounds
// off the truth.
TEST(Robust, TwentyPercentGrossOutliersCostNoMoreThanTheInliersAlone) {
  const Solver& robust = find_solver("robust");
  for (const int seed : {11, 12, 13}) {
    const Recording rec = record(outlier_doc(seed, 0.2));
    ASSERT_EQ(rec.outlier_indices.size(), 200u);
    const Samples<3> inliers = inliers_of(rec);
    const Truth& truth = rec.truth;
    Samples<3> inlier_noise_free(3, inliers.cols());
    {
      const Samples<3> all = truth.noise_free_readings(rec.body_field);
      Eigen::Index k = 0;
      for (Eigen::Index i = 0; i < all.cols(); ++i) {
        if (!std::binary_search(rec.outlier_indices.begin(), rec.outlier_indices.end(), static_cast<int>(i)))
          inlier_noise_free.col(k++) = all.col(i);
      }
    }
    const CramerRaoBound bound = cramer_rao_bound(truth.calibration(), inlier_noise_free, 0.25);
    ASSERT_TRUE(bound.valid);
    const SolverOptions options = with_field(kField, FitKind::kFull);
    const SolverSummary<3> s = robust.solve(rec.raw, options);
    ASSERT_TRUE(s.converged()) << s.BriefReport();
    const SolverSummary<3> oracle = find_solver("ceres").solve(inliers, options);
    ASSERT_TRUE(oracle.converged());
    const SolverSummary<3> plain = find_solver("als").solve(rec.raw, options);
    ASSERT_TRUE(plain.converged());
    const auto shape = [](const Matrix3& m) -> Matrix3 { return m / std::cbrt(m.determinant()); };
    EXPECT_LT((s.calibration.offset - oracle.calibration.offset).norm(), 0.5 * bound.offset_rms) << seed;
    EXPECT_LT(relative_metric_error(shape(s.calibration.metric()), shape(oracle.calibration.metric())),
              0.5 * bound.shape_rms)
        << seed;
    EXPECT_GT((plain.calibration.offset - truth.offset).norm(), 5.0 * bound.offset_rms) << seed << ": no outliers?";
    // It rejected about the outliers, and no more: a few gross errors lie along the ellipsoid (tangential, so
    // harmless) and stay, and 3.5 sd rejects about 0.05 % of the inliers.
    const double rejected = diagnostic(s, "rejected_samples");
    EXPECT_GE(rejected, 0.8 * 200) << seed;
    EXPECT_LE(rejected, 200 + 3) << seed;
    EXPECT_DOUBLE_EQ(diagnostic(s, "rejected_share"), rejected / 1000.0);
    // The noise, which it was not told, from the kept samples' residuals (about +-5 % for 800 samples).
    EXPECT_NEAR(diagnostic(s, "residual_sigma"), 0.25, 0.025) << seed;
    EXPECT_EQ(diagnostic(s, "kept_set_settled"), 1.0);
    ASSERT_TRUE(s.refinement.has_value()) << "the kept samples are refined by ceres";
    EXPECT_EQ(s.refinement->initialisation, "als");
    ASSERT_TRUE(s.uncertainty.has_value());
  }
}

TEST(Robust, CleanDataLoseNothingAndNoiseFreeDataKeepEverySample) {
  const Solver& robust = find_solver("robust");
  const Recording noisy = record(outlier_doc(21, 0.0));
  const SolverSummary<3> s = robust.solve(noisy.raw, with_field(kField, FitKind::kFull));
  ASSERT_TRUE(s.converged());
  EXPECT_LE(diagnostic(s, "rejected_samples"), 3.0) << "3.5 sd rejects about 0.05 % of Gaussian samples";
  json exact = noisy_doc({{"samples", 300}}, 0.0, 22);
  const Recording clean = record(exact);
  const SolverSummary<3> e = robust.solve(clean.raw, with_field(kField, FitKind::kFull));
  ASSERT_TRUE(e.converged());
  EXPECT_EQ(diagnostic(e, "rejected_samples"), 0.0) << "round-off is not noise";
  EXPECT_LT(relative_offset_error(e.calibration, clean.truth), 1e-9);
}

TEST(Robust, TheSameBytesOnEveryRunAndTheOptionsTakeEffect) {
  const Solver& robust = find_solver("robust");
  const Recording rec = record(outlier_doc(31, 0.1));
  const SolverOptions options = with_field(kField, FitKind::kFull);
  const SolverSummary<3> a = robust.solve(rec.raw, options), b = robust.solve(rec.raw, options);
  ASSERT_TRUE(a.converged());
  EXPECT_EQ(a.calibration.offset, b.calibration.offset);
  EXPECT_EQ(a.calibration.compensation_matrix, b.calibration.compensation_matrix);
  // refine=none: als' own fit of the kept samples, no Ceres report; a looser threshold keeps more.
  RobustOptions typed;
  typed.refine = RobustOptions::Refinement::kNone;
  typed.threshold = 6.0;
  SolverOptions none = options;
  set_method_options(none, typed);
  const SolverSummary<3> n = robust.solve(rec.raw, none);
  ASSERT_TRUE(n.converged()) << n.BriefReport();
  EXPECT_FALSE(n.refinement.has_value());
  EXPECT_LT(diagnostic(n, "rejected_samples"), diagnostic(a, "rejected_samples"));
  // max_rounds=1: one fit of every sample judges them, and the set is not known to have settled.
  SolverOptions once = options;
  once.method_options = {"max_rounds=1"};
  const SolverSummary<3> o = robust.solve(rec.raw, once);
  ASSERT_TRUE(o.converged());
  EXPECT_EQ(o.iterations, 1);
  EXPECT_EQ(diagnostic(o, "kept_set_settled"), 0.0);
  EXPECT_GT(a.iterations, 1);
}

TEST(Robust, RefusesWhatItCannotFitWithTheReason) {
  const Solver& robust = find_solver("robust");
  const Recording rec = record(outlier_doc(41, 0.05));
  SolverOptions eye = with_field(kField, FitKind::kOffsetOnly);
  const SolverSummary<3> e = robust.solve(rec.raw, eye);
  EXPECT_EQ(e.status, SolverStatus::kInvalidInput);
  EXPECT_TRUE(contains(e.message, "does not fit 'eye'")) << e.message;
  const SolverSummary<3> few = robust.solve(Samples<3>(rec.raw.leftCols(5)), with_field(kField, FitKind::kFull));
  EXPECT_EQ(few.status, SolverStatus::kInvalidInput) << few.BriefReport();
  SolverOptions bad = with_field(kField, FitKind::kFull);
  bad.method_options = {"threshold=1"};
  const SolverSummary<3> t = robust.solve(rec.raw, bad);
  EXPECT_EQ(t.status, SolverStatus::kInvalidInput);
  EXPECT_TRUE(contains(t.message, "threshold")) << t.message;
  RobustOptions typed;
  typed.init = "robust";
  std::string why;
  EXPECT_FALSE(typed.IsValid(&why)) << "it cannot start from itself";
  EXPECT_TRUE(contains(why, "init")) << why;
}

}  // namespace
}  // namespace magbench
