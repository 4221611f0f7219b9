// The vector moment pass (solvers/moment_pass.hpp): the same bits on every instruction set this CPU can run
// and with any thread count, the sequential sums to round-off, and the same calibrations whatever
// SolverOptions::threads says.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <sstream>

#include "magbench/compare/check.hpp"
#include "magbench/io/csv.hpp"
#include "magbench/solvers/moment_pass.hpp"
#include "magbench/solvers/registry.hpp"
#include "tests/test_support.hpp"

namespace magbench {
namespace {

using Sums = std::array<double, kMonomialSums>;

// The monomials of one normalised sample, in the pass's order and with its products (moment_pass.hpp).
Sums terms_of(double x, double y, double z) {
  const double xx = x * x, yy = y * y, zz = z * z, xy = x * y, xz = x * z, yz = y * z;
  return {x,       y,       z,       xx,      xy,      xz,      yy,      yz,      zz,      xx * x,  xx * y,  xx * z,
          xy * y,  xy * z,  xz * z,  yy * y,  yy * z,  yz * z,  zz * z,  xx * xx, xx * xy, xx * xz, xx * yy, xx * yz,
          xx * zz, xy * yy, xy * yz, xy * zz, xz * zz, yy * yy, yy * yz, yy * zz, yz * zz, zz * zz};
}

// The sums as the kernel made them before issue 17: one sequential sum per monomial, sample after sample,
// and beside them the sums of the terms' magnitudes, which bound what any order can change.
void sequential_sums(const Samples<3>& y, const Vector3& centre, double inverse_scale, Sums& sums, Sums& magnitudes) {
  sums.fill(0.0);
  magnitudes.fill(0.0);
  for (Eigen::Index i = 0; i < y.cols(); ++i) {
    const Sums t = terms_of((y(0, i) - centre(0)) * inverse_scale, (y(1, i) - centre(1)) * inverse_scale,
                            (y(2, i) - centre(2)) * inverse_scale);
    for (std::size_t k = 0; k < t.size(); ++k) {
      sums[k] += t[k];
      magnitudes[k] += std::abs(t[k]);
    }
  }
}

std::vector<MomentPassIsa> supported_isas() {
  std::vector<MomentPassIsa> isas;
  for (const MomentPassIsa isa : {MomentPassIsa::kPortable, MomentPassIsa::kAvx2, MomentPassIsa::kAvx512}) {
    if (moment_pass_isa_supported(isa)) isas.push_back(isa);
  }
  return isas;
}

TEST(MomentPass, DispatchesToASupportedVariant) {
  EXPECT_TRUE(moment_pass_isa_supported(moment_pass_dispatched_isa()));
  EXPECT_TRUE(moment_pass_isa_supported(MomentPassIsa::kPortable));
  // The widest supported is chosen.
  if (moment_pass_isa_supported(MomentPassIsa::kAvx512)) {
    EXPECT_EQ(moment_pass_dispatched_isa(), MomentPassIsa::kAvx512);
  }
}

// Every variant gives the same bits, at sizes around the lanes, the block and the chunk (tails padded).
TEST(MomentPass, EveryInstructionSetGivesTheSameBits) {
  const Samples<3> all = timing_samples(3 * static_cast<int>(kMomentChunkSamples) + 77);
  const Vector3 centre = all.col(0);
  for (const Eigen::Index n : {Eigen::Index{1}, Eigen::Index{7}, Eigen::Index{8}, Eigen::Index{9}, Eigen::Index{255},
                               Eigen::Index{257}, kMomentChunkSamples - 1, kMomentChunkSamples + 1, all.cols()}) {
    const Samples<3> y = all.leftCols(n);
    const Sums portable = sum_monomials(y, centre, 0.7, 1, MomentPassIsa::kPortable);
    for (const MomentPassIsa isa : supported_isas()) {
      EXPECT_EQ(sum_monomials(y, centre, 0.7, 1, isa), portable) << moment_pass_isa_name(isa) << " N = " << n;
    }
    EXPECT_EQ(sum_monomials(y, centre, 0.7, 1), portable) << "dispatched, N = " << n;
  }
}

// Chunks are fixed by the samples, not by the threads: 1, 2, 3 and 7 threads give the same bits, also with more
// threads than chunks.
TEST(MomentPass, AnyThreadCountGivesTheSameBits) {
  const Samples<3> y = timing_samples(200000);
  const Vector3 centre = y.col(0);
  const Sums one = sum_monomials(y, centre, 1.0, 1);
  for (const int threads : {2, 3, 7}) EXPECT_EQ(sum_monomials(y, centre, 1.0, threads), one) << threads;
  const Samples<3> small = y.leftCols(kMomentChunkSamples + 5);  // 2 chunks
  EXPECT_EQ(sum_monomials(small, centre, 1.0, 7), sum_monomials(small, centre, 1.0, 1));
  EXPECT_EQ(sum_monomials(Samples<3>(3, 0), centre, 1.0, 3), Sums{});
  Moments<3> m1, m7;
  ASSERT_TRUE(normalised_moments<3>(y, m1, Precision::kDouble, 1));
  ASSERT_TRUE(normalised_moments<3>(y, m7, Precision::kDouble, 7));
  EXPECT_EQ(m1.sums, m7.sums);
  EXPECT_EQ(m1.centre, m7.centre);
  EXPECT_EQ(m1.scale, m7.scale);
}

// The fixed order against the sequential sums it replaced, about the first sample (as normalised_moments sums
// them) and about the mean: each sum within the error bound of sequential summation, (N - 1) u sum |term|
// (Higham, Accuracy and Stability of Numerical Algorithms, 2nd ed., eq. (4.4); the fixed order's own bound is
// far smaller), u = 2^-53. A dropped or repeated sample would be off by about 1/N of the sum. The measured
// deviations (RecordProperty, relative to sum |term|) are in docs/algorithms.md#moment-pass-order.
TEST(MomentPass, MatchesTheSequentialSumsToRoundOff) {
  std::vector<std::pair<std::string, Samples<3>>> recordings;
  recordings.emplace_back("timing", timing_samples(200000));
  recordings.emplace_back("qmc5883l", read_samples(testing::kQmc, {{"mx", "my", "mz"}}).values);
  recordings.emplace_back("accmag", read_samples(testing::kAccMag, {{"mx", "my", "mz"}}).values);
  recordings.emplace_back(
      "px4",
      read_samples(testing::kSource + "/tests/data/px4/mag_calibration_test_data.csv", {{"mx", "my", "mz"}}).values);
  for (const auto& [name, y] : recordings) {
    Vector3 mean;
    double scale = 1.0;
    centre_and_scale<3>(y, mean, scale);
    const double bound = static_cast<double>(y.cols() - 1) * 0x1p-53;
    for (const auto& [centre, inverse_scale] : {std::pair<Vector3, double>{y.col(0), 1.0}, {mean, 1.0 / scale}}) {
      Sums expected, magnitudes;
      sequential_sums(y, centre, inverse_scale, expected, magnitudes);
      const Sums got = sum_monomials(y, centre, inverse_scale, 1);
      double worst = 0.0;
      for (std::size_t k = 0; k < got.size(); ++k) {
        const double deviation = std::abs(got[k] - expected[k]) / magnitudes[k];
        EXPECT_LE(deviation, bound) << name << " sum " << k;
        worst = std::max(worst, deviation);
      }
      std::ostringstream text;
      text << std::scientific << std::setprecision(2) << worst;
      RecordProperty(name + (inverse_scale == 1.0 ? "_about_first_sample" : "_about_mean"), text.str());
    }
  }
}

// Every single-pass solver (the benchmarks' calibrate/<solver>/1000000/threads:2) gives the same calibration,
// bit for bit, with 1, 2, 3 and 7 threads.
TEST(MomentPass, EverySinglePassSolverGivesTheSameCalibrationWithAnyThreads) {
  const Samples<3> y = timing_samples(200000);
  int solvers = 0;
  for (const auto& solver : registered_solvers()) {
    if (!solver->supports_spatial() || !solver->reads_samples_once() || solver->working_units() != nullptr) continue;
    ++solvers;
    SolverOptions options;
    const SolverSummary<3> one = solver->solve(y, options);
    ASSERT_TRUE(one.converged()) << solver->name() << ": " << one.message;
    for (const int threads : {2, 3, 7}) {
      options.threads = threads;
      const SolverSummary<3> many = solver->solve(y, options);
      EXPECT_EQ(many.calibration.offset, one.calibration.offset) << solver->name() << " " << threads;
      EXPECT_EQ(many.calibration.compensation_matrix, one.calibration.compensation_matrix) << solver->name();
      EXPECT_EQ(many.calibration.field_norm, one.calibration.field_norm) << solver->name();
      EXPECT_EQ(many.iterations, one.iterations) << solver->name();
    }
  }
  EXPECT_GE(solvers, 6);  // sphere, iterative, merayo, ellipsoid, als, twostep
}

TEST(MomentPass, ThreadsOutsideTheirRangeAreRefused) {
  SolverOptions options;
  std::string why;
  EXPECT_TRUE(options.IsValid(&why)) << why;
  options.threads = 0;
  EXPECT_FALSE(options.IsValid(&why));
  EXPECT_TRUE(testing::contains(why, "threads")) << why;
  options.threads = kMaxThreads + 1;
  EXPECT_FALSE(options.IsValid(&why));
  options.threads = kMaxThreads;
  EXPECT_TRUE(options.IsValid(&why)) << why;
}

}  // namespace
}  // namespace magbench
