// The magnetometer aligned to the accelerometer (docs/alignment.md): against the simulator's body-frame truth
// and its Cramer-Rao bound, on the real accmag recording (held-out dip spread), and calibrate's --accel.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <nlohmann/json.hpp>

#include "magbench/alignment/estimator.hpp"
#include "magbench/io/csv.hpp"
#include "magbench/models/body_frame.hpp"
#include "magbench/models/cramer_rao.hpp"
#include "magbench/simulate/simulator.hpp"
#include "magbench/solvers/registry.hpp"
#include "test_support.hpp"

namespace magbench {
namespace {

using namespace magbench::testing;

// The issue's target scenario: a 3000-sample tumble, magnetometer noise 0.1 % of the field, accelerometer
// noise 0.02 m/s^2, a misalignment of 5-20 degrees.
Scenario target_scenario(std::uint64_t seed, const Vector3& misalignment_deg) {
  Scenario s = scenario_from_json(nlohmann::json::parse(R"({
    "field": {"magnitude": 50.0, "inclination_deg": 60.0},
    "sensor": {"scale_factors": [1.08, 0.95, 1.03], "nonorthogonality_deg": [1.5, -1.0, 2.0],
      "hard_iron": [12.0, -8.0, 20.0]},
    "noise": {"sigma": 0.05},
    "sampling": {"pattern": "tumble", "samples": 3000, "sample_rate_hz": 50.0, "angular_rate_dps": 90.0},
    "imu": {"accel_noise": 0.02, "gyro_noise": 0.002}})"),
                                  "target");
  s.seed = seed;
  s.imu.misalignment_deg = misalignment_deg;
  return s;
}

Calibration<3> magnitude_fit(const Samples<3>& raw, std::optional<double> field) {
  SolverOptions options;
  options.field_norm = field;
  const SolverSummary<3> summary = find_solver("ml").solve(raw, options);
  EXPECT_TRUE(summary.converged()) << summary.BriefReport();
  return summary.calibration;
}

TEST(Alignment, SimulatedTumblesReachTheTargetAndTheCramerRaoBound) {
  constexpr int kTrials = 8;
  double error_sq = 0.0, bound_sq = 0.0, heading_sq = 0.0;
  for (int trial = 0; trial < kTrials; ++trial) {
    // Misalignments of 5 to 20 degrees about changing axes.
    const double size = 5.0 + 15.0 * trial / (kTrials - 1);
    const Vector3 axis = Vector3(std::sin(1.3 * trial + 0.2), std::cos(2.1 * trial), 0.5 - 0.1 * trial).normalized();
    const Scenario s = target_scenario(100 + trial, size * axis);
    const Recording rec = simulate(s);
    const AlignmentSummary aligned =
        align_to_accelerometer(magnitude_fit(rec.raw, s.field_norm()), rec.raw, rec.accel, nullptr, AlignmentOptions{});
    ASSERT_TRUE(aligned.ok) << aligned.message;
    EXPECT_EQ(aligned.samples_used, 3000);
    const BodyFrameMetrics metrics = evaluate_body_frame(aligned.calibration, rec.truth);
    const AlignmentBound bound =
        alignment_cramer_rao_bound(rec.truth.body_calibration(), *rec.truth.alignment * rec.body_field, rec.up, 60.0,
                                   s.noise_sigma, s.imu.accel_noise / s.imu.gravity);
    ASSERT_TRUE(bound.valid);
    error_sq += metrics.rotation_error_deg * metrics.rotation_error_deg;
    bound_sq += bound.rotation_rms_deg * bound.rotation_rms_deg;
    heading_sq += metrics.heading_rms_error_deg * metrics.heading_rms_error_deg;
    EXPECT_NEAR(aligned.inclination_deg, 60.0, 5.0 * bound.dip_sigma_deg + 1e-3);
    // The reported per-axis uncertainty matches the bound's (the estimator's own covariance is honest).
    for (int j = 0; j < 3; ++j) {
      EXPECT_NEAR(aligned.rotation_sigma_deg(j), rad_to_deg(std::sqrt(bound.rotation_covariance(j, j))),
                  0.3 * rad_to_deg(std::sqrt(bound.rotation_covariance(j, j))));
    }
  }
  const double rms_error = std::sqrt(error_sq / kTrials), rms_bound = std::sqrt(bound_sq / kTrials);
  RecordProperty("rotation_rms_deg", std::to_string(rms_error));
  RecordProperty("bound_rms_deg", std::to_string(rms_bound));
  std::cout << "rotation error RMS " << rms_error << " deg, bound " << rms_bound << " deg, ratio "
            << rms_error / rms_bound << ", level heading RMS " << std::sqrt(heading_sq / kTrials) << " deg\n";
  EXPECT_LE(rms_error, 0.02);
  EXPECT_LE(rms_error, 1.2 * rms_bound);
  EXPECT_LE(std::sqrt(heading_sq / kTrials), 0.05);
}

TEST(Alignment, ReportsTheSimulatedMisalignmentAsRollPitchYaw) {
  const Scenario s = target_scenario(7, Vector3(4.0, -12.0, 17.0));
  const Recording rec = simulate(s);
  const AlignmentSummary aligned =
      align_to_accelerometer(magnitude_fit(rec.raw, s.field_norm()), rec.raw, rec.accel, nullptr, AlignmentOptions{});
  ASSERT_TRUE(aligned.ok) << aligned.message;
  // R maps the calibrated magnetometer frame into the body frame; the magnitude fit's W is only known up to a
  // rotation, so compare R W with the truth's body W rather than R with M.
  EXPECT_LT(evaluate_body_frame(aligned.calibration, rec.truth).rotation_error_deg, 0.03);
  // Without alignment the magnitude fit's symmetric W is off by the whole misalignment.
  const Calibration<3> unaligned = to_canonical(magnitude_fit(rec.raw, s.field_norm()), CanonicalForm::kSymmetric);
  const double misalignment = rad_to_deg(Eigen::AngleAxisd(*rec.truth.alignment).angle());
  EXPECT_NEAR(evaluate_body_frame(unaligned, rec.truth).rotation_error_deg, misalignment, 3.0);
  EXPECT_GT(evaluate_body_frame(unaligned, rec.truth).heading_rms_error_deg, 3.0);
}

TEST(Alignment, DropsSamplesWithLinearAccelerationAndFastRotation) {
  Scenario s = target_scenario(21, Vector3(10.0, 0.0, -5.0));
  s.angular_rate_dps = 45.0;  // well below the rate threshold, so only the marked samples turn fast
  Recording rec = simulate(s);
  // Every tenth sample given a 2 m/s^2 push along its own reading: |a| 20 % above the median.
  int pushed = 0;
  for (Eigen::Index k = 0; k < rec.accel.cols(); k += 10, ++pushed) rec.accel.col(k) *= 1.2;
  // Every 15th sample (not pushed) turning at 5 rad/s on the gyroscope.
  Samples<3> gyro = rec.gyro;
  int turning = 0;
  for (Eigen::Index k = 3; k < gyro.cols(); k += 15) {
    if (k % 10 != 0) {
      gyro.col(k) = Vector3(5.0, 0.0, 0.0);
      ++turning;
    }
  }
  const AlignmentSummary aligned =
      align_to_accelerometer(magnitude_fit(rec.raw, s.field_norm()), rec.raw, rec.accel, &gyro, AlignmentOptions{});
  ASSERT_TRUE(aligned.ok) << aligned.message;
  EXPECT_EQ(aligned.dropped_accel, pushed);
  EXPECT_EQ(aligned.dropped_gyro, turning);
  EXPECT_EQ(aligned.samples_used, 3000 - pushed - turning);
  EXPECT_LT(evaluate_body_frame(aligned.calibration, rec.truth).rotation_error_deg, 0.03);
}

TEST(Alignment, RefusesAttitudesThatDoNotDetermineTheRotation) {
  // A level vehicle that only yaws: gravity is the same body vector throughout.
  Scenario s = target_scenario(5, Vector3(5.0, 5.0, 5.0));
  s.pattern = SamplingPattern::kYawTilt;
  s.tilt_wobble_deg = 0.0;
  s.imu.accel_noise = 0.0;
  const Recording rec = simulate(s);
  Calibration<3> truth = rec.truth.calibration();
  const AlignmentSummary aligned = align_to_accelerometer(truth, rec.raw, rec.accel, nullptr, AlignmentOptions{});
  EXPECT_FALSE(aligned.ok);
  EXPECT_TRUE(aligned.degenerate);
  EXPECT_NE(aligned.message.find("attitudes"), std::string::npos) << aligned.message;
}

// Held-out dip spread on the real recording: fit on the even samples, score the angle between gravity and
// the field on the odd ones, and the reverse.
TEST(Alignment, ReducesTheHeldOutDipSpreadOfTheAccmagRecording) {
  ReadOptions options;
  options.columns = {"mx", "my", "mz", "ax", "ay", "az"};
  const SampleTable table = read_samples(kAccMag, options);
  const Eigen::Index n = table.values.cols();
  std::vector<Eigen::Index> halves[2];
  for (Eigen::Index k = 0; k < n; ++k) halves[k % 2].push_back(k);
  double before_sq = 0.0, after_sq = 0.0;
  for (int fit = 0; fit < 2; ++fit) {
    const Samples<3> mag = table.values(Eigen::seqN(0, 3), halves[fit]);
    const Samples<3> acc = table.values(Eigen::seqN(3, 3), halves[fit]);
    const Samples<3> mag_test = table.values(Eigen::seqN(0, 3), halves[1 - fit]);
    const Samples<3> acc_test = table.values(Eigen::seqN(3, 3), halves[1 - fit]);
    const Calibration<3> magnitude_only = to_canonical(magnitude_fit(mag, std::nullopt), CanonicalForm::kSymmetric);
    const AlignmentSummary aligned = align_to_accelerometer(magnitude_only, mag, acc, nullptr, AlignmentOptions{});
    ASSERT_TRUE(aligned.ok) << aligned.message;
    const double before = standard_deviation(gravity_field_angles_deg(magnitude_only, mag_test, acc_test));
    const double after = standard_deviation(gravity_field_angles_deg(aligned.calibration, mag_test, acc_test));
    std::cout << "accmag held-out dip spread (fit on " << (fit == 0 ? "even" : "odd") << "): " << before << " deg -> "
              << after << " deg; used " << aligned.samples_used << " of " << mag.cols() << "\n";
    before_sq += before * before;
    after_sq += after * after;
  }
  // Measured: 2.92 deg -> 2.86 deg (RMS of the two halves). This board's magnetometer is nearly aligned with its
  // accelerometer already (the fit finds 2.2 deg of mount rotation, which the magnitude fit's symmetric form
  // mostly hides), so alignment can only take off a little; what remains is dynamics and timing between the
  // sensors. The issue's 27.8 -> 1.7 deg is not this recording's figure (docs/alignment.md section 7).
  const double before = std::sqrt(before_sq / 2.0), after = std::sqrt(after_sq / 2.0);
  EXPECT_LT(after, before - 0.04);
  EXPECT_LT(after, 2.9);
}

// The command line: a simulated IMU recording through calibrate (auto-detected columns) and evaluate.
class AlignmentCli : public ::testing::Test {
 protected:
  void SetUp() override {
    nlohmann::json scenario = {{"seed", 4},
                               {"field", {{"magnitude", 50.0}, {"inclination_deg", 60.0}}},
                               {"sensor", {{"scale_factors", {1.05, 0.96, 1.02}}, {"hard_iron", {10.0, -5.0, 8.0}}}},
                               {"noise", {{"sigma", 0.05}}},
                               {"sampling", {{"pattern", "tumble"}, {"samples", 1500}}},
                               {"imu", {{"accel_noise", 0.02}, {"misalignment_deg", {8.0, -3.0, 15.0}}}}};
    write_text(dir / "s.json", scenario.dump());
    const RunResult sim =
        run_magbench(dir, "simulate " + shell_quoted(dir / "s.json") + " -o " + shell_quoted(dir / "imu.csv") +
                              " --truth " + shell_quoted(dir / "truth.json"));
    ASSERT_EQ(sim.exit_code, 0) << sim.err;
  }
  // calibrate must refuse: exit 2, one message naming `expected`, nothing on stdout, no output file.
  void expect_refused(const std::string& args, const std::string& expected) {
    const RunResult run =
        run_magbench(dir, "calibrate --method ml -q " + args + " -o " + shell_quoted(dir / "refused.json"));
    EXPECT_EQ(run.exit_code, 2) << args;
    EXPECT_TRUE(run.out.empty()) << args;
    EXPECT_NE(run.err.find(expected), std::string::npos) << args << ": " << run.err;
    EXPECT_FALSE(std::filesystem::exists(dir / "refused.json")) << args;
  }
  ScratchDir dir;
};

TEST_F(AlignmentCli, CalibrateAlignsToAutoDetectedAccelerometerColumnsAndEvaluateScoresTheBodyFrame) {
  const RunResult cal = run_magbench(dir, "calibrate --method ml --field 50 -q " + shell_quoted(dir / "imu.csv") +
                                              " -o " + shell_quoted(dir / "cal.json"));
  ASSERT_EQ(cal.exit_code, 0) << cal.err;
  const nlohmann::json out = nlohmann::json::parse(read_text(dir / "cal.json"));
  EXPECT_EQ(out["frame"], "accelerometer");
  EXPECT_EQ(out["alignment"]["accel_columns_detected"], true);
  EXPECT_NEAR(out["inclination_deg"].get<double>(), 60.0, 0.05);
  EXPECT_EQ(out["alignment_samples"]["used"], 1500);
  for (const char* key : {"roll_deg", "pitch_deg", "yaw_deg"})
    EXPECT_GT(out["alignment"]["sigma_deg"].size(), 0u) << key;
  const RunResult eval = run_magbench(
      dir, "evaluate " + shell_quoted(dir / "cal.json") + " " + shell_quoted(dir / "truth.json") + " --noise 0.05");
  ASSERT_EQ(eval.exit_code, 0) << eval.err;
  const nlohmann::json scores = nlohmann::json::parse(eval.out);
  EXPECT_LT(scores["body_frame"]["rotation_error_deg"].get<double>(), 0.05);
  EXPECT_LT(scores["body_frame"]["heading_rms_error_deg"].get<double>(), 0.05);
  EXPECT_GT(scores["cramer_rao"]["rotation_rms_deg"].get<double>(), 0.0);
  // Without alignment the same recording's compass is off by degrees.
  const RunResult plain =
      run_magbench(dir, "calibrate --method ml --field 50 -q --no-accel " + shell_quoted(dir / "imu.csv") + " -o " +
                            shell_quoted(dir / "plain.json"));
  ASSERT_EQ(plain.exit_code, 0) << plain.err;
  const nlohmann::json plain_scores = nlohmann::json::parse(
      run_magbench(dir, "evaluate " + shell_quoted(dir / "plain.json") + " " + shell_quoted(dir / "truth.json")).out);
  EXPECT_GT(plain_scores["body_frame"]["heading_rms_error_deg"].get<double>(), 3.0);
  // apply writes body-frame vectors and says so.
  const RunResult applied =
      run_magbench(dir, "apply " + shell_quoted(dir / "cal.json") + " " + shell_quoted(dir / "imu.csv"));
  ASSERT_EQ(applied.exit_code, 0) << applied.err;
  EXPECT_NE(applied.out.substr(0, applied.out.find('\n')).find("frame: the accelerometer's axes"), std::string::npos);
  // The exports state the frame.
  const RunResult c =
      run_magbench(dir, "calibrate --method ml --field 50 -q --emit c " + shell_quoted(dir / "imu.csv"));
  ASSERT_EQ(c.exit_code, 0) << c.err;
  EXPECT_NE(c.out.find("Frame: the accelerometer's axes"), std::string::npos) << c.out;
}

TEST_F(AlignmentCli, RefusesBadAccelerometerColumns) {
  const std::string file = shell_quoted(dir / "imu.csv");
  expect_refused("--accel ax,ay " + file, "--accel ax,ay: expected 3 columns");
  expect_refused("--accel ax,ay,mx " + file, "column 'mx' is already read by --columns");
  expect_refused("--accel ax,ay,nope " + file, "nope");
  expect_refused("--accel 5,6,7 " + file, "by name, or every one by number");
  expect_refused("--gyro gx,gy,gz --no-accel " + file, "--gyro and --time are used with the accelerometer");
  // A field that is not a number: file:line:column.
  std::string text = read_text(dir / "imu.csv");
  const std::size_t second = text.find('\n', text.find('\n') + 1) + 1;  // the second data row
  const std::size_t fifth_comma = [&] {
    std::size_t at = second;
    for (int i = 0; i < 5; ++i) at = text.find(',', at) + 1;
    return at;
  }();
  text.replace(fifth_comma, text.find(',', fifth_comma) - fifth_comma, "oops");
  write_text(dir / "bad.csv", text);
  expect_refused(shell_quoted(dir / "bad.csv"), "bad.csv:3:");
  // MotionCal stores a symmetric matrix and has no orientation parameter (ardupilot and px4: test_mount_emit.cpp).
  expect_refused("--accel ax,ay,az --emit motioncal --units uT " + file, "no orientation parameter");
}

}  // namespace
}  // namespace magbench
