// The `motioncal` solver: MotionCal's count conversion, buffer and replacement rule, solver choice, fit-error
// acceptance and maths (solvers/motioncal.hpp, docs/firmware-motioncal.md).
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <numbers>
#include <string>

#include "magbench/simulate/simulator.hpp"
#include "magbench/solvers/motioncal.hpp"
#include "magbench/solvers/registry.hpp"
#include "test_support.hpp"

namespace magbench {
namespace {

using nlohmann::json;
using testing::read_text;
using testing::run_magbench;
using testing::ScratchDir;
using testing::shell_quoted;
using testing::write_text;

const Matrix3 kDistortion = (Matrix3() << 1.10, 0.03, -0.02, 0.03, 0.92, 0.01, -0.02, 0.01, 1.04).finished();
const Vector3 kOffset(12.0, -8.0, 20.0);

// n readings (uT) of a 50 uT field on the Fibonacci lattice of n directions, visited in the order k * 7919 mod
// n (so that coverage grows over the stream), through raw = offset + D field.
Samples<3> sphere_stream(int n, const Vector3& offset = kOffset, const Matrix3& distortion = kDistortion) {
  Samples<3> samples(3, n);
  for (int k = 0; k < n; k++) {
    const int i = static_cast<int>((static_cast<long long>(k) * 7919) % n);
    const double z = 1.0 - (2.0 * i + 1.0) / n, r = std::sqrt(1.0 - z * z);
    const double phi = i * std::numbers::pi * (3.0 - std::sqrt(5.0));
    const Vector3 u(50.0 * r * std::cos(phi), 50.0 * r * std::sin(phi), 50.0 * z);
    samples.col(k) = offset + distortion * u;
  }
  return samples;
}

SolverSummary<3> solve_motioncal(const Samples<3>& samples, std::optional<FitKind> kind = std::nullopt,
                                 const std::string& units = "uT") {
  SolverOptions options;
  options.data_units = units;
  options.fit_kind = kind;
  return find_solver("motioncal").solve(samples, options);
}

std::string firmware_word(const SolverSummary<3>& summary, const std::string& key) {
  for (const auto& [k, v] : summary.firmware->words) {
    if (k == key) return v;
  }
  return "(absent)";
}

double value(const SolverSummary<3>& summary, const std::string& key) {
  for (const auto& [k, v] : summary.firmware->values) {
    if (k == key) return v(0, 0);
  }
  for (const auto& [k, c] : summary.firmware->counts) {
    if (k == key) return static_cast<double>(c);
  }
  return std::nan("");
}

std::string csv_of(const Samples<3>& samples, double factor = 1.0) {
  std::string text = "x,y,z\n";
  for (Eigen::Index i = 0; i < samples.cols(); ++i) {
    text += fmt::format("{:.17g},{:.17g},{:.17g}\n", factor * samples(0, i), factor * samples(1, i),
                        factor * samples(2, i));
  }
  return text;
}

TEST(MotionCalCounts, TruncatedTowardZeroInTenthsOfAMicrotesla) {
  using motioncal::CountRounding;
  using motioncal::to_counts;
  EXPECT_EQ(to_counts(12.34, CountRounding::kTruncate), 123);
  EXPECT_EQ(to_counts(-12.39, CountRounding::kTruncate), -123);  // toward zero, as int(x*10)
  EXPECT_EQ(to_counts(-12.39, CountRounding::kNearest), -124);
  EXPECT_EQ(to_counts(0.1, CountRounding::kTruncate), 1);  // 0.1f * 10 rounds to exactly 1 in float
  EXPECT_EQ(to_counts(-0.05, CountRounding::kTruncate), 0);
  bool wrapped = true;
  EXPECT_EQ(to_counts(3276.7, CountRounding::kTruncate, &wrapped), 32767);
  EXPECT_FALSE(wrapped);
  EXPECT_EQ(to_counts(-3276.8, CountRounding::kTruncate, &wrapped), -32768);
  EXPECT_FALSE(wrapped);
  // beyond int16 the GUI's parser stores modulo 2^16 (its range check can never be true)
  EXPECT_EQ(to_counts(3276.8, CountRounding::kTruncate, &wrapped), -32768);
  EXPECT_TRUE(wrapped);
  EXPECT_EQ(to_counts(-3276.9, CountRounding::kTruncate, &wrapped), 32767);
  EXPECT_TRUE(wrapped);
}

TEST(MotionCalRandom, IsGlibcRandomFromItsDefaultSeed) {
  // glibc's random() without srandom: the well-known 1804289383, 846930886, ...
  motioncal::GlibcRandom random;
  for (const std::int32_t expected : {1804289383, 846930886, 1681692777, 1714636915, 1957747793, 424238335}) {
    EXPECT_EQ(random.next(), expected);
  }
}

TEST(MotionCalBuffer, FillsInFileOrderThenNeverExceedsItsCapacity) {
  const Samples<3> samples = sphere_stream(2000);
  const std::vector<Eigen::Index> first = motioncal_buffer(samples.leftCols(600));
  ASSERT_EQ(first.size(), 600U);
  for (std::size_t i = 0; i < first.size(); ++i) EXPECT_EQ(first[i], static_cast<Eigen::Index>(i));
  const std::vector<Eigen::Index> held = motioncal_buffer(samples);
  EXPECT_EQ(held.size(), 650U);
  std::vector<Eigen::Index> sorted = held;
  std::sort(sorted.begin(), sorted.end());
  EXPECT_EQ(std::adjacent_find(sorted.begin(), sorted.end()), sorted.end()) << "an input sample held twice";
  EXPECT_EQ(motioncal_buffer(samples, 100).size(), 100U);
  EXPECT_THROW(motioncal_buffer(samples, 0), InputError);
}

TEST(MotionCalBuffer, AFullBufferOverwritesOneOfItsClosestPair) {
  // 650 readings far apart but for two (slots 10 and 20) a tenth of a microtesla apart: the 651st reading
  // takes one of those two slots (choose_discard_magcal; the first discard is never the field-error rule).
  Samples<3> samples = sphere_stream(651);
  samples.col(20) = samples.col(10) + Vector3(0.1, 0.0, 0.0);
  const std::vector<Eigen::Index> held = motioncal_buffer(samples);
  ASSERT_EQ(held.size(), 650U);
  const bool slot10 = held[10] == 650 && held[20] == 20, slot20 = held[20] == 650 && held[10] == 10;
  EXPECT_TRUE(slot10 || slot20) << "slot 10 holds " << held[10] << ", slot 20 holds " << held[20];
  for (int i = 0; i < 650; ++i) {
    if (i != 10 && i != 20) {
      EXPECT_EQ(held[static_cast<std::size_t>(i)], i);
    }
  }
}

TEST(MotionCalBuffer, WithGoodCoverageTheWorstFittingReadingGoes) {
  // A full, well-covered buffer (gap error under 25 %) with one reading 30 uT off the sphere: within a few
  // dozen replacements the field-error rule picks it, and the closest-pair rule would never have.
  Samples<3> samples = sphere_stream(650);
  const Vector3 outlier = kOffset + kDistortion * Vector3(0.0, 0.0, 80.0);
  samples.col(300) = outlier;
  const Samples<3> more = sphere_stream(700, kOffset + Vector3(0.05, 0.05, 0.05));
  Samples<3> stream(3, 650 + 60);
  stream << samples, more.leftCols(60);
  motioncal::Stream fed(motioncal::StreamOptions{});
  for (Eigen::Index i = 0; i < stream.cols(); ++i) {
    std::int16_t counts[3];
    for (int k = 0; k < 3; ++k) counts[k] = motioncal::to_counts(stream(k, i), motioncal::CountRounding::kTruncate);
    fed.add(counts, i);
    if (i == 650) {
      EXPECT_EQ(fed.slot_sources()[300], 300) << "gone at the first replacement";
    }
  }
  EXPECT_GE(fed.replacements_worst_fit(), 1);
  EXPECT_NE(fed.slot_sources()[300], 300) << "the reading off the sphere is still held";
}

TEST(MotionCalChoice, SolverByCountAtEveryTwentiethReading) {
  using motioncal::choose_solver;
  EXPECT_EQ(choose_solver(39, 0), 0);
  EXPECT_EQ(choose_solver(40, 0), 4);
  EXPECT_EQ(choose_solver(99, 0), 4);
  EXPECT_EQ(choose_solver(100, 0), 7);
  EXPECT_EQ(choose_solver(149, 0), 7);
  EXPECT_EQ(choose_solver(150, 0), 10);
  EXPECT_EQ(choose_solver(149, 10), 0);  // forced: still its own minimum
  EXPECT_EQ(choose_solver(150, 10), 10);
  EXPECT_EQ(choose_solver(650, 4), 4);

  // Runs happen at readings 20, 40, ...: 159 readings last ran at 140 (7-element), 160 at 160.
  const SolverSummary<3> at159 = solve_motioncal(sphere_stream(159));
  ASSERT_TRUE(at159.converged()) << at159.message;
  EXPECT_EQ(firmware_word(at159, "solver"), "7-element");
  EXPECT_EQ(firmware_word(at159, "choice"), "automatic");
  EXPECT_NE(firmware_word(at159, "fallback").find("fewer than the 150"), std::string::npos)
      << firmware_word(at159, "fallback");
  EXPECT_EQ(value(at159, "samples_fitted"), 140);
  const SolverSummary<3> at160 = solve_motioncal(sphere_stream(160));
  EXPECT_EQ(firmware_word(at160, "solver"), "10-element");
  EXPECT_EQ(firmware_word(at160, "fallback"), "none");
  EXPECT_EQ(firmware_word(solve_motioncal(sphere_stream(59)), "solver"), "4-element");

  const SolverSummary<3> at39 = solve_motioncal(sphere_stream(39));
  EXPECT_EQ(at39.status, SolverStatus::kNumericalFailure);
  EXPECT_NE(at39.message.find("needs 40 samples"), std::string::npos) << at39.message;
}

TEST(MotionCalChoice, FitForcesOneSolver) {
  const Samples<3> samples = sphere_stream(1000);
  const SolverSummary<3> eye = solve_motioncal(samples, FitKind::kOffsetOnly);
  ASSERT_TRUE(eye.converged()) << eye.message;
  EXPECT_EQ(firmware_word(eye, "solver"), "4-element");
  EXPECT_EQ(firmware_word(eye, "choice"), "forced by --fit eye");
  EXPECT_TRUE(eye.firmware->values[1].second.isIdentity());  // invW
  const SolverSummary<3> diag = solve_motioncal(samples, FitKind::kDiagonal);
  EXPECT_EQ(firmware_word(diag, "solver"), "7-element");
  const Matrix3 diag_w = diag.firmware->values[1].second;
  EXPECT_TRUE(diag_w.isDiagonal());
  EXPECT_FALSE(diag_w.isIdentity(1e-3));
  const SolverSummary<3> full_too_few = solve_motioncal(sphere_stream(149), FitKind::kFull);
  EXPECT_EQ(full_too_few.status, SolverStatus::kNumericalFailure);
  EXPECT_NE(full_too_few.message.find("10-element fit needs 150"), std::string::npos) << full_too_few.message;
}

TEST(MotionCalFit, MatchesTheFirmwareOnAWorkedExample) {
  // MotionCal's own magcal.c, matrix.c, rawdata.c and quality.c @c24740c, compiled outside this repository and
  // fed this stream one reading a time with a redraw after each, end with these floats (printed %.9g).
  const SolverSummary<3> summary = solve_motioncal(sphere_stream(1000));
  ASSERT_TRUE(summary.converged()) << summary.message;
  const auto& values = summary.firmware->values;
  const Eigen::MatrixXd v = values[0].second, w = values[1].second;
  EXPECT_EQ(static_cast<float>(v(0)), 11.9971237F);
  EXPECT_EQ(static_cast<float>(v(1)), -7.99736786F);
  EXPECT_EQ(static_cast<float>(v(2)), 19.9950428F);
  EXPECT_EQ(static_cast<float>(w(0, 0)), 0.92547977F);
  EXPECT_EQ(static_cast<float>(w(0, 1)), -0.0304642133F);
  EXPECT_EQ(static_cast<float>(w(0, 2)), 0.0181829184F);
  EXPECT_EQ(static_cast<float>(w(1, 1)), 1.10617411F);
  EXPECT_EQ(static_cast<float>(w(1, 2)), -0.011315614F);
  EXPECT_EQ(static_cast<float>(w(2, 2)), 0.97815609F);
  EXPECT_EQ(static_cast<float>(value(summary, "B")), 50.7659302F);
  EXPECT_EQ(static_cast<float>(value(summary, "fit_error")), 0.134470865F);
  EXPECT_EQ(value(summary, "samples_in_buffer"), 650);
}

TEST(MotionCalFit, ASimulatedSphereGivesTheTruth) {
  // 50 uT, every error term, no noise: only the 0.1 uT counts (truncated) stand between fit and truth.
  const Recording rec = simulate(scenario_from_json({{"units", "uT"},
                                                     {"field", {{"magnitude", 50.0}}},
                                                     {"sensor",
                                                      {{"scale_factors", {1.08, 0.95, 1.03}},
                                                       {"nonorthogonality_deg", {1.5, -1.0, 2.0}},
                                                       {"hard_iron", {12.0, -8.0, 20.0}}}},
                                                     {"sampling", {{"samples", 2000}}}},
                                                    "test"));
  const SolverSummary<3> summary = solve_motioncal(rec.raw);
  ASSERT_TRUE(summary.converged()) << summary.message;
  EXPECT_EQ(firmware_word(summary, "solver"), "10-element");
  EXPECT_LT((summary.calibration.offset - rec.truth.offset).norm(), 0.02);  // uT: a fifth of a count
  const Matrix3 metric = summary.calibration.compensation_matrix.transpose() * summary.calibration.compensation_matrix;
  const Matrix3 truth_w = rec.truth.distortion_matrix.inverse();
  const Matrix3 truth = truth_w.transpose() * truth_w;
  const double norm = std::cbrt(metric.determinant()), truth_norm = std::cbrt(truth.determinant());
  EXPECT_LT((metric / norm - truth / truth_norm).norm(), 1e-3);  // the tolerance on normalised W^T W
}

TEST(MotionCalFit, NoAcceptedCalibrationOutsideTheEarthsFieldRange) {
  // A 10 uT field is outside MotionCal's 22 .. 67 uT: every trial is rejected, and so is the result.
  const SolverSummary<3> summary = solve_motioncal(sphere_stream(300) * 0.2);
  EXPECT_EQ(summary.status, SolverStatus::kNumericalFailure);
  EXPECT_NE(summary.message.find("outside 22 .. 67 uT"), std::string::npos) << summary.message;
}

TEST(MotionCalFit, ReadsTheDataInItsUnits) {
  // The same stream in nT: the same firmware numbers, the common offset in nT.
  const Samples<3> samples = sphere_stream(700);
  const SolverSummary<3> ut = solve_motioncal(samples), nt = solve_motioncal(samples * 1000.0, std::nullopt, "nT");
  ASSERT_TRUE(ut.converged() && nt.converged());
  EXPECT_EQ(ut.firmware->values[0].second, nt.firmware->values[0].second);
  EXPECT_LT((nt.calibration.offset - 1000.0 * ut.calibration.offset).norm(), 1e-6);
}

TEST(MotionCalCli, RefusesDataWithoutUnitsAndGivesTheSameBytes) {
  ScratchDir dir;
  const auto csv = dir / "sphere.csv";
  write_text(csv, csv_of(sphere_stream(800)));
  const auto refused = run_magbench(dir, "calibrate " + shell_quoted(csv) + " --method motioncal");
  EXPECT_EQ(refused.exit_code, 2);
  EXPECT_TRUE(refused.out.empty());
  EXPECT_NE(refused.err.find("--units"), std::string::npos) << refused.err;

  const auto first = run_magbench(dir, "calibrate " + shell_quoted(csv) + " --method motioncal --units uT");
  ASSERT_EQ(first.exit_code, 0) << first.err;
  const auto second = run_magbench(dir, "calibrate " + shell_quoted(csv) + " --method motioncal --units uT");
  EXPECT_EQ(first.out, second.out);
  const json out = json::parse(first.out);
  EXPECT_EQ(out["firmware"]["name"], "motioncal");
  EXPECT_EQ(out["firmware"]["solver"], "10-element");
  EXPECT_EQ(out["firmware"]["invW"].size(), 3U);

  const auto few = dir / "few.csv";
  write_text(few, csv_of(sphere_stream(30)));
  const auto failed = run_magbench(dir, "calibrate " + shell_quoted(few) + " --method motioncal --units uT");
  EXPECT_EQ(failed.exit_code, 1);
  EXPECT_TRUE(failed.out.empty());
  EXPECT_NE(failed.err.find("needs 40 samples"), std::string::npos) << failed.err;
}

}  // namespace
}  // namespace magbench
