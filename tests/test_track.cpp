// Online calibration: streaming moments against the batch, the issue's drift targets, and `magbench track`.
#include <gtest/gtest.h>

#include <fmt/format.h>

#include <algorithm>
#include <fstream>
#include <sstream>

#include "magbench/simulate/simulator.hpp"
#include "magbench/solvers/iterative.hpp"
#include "magbench/solvers/registry.hpp"
#include "magbench/solvers/streaming.hpp"
#include "test_support.hpp"

namespace magbench {
namespace {

using testing::run_magbench;
using testing::ScratchDir;
using testing::shell_quoted;

constexpr double kTumbleField = 50.0;  // uT, the tumble scenario's

// The drift experiment's recording (bench/experiments/drift.json: the tumble scenario, 50 Hz) at 8000
// samples, with the offset drifting by `ramp` (uT) over the recording along x. Its truth at sample i is
// hard iron + (i / (n - 1) - 1/2) ramp (simulate/simulator.cpp).
Recording drifting_tumble(int samples, double ramp) {
  std::ifstream in(testing::kScenarios + "tumble.json");
  nlohmann::json doc = nlohmann::json::parse(in);
  doc["sampling"]["samples"] = samples;
  if (ramp > 0.0) doc["drift"] = {{"offset", ramp}, {"direction", {1.0, 0.0, 0.0}}};
  return simulate(scenario_from_json(doc, "tumble.json"));
}

Vector3 truth_offset_at(const Recording& rec, double ramp, Eigen::Index i) {
  const double n = static_cast<double>(rec.raw.cols());
  return rec.truth.offset + (static_cast<double>(i) / (n - 1.0) - 0.5) * ramp * Vector3::UnitX();
}

// The streamed calibration after every sample of `raw`, with an optional ramp filter.
struct Tracked {
  SolverSummary<3> summary;
  Calibration<3> calibration;
};
Tracked track(const Samples<3>& raw, const std::string& method, double half_life, bool ramp_filter, int every = 100) {
  SolverOptions options;
  options.field_norm = kTumbleField;
  StreamingCalibrator<3> calibrator(find_solver(method), options, half_life);
  OffsetRampFilter<3> filter(half_life);
  Tracked out;
  for (Eigen::Index i = 0; i < raw.cols(); ++i) {
    if (ramp_filter) filter.update(raw.col(i));
    calibrator.update(raw.col(i));
    if ((i + 1) % every != 0 && i + 1 != raw.cols()) continue;
    out.summary = calibrator.current();
    if (ramp_filter && out.summary.converged())
      filter.set_shape(out.summary.calibration, calibrator.moments().samples());
  }
  out.calibration = ramp_filter ? filter.calibration() : out.summary.calibration;
  return out;
}

SolverOptions with_field() {
  SolverOptions options;
  options.field_norm = kTumbleField;
  return options;
}

double offset_error_share(const Vector3& estimate, const Vector3& truth) {
  return (estimate - truth).norm() / kTumbleField;
}

template <int Dim>
void expect_same_calibration(const Calibration<Dim>& a, const Calibration<Dim>& b, const std::string& what) {
  const double scale = b.field_norm;
  EXPECT_LT((a.offset - b.offset).norm(), 1e-9 * scale) << what;
  EXPECT_LT((a.compensation_matrix - b.compensation_matrix).norm(), 1e-9 * b.compensation_matrix.norm()) << what;
  EXPECT_NEAR(a.field_norm, b.field_norm, 1e-9 * scale) << what;
}

TEST(TrackStreaming, WithoutForgettingEverySolverThatStreamsGivesTheBatchAnswer) {
  const Recording rec = drifting_tumble(2000, 0.0);
  const Samples<2> planar = rec.raw.topRows<2>();  // an ellipse's worth of 2-D data for the planar versions
  for (const std::string method : {"als", "ellipsoid", "merayo", "iterative"}) {
    for (const std::string fit : {"full", "eye"}) {
      SolverOptions options;
      options.fit_kind = parse_fit_kind(fit);
      const Solver& solver = find_solver(method);
      StreamingCalibrator<3> calibrator(solver, options);
      for (Eigen::Index i = 0; i < rec.raw.cols(); ++i) calibrator.update(rec.raw.col(i));
      const SolverSummary<3> streamed = calibrator.current(), batch = solver.solve(rec.raw, options);
      ASSERT_TRUE(batch.converged()) << method << " " << batch.message;
      ASSERT_TRUE(streamed.converged()) << method << " " << streamed.message;
      expect_same_calibration<3>(streamed.calibration, batch.calibration, method + " " + fit);
      EXPECT_EQ(streamed.iterations, batch.iterations) << method;

      StreamingCalibrator<2> planar_calibrator(solver, options);
      for (Eigen::Index i = 0; i < planar.cols(); ++i) planar_calibrator.update(planar.col(i));
      const SolverSummary<2> streamed2 = planar_calibrator.current(), batch2 = solver.solve(planar, options);
      ASSERT_TRUE(batch2.converged()) << method << " 2-D " << batch2.message;
      ASSERT_TRUE(streamed2.converged()) << method << " 2-D " << streamed2.message;
      expect_same_calibration<2>(streamed2.calibration, batch2.calibration, method + " 2-D " + fit);
    }
  }
}

TEST(TrackStreaming, SolversThatReadSamplesAreRefusedWithTheReason) {
  const SolverOptions plain;
  EXPECT_NE(StreamingCalibrator<3>::refusal(find_solver("ml"), plain).find("reads the samples"), std::string::npos);
  SolverOptions window;
  window.method_options = {"window=stream"};
  EXPECT_NE(StreamingCalibrator<3>::refusal(find_solver("iterative"), window).find("window=stream"), std::string::npos);
  SolverOptions buffered;
  buffered.method_options = {"precision=float"};
  EXPECT_NE(StreamingCalibrator<3>::refusal(find_solver("als"), buffered).find("embedded"), std::string::npos);
  EXPECT_NE(StreamingCalibrator<3>::refusal(find_solver("ardupilot"), plain).find("firmware"), std::string::npos);
  EXPECT_THROW(StreamingCalibrator<3>(find_solver("ml"), plain), InputError);
  EXPECT_EQ(StreamingCalibrator<3>::refusal(find_solver("als"), plain), "");
}

TEST(TrackStreaming, ForgettingWeighsASampleHalfAfterTheHalfLife) {
  // h samples at a, then h at b: the first block weighs half the second in all, so the weighted mean is
  // (a + 2 b) / 3, and the effective count is the sum over the ages of lambda^age, (1 - lambda^(2h)) / (1 - lambda).
  constexpr int h = 64;
  StreamingMoments<3> moments(h);
  const Vector3 a(1.0, -2.0, 3.0), b(4.0, 2.0, -1.0);
  for (int i = 0; i < h; ++i) moments.add(a);
  for (int i = 0; i < h; ++i) moments.add(b);
  Moments<3> m;
  ASSERT_TRUE(moments.normalised(m));
  EXPECT_LT((m.centre - (a + 2.0 * b) / 3.0).norm(), 1e-12);
  const double lambda = std::exp2(-1.0 / h);
  EXPECT_NEAR(moments.effective_samples(), (1.0 - std::pow(lambda, 2 * h)) / (1.0 - lambda), 1e-9);
  // Without forgetting, the plain mean and count.
  StreamingMoments<3> plain;
  for (int i = 0; i < h; ++i) plain.add(a);
  for (int i = 0; i < h; ++i) plain.add(b);
  ASSERT_TRUE(plain.normalised(m));
  EXPECT_LT((m.centre - (a + b) / 2.0).norm(), 1e-12);
  EXPECT_EQ(plain.effective_samples(), 2.0 * h);
}

TEST(TrackStreaming, RenormalisingKeepsTheMomentsOfAFarDriftedStream) {
  // Past the renormalisation (weight 1e64: about 213 half-lives) the sums are rebased on the weighted mean;
  // the stream's calibration must be the one of its recent samples, at any age of the stream.
  const Recording rec = drifting_tumble(3000, 0.0);
  constexpr double h = 200.0;
  SolverOptions options = with_field();
  StreamingCalibrator<3> calibrator(find_solver("ellipsoid"), options, h);
  const Vector3 far(400.0, -300.0, 200.0);    // a drift of 10 fields since the first sample
  for (Eigen::Index i = 0; i < 50000; ++i) {  // renormalised at about 42500
    const Eigen::Index k = i % rec.raw.cols();
    calibrator.update(Vector3(rec.raw.col(k) + (i >= 5000 ? far : Vector3::Zero())));
  }
  const SolverSummary<3> summary = calibrator.current();
  ASSERT_TRUE(summary.converged()) << summary.message;
  EXPECT_LT(offset_error_share(summary.calibration.offset, Vector3(rec.truth.offset + far)), 0.01);
}

TEST(TrackStreaming, ARampOfFortyPercentIsFollowedWithinTheIssuesTarget) {
  const double ramp = 0.4 * kTumbleField;
  const Recording rec = drifting_tumble(8000, ramp);
  const Vector3 truth_end = truth_offset_at(rec, ramp, rec.raw.cols() - 1);
  const Tracked forgetting = track(rec.raw, "als", 250.0, false);
  const Tracked filtered = track(rec.raw, "als", 250.0, true);
  const SolverSummary<3> batch = find_solver("als").solve(rec.raw, with_field());
  const double e_forget = offset_error_share(forgetting.calibration.offset, truth_end);
  const double e_filter = offset_error_share(filtered.calibration.offset, truth_end);
  const double e_batch = offset_error_share(batch.calibration.offset, truth_end);
  std::cerr << fmt::format("ramp 40 %: batch {:.4f}, half-life 250 {:.4f}, ramp filter {:.4f} of the field\n", e_batch,
                           e_forget, e_filter);
  EXPECT_GT(e_batch, 0.15);       // the batch solve sits near the drift's mean (the issue: ~21 %)
  EXPECT_LE(e_forget, 0.025);     // the issue's target
  EXPECT_LT(e_filter, e_forget);  // the drift model beats forgetting
}

TEST(TrackStreaming, AStepOfThirtyPercentIsForgottenByTheEnd) {
  Recording rec = drifting_tumble(8000, 0.0);
  const Vector3 step = 0.3 * kTumbleField * Vector3(1.0, 1.0, 0.0).normalized();
  for (Eigen::Index i = rec.raw.cols() / 2; i < rec.raw.cols(); ++i) rec.raw.col(i) += step;
  const Vector3 truth_end = rec.truth.offset + step;
  const Tracked forgetting = track(rec.raw, "als", 250.0, false);
  const Tracked filtered = track(rec.raw, "als", 250.0, true);
  const double e_forget = offset_error_share(forgetting.calibration.offset, truth_end);
  const double e_filter = offset_error_share(filtered.calibration.offset, truth_end);
  std::cerr << fmt::format("step 30 %: half-life 250 {:.5f}, ramp filter {:.5f} of the field\n", e_forget, e_filter);
  EXPECT_LE(e_forget, 0.002);
  EXPECT_LE(e_filter, 0.002);
}

TEST(TrackStreaming, WithoutDriftTheDefaultIsTheBatchError) {
  const Recording rec = drifting_tumble(8000, 0.0);
  const Tracked tracked = track(rec.raw, "als", 0.0, false);
  const SolverSummary<3> batch = find_solver("als").solve(rec.raw, with_field());
  const double e_track = offset_error_share(tracked.calibration.offset, rec.truth.offset);
  const double e_batch = offset_error_share(batch.calibration.offset, rec.truth.offset);
  EXPECT_LE(e_track, 3.0 * e_batch);
  EXPECT_LT(e_batch, 0.002);  // the noise-only error, so that the ratio above means something
}

// The CLI: header, rows, the last row against calibrate, refusals.
// The paper's window=stream on a stream: after m windows of q samples, the batch window=stream on those m q
// samples with exactly m iterations (tolerance 0: its test cannot stop it earlier; iteration k reads window k).
template <int Dim>
void expect_windows_are_the_batch(const Samples<Dim>& raw, int q, std::optional<double> field) {
  SolverOptions options;
  options.field_norm = field;
  options.method_options = {"window=stream", fmt::format("window_size={}", q), "tolerance=0"};
  IterativeWindowStream<Dim> stream(options);
  int compared = 0;
  for (Eigen::Index i = 0; i < raw.cols(); ++i) {
    stream.update(raw.col(i));
    const long long m = (i + 1) / q;
    if ((i + 1) % q != 0 || m % 10 != 0) continue;
    SolverOptions batch_options = options;
    batch_options.method_options.push_back(fmt::format("max_iterations={}", m));
    const SolverSummary<Dim> batch = find_solver("iterative").solve(Samples<Dim>(raw.leftCols(i + 1)), batch_options);
    const SolverSummary<Dim> streamed = stream.current();
    ASSERT_EQ(batch.status, SolverStatus::kNoConvergence) << batch.message;
    EXPECT_EQ(streamed.status, batch.status) << streamed.message;
    EXPECT_EQ(streamed.iterations, m);
    EXPECT_EQ(batch.iterations, m);
    expect_same_calibration<Dim>(streamed.calibration, batch.calibration, fmt::format("q {} after {} windows", q, m));
    ++compared;
  }
  EXPECT_GE(compared, 3);
}

TEST(TrackWindows, TheRowAfterMWindowsIsTheBatchWindowStreamWithMIterations) {
  const Recording rec = drifting_tumble(3000, 0.0);
  expect_windows_are_the_batch<3>(rec.raw, 20, kTumbleField);
  expect_windows_are_the_batch<3>(rec.raw, 50, std::nullopt);
  expect_windows_are_the_batch<2>(Samples<2>(rec.raw.topRows<2>()), 20, kTumbleField);
}

TEST(TrackWindows, ALargeWindowFollowsTheIssuesRampWithinItsTarget) {
  // Each iteration refits on the newest q samples only: the offset of a ramp is followed by construction,
  // when a window covers enough of the sphere (docs/online.md section 5; q = 20 does not, on a tumble).
  const double ramp = 0.4 * kTumbleField;
  const Recording rec = drifting_tumble(8000, ramp);
  for (const int q : {20, 400}) {
    SolverOptions options = with_field();
    options.method_options = {"window=stream", fmt::format("window_size={}", q)};
    IterativeWindowStream<3> stream(options);
    std::vector<double> tail;  // the rows of the second half
    for (Eigen::Index i = 0; i < rec.raw.cols(); ++i) {
      stream.update(rec.raw.col(i));
      if ((i + 1) % 100 != 0 || i < 4000) continue;
      const SolverSummary<3> s = stream.current();
      tail.push_back(s.status == SolverStatus::kNoConvergence
                         ? offset_error_share(s.calibration.offset, truth_offset_at(rec, ramp, i))
                         : 1e9);
    }
    const SolverSummary<3> last = stream.current();
    ASSERT_EQ(last.status, SolverStatus::kNoConvergence) << last.message;  // a noisy window never meets 1e-10
    const double e_last = offset_error_share(last.calibration.offset, truth_offset_at(rec, ramp, rec.raw.cols() - 1));
    std::sort(tail.begin(), tail.end());
    std::cerr << fmt::format("window {}: last row {:.4f}, second half median {:.4f}, worst {:.4f} of the field\n", q,
                             e_last, tail[tail.size() / 2], tail.back());
    if (q == 400) {
      EXPECT_LE(e_last, 0.025);  // the issue's ramp target
      EXPECT_LE(tail[tail.size() / 2], 0.025);
    }
  }
}

std::vector<std::vector<std::string>> csv_rows(const std::string& text) {
  std::vector<std::vector<std::string>> rows;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    std::vector<std::string> fields;
    std::istringstream fs(line);
    std::string f;
    while (std::getline(fs, f, ',')) fields.push_back(f);
    if (!line.empty() && line.back() == ',') fields.emplace_back();
    rows.push_back(fields);
  }
  return rows;
}

class TrackCli : public ::testing::Test {
 protected:
  void SetUp() override {
    const Recording rec = drifting_tumble(1050, 0.0);
    std::string text = "x,y,z\n";
    for (Eigen::Index i = 0; i < rec.raw.cols(); ++i) {
      text += fmt::format("{:.17g},{:.17g},{:.17g}\n", rec.raw(0, i), rec.raw(1, i), rec.raw(2, i));
    }
    testing::write_text(dir / "rec.csv", text);
  }
  ScratchDir dir;
};

TEST_F(TrackCli, WritesARowEveryKSamplesAndTheLastRowIsCalibrate) {
  const auto run =
      run_magbench(dir, "track " + shell_quoted(dir / "rec.csv") + " --method ellipsoid --field 50 --every 250 -o " +
                            shell_quoted(dir / "track.csv"));
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_EQ(run.out, "");
  const auto rows = csv_rows(testing::read_text(dir / "track.csv"));
  ASSERT_EQ(rows.size(), 6u);  // header, 250, 500, 750, 1000, 1050
  EXPECT_EQ(fmt::format("{}", fmt::join(rows[0], ",")),
            "sample,converged,o1,o2,o3,w11,w12,w13,w21,w22,w23,w31,w32,w33,field");
  EXPECT_EQ(rows[1][0], "250");
  EXPECT_EQ(rows[5][0], "1050");
  EXPECT_EQ(rows[5][1], "1");
  const auto cal =
      run_magbench(dir, "calibrate " + shell_quoted(dir / "rec.csv") + " --method ellipsoid --field 50 -q");
  ASSERT_EQ(cal.exit_code, 0) << cal.err;
  const nlohmann::json j = nlohmann::json::parse(cal.out);
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(std::stod(rows[5][2 + k]), j["offset"][k].get<double>(), 1e-9 * 50);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(std::stod(rows[5][5 + 3 * r + c]), j["matrix"][r][c].get<double>(), 1e-9);
  }
}

TEST_F(TrackCli, PlanarRowsHaveTheTwoDimensionalHeader) {
  const auto run = run_magbench(dir, "track " + shell_quoted(dir / "rec.csv") + " --columns x,y --planar --method als");
  ASSERT_EQ(run.exit_code, 0) << run.err;
  const auto rows = csv_rows(run.out);
  EXPECT_EQ(fmt::format("{}", fmt::join(rows[0], ",")), "sample,converged,o1,o2,w11,w12,w21,w22,field");
  EXPECT_EQ(rows.size(), 12u);  // header and 100 .. 1000, 1050
}

TEST_F(TrackCli, RefusesWhatCannotStreamAndBadInputWithExitTwo) {
  testing::write_text(dir / "old.csv", "untouched\n");
  for (const std::string bad : {"--method ml", "--method ardupilot", "--opt nonsense=1",
                                "--method iterative --opt window=stream --half-life 100", "--half-life 0",
                                "--drift ramp", "--drift wobble --half-life 10", "--every 0", "--columns a,b,c"}) {
    const auto run = run_magbench(
        dir, "track " + shell_quoted(dir / "rec.csv") + " " + bad + " -o " + shell_quoted(dir / "old.csv"));
    EXPECT_EQ(run.exit_code, 2) << bad;
    EXPECT_EQ(run.out, "") << bad;
    EXPECT_NE(run.err, "") << bad;
    EXPECT_EQ(testing::read_text(dir / "old.csv"), "untouched\n") << bad;
  }
  const auto missing = run_magbench(dir, "track " + shell_quoted(dir / "none.csv"));
  EXPECT_EQ(missing.exit_code, 2);
}

TEST_F(TrackCli, IterativeWindowStreamWritesTheWindowsCalibrationAndItsOwnConvergence) {
  const auto run = run_magbench(dir, "track " + shell_quoted(dir / "rec.csv") +
                                         " --method iterative --opt window=stream --opt window_size=50 --field 50");
  EXPECT_EQ(run.exit_code, 1);  // a window of noisy samples never meets the iteration's 1e-10
  EXPECT_NE(run.err.find("has not converged: no_convergence"), std::string::npos) << run.err;
  const auto rows = csv_rows(run.out);
  ASSERT_EQ(rows.size(), 12u);  // header and 100 .. 1000, 1050
  for (std::size_t r = 1; r < rows.size(); ++r) {
    EXPECT_EQ(rows[r][1], "0");
    EXPECT_NE(rows[r][2], "") << "a calibration after every completed window";
  }
}

TEST_F(TrackCli, TooFewSamplesWriteUnconvergedRowsAndExitOne) {
  testing::write_text(dir / "few.csv", "x,y,z\n1,2,3\n2,3,1\n3,1,2\n");
  const auto run = run_magbench(dir, "track " + shell_quoted(dir / "few.csv") + " --every 1");
  EXPECT_EQ(run.exit_code, 1);
  EXPECT_NE(run.err.find("too few"), std::string::npos) << run.err;
  const auto rows = csv_rows(run.out);
  ASSERT_EQ(rows.size(), 4u);
  for (std::size_t r = 1; r < rows.size(); ++r) {
    EXPECT_EQ(rows[r][1], "0");
    EXPECT_EQ(rows[r].size(), 15u);
    EXPECT_EQ(rows[r][2], "");
  }
}

TEST_F(TrackCli, TheOnlineExperimentRunsUnderCompareTheSameBytesTwice) {
  const std::string experiment = shell_quoted(std::string(MAGBENCH_SOURCE_DIR) + "/bench/experiments/online.json");
  const auto first = run_magbench(dir, "compare " + experiment + " --trials 1 -o " + shell_quoted(dir / "a"));
  ASSERT_EQ(first.exit_code, 0) << first.err;
  const auto second = run_magbench(dir, "compare " + experiment + " --trials 1 -o " + shell_quoted(dir / "b"));
  ASSERT_EQ(second.exit_code, 0) << second.err;
  for (const char* file : {"results.csv", "results.json", "timeline.csv", "SUMMARY.md"}) {
    EXPECT_EQ(testing::read_text(dir / "a" / file), testing::read_text(dir / "b" / file)) << file;
  }
  const auto rows = csv_rows(testing::read_text(dir / "a" / "results.csv"));
  ASSERT_EQ(rows.size(), 1u + 3u * 6u);  // 3 drifts x (3 streaming + 3 batch)
  EXPECT_EQ(fmt::format("{}", fmt::join(rows[0], ",")),
            "drift,estimator,kind,trials,failures,final_offset_rms,final_offset_p95,tail_offset_rms");
  EXPECT_TRUE(std::filesystem::exists(dir / "a" / "time.csv"));
  const auto sharded = run_magbench(dir, "compare " + experiment + " --shard 1/2 -o " + shell_quoted(dir / "c"));
  EXPECT_EQ(sharded.exit_code, 2);
}

}  // namespace
}  // namespace magbench
