// The gyroscope's constant-field constraint in the joint refinement (docs/alignment.md section 10): on a vehicle
// that mostly yaws, where the magnitude and the dot product leave the fit poorly determined, against the same
// refinement without it; and on a tumble, where it must not cost anything.
#include <gtest/gtest.h>

#include <cmath>
#include <iostream>
#include <nlohmann/json.hpp>

#include "magbench/alignment/estimator.hpp"
#include "magbench/models/body_frame.hpp"
#include "magbench/simulate/simulator.hpp"
#include "magbench/solvers/registry.hpp"
#include "test_support.hpp"

namespace magbench {
namespace {

Scenario imu_scenario(const std::string& pattern, double tilt_deg, std::uint64_t seed) {
  nlohmann::json doc = nlohmann::json::parse(R"({
    "field": {"magnitude": 50.0, "inclination_deg": 60.0},
    "sensor": {"scale_factors": [1.08, 0.95, 1.03], "nonorthogonality_deg": [1.5, -1.0, 2.0],
      "hard_iron": [12.0, -8.0, 20.0]},
    "noise": {"sigma": 0.05},
    "imu": {"accel_noise": 0.02, "gyro_noise": 0.002, "gyro_bias": [0.01, -0.005, 0.02],
      "misalignment_deg": [4.0, -6.0, 8.0]}})");
  doc["sampling"] = {{"pattern", pattern},
                     {"samples", 3000},
                     {"sample_rate_hz", 50.0},
                     {"angular_rate_dps", pattern == "tumble" ? 90.0 : 20.0}};
  if (pattern == "yaw_tilt") doc["sampling"]["tilt_wobble_deg"] = tilt_deg;
  Scenario s = scenario_from_json(doc, "gyro");
  s.seed = seed;
  return s;
}

struct Scores {
  double rotation_deg = 0.0, heading_deg = 0.0;
  Vector3 bias = Vector3::Zero();
};

Scores align(const Recording& rec, double field, bool constraint, int* pairs = nullptr) {
  SolverOptions solver_options;
  solver_options.field_norm = field;
  const SolverSummary<3> fit = find_solver("ml").solve(rec.raw, solver_options);
  EXPECT_TRUE(fit.converged()) << fit.BriefReport();
  AlignmentOptions options;
  if (constraint) options.gyro_constraint_period_s = 1.0 / 50.0;
  const AlignmentSummary a = align_to_accelerometer(fit.calibration, rec.raw, rec.accel, &rec.gyro, options);
  EXPECT_TRUE(a.ok) << a.message;
  if (pairs) *pairs = a.gyro_pairs;
  const BodyFrameMetrics m = evaluate_body_frame(a.calibration, rec.truth);
  return {m.rotation_error_deg, m.heading_rms_error_deg, a.gyro_bias};
}

double rms(const std::vector<double>& v) {
  double sum = 0.0;
  for (const double x : v) sum += x * x;
  return std::sqrt(sum / static_cast<double>(v.size()));
}

const Vector3 kGyroBias(0.01, -0.005, 0.02);

// RMS rotation errors without and with the constraint over `trials` seeds.
std::pair<double, double> rotation_errors(const std::string& pattern, double tilt, int trials) {
  std::vector<double> without, with, heading_without, heading_with;
  for (int t = 0; t < trials; ++t) {
    const Scenario s = imu_scenario(pattern, tilt, 300 + t);
    const Recording rec = simulate(s);
    int pairs_without = -1, pairs_with = -1;
    const Scores a = align(rec, s.field_norm(), false, &pairs_without),
                 b = align(rec, s.field_norm(), true, &pairs_with);
    EXPECT_EQ(pairs_without, 0);
    EXPECT_GT(pairs_with, 2900);  // consecutive static pairs (a tumble turns faster than 3 rad/s at times)
    // The rates about the tilt axes are determined well; the yaw rate's bias less (the field turns about the
    // vertical, so its vertical part carries none of it).
    EXPECT_LT(std::abs(b.bias(0) - kGyroBias(0)), 1e-3) << b.bias.transpose();
    EXPECT_LT(std::abs(b.bias(1) - kGyroBias(1)), 1e-3) << b.bias.transpose();
    EXPECT_LT(std::abs(b.bias(2) - kGyroBias(2)), 0.25 * kGyroBias(2)) << b.bias.transpose();
    without.push_back(a.rotation_deg);
    with.push_back(b.rotation_deg);
    heading_without.push_back(a.heading_deg);
    heading_with.push_back(b.heading_deg);
  }
  std::cout << pattern << " +-" << tilt << " deg: rotation error RMS " << rms(without) << " -> " << rms(with)
            << " deg, level heading RMS " << rms(heading_without) << " -> " << rms(heading_with) << " deg\n";
  return {rms(without), rms(with)};
}

TEST(GyroConstraint, IsExactOnNoiseFreeData) {
  for (const double tilt : {10.0, 3.0}) {
    Scenario s = imu_scenario("yaw_tilt", tilt, 300);
    s.noise_sigma = 1e-6;
    s.imu.accel_noise = 1e-6;
    s.imu.gyro_noise = 0.0;
    const Recording rec = simulate(s);
    const Scores b = align(rec, s.field_norm(), true);
    EXPECT_LT(b.rotation_deg, 1e-4) << tilt;
    EXPECT_LT((b.bias - kGyroBias).norm(), 1e-6) << b.bias.transpose();
  }
}

TEST(GyroConstraint, PaysOnAVehicleTiltingByThreeDegreesAndCostsNothingElsewhere) {
  const auto [without_3, with_3] = rotation_errors("yaw_tilt", 3.0, 2);
  EXPECT_LT(with_3, 0.85 * without_3);
  const auto [without_10, with_10] = rotation_errors("yaw_tilt", 10.0, 1);
  EXPECT_LT(with_10, 1.05 * without_10);
  const auto [without_tumble, with_tumble] = rotation_errors("tumble", 0.0, 1);
  EXPECT_LT(with_tumble, 1.05 * without_tumble);
}

// calibrate --gyro-constraint: the same constraint from the command line, scored by evaluate.
TEST(GyroConstraint, CalibrateUsesItWithGyroAndTimeAndRefusesItWithout) {
  using namespace magbench::testing;
  ScratchDir dir;
  nlohmann::json scenario = nlohmann::json::parse(R"({"seed": 302,
    "field": {"magnitude": 50.0, "inclination_deg": 60.0},
    "sensor": {"scale_factors": [1.08, 0.95, 1.03], "nonorthogonality_deg": [1.5, -1.0, 2.0],
      "hard_iron": [12.0, -8.0, 20.0]},
    "noise": {"sigma": 0.05},
    "sampling": {"pattern": "yaw_tilt", "samples": 3000, "sample_rate_hz": 50.0, "angular_rate_dps": 20.0,
      "tilt_wobble_deg": 5.0},
    "imu": {"accel_noise": 0.02, "gyro_noise": 0.002, "gyro_bias": [0.01, -0.005, 0.02],
      "misalignment_deg": [4.0, -6.0, 8.0]}})");
  write_text(dir / "s.json", scenario.dump());
  const std::string csv = shell_quoted(dir / "imu.csv"), truth = shell_quoted(dir / "truth.json");
  ASSERT_EQ(
      run_magbench(dir, "simulate " + shell_quoted(dir / "s.json") + " -o " + csv + " --truth " + truth).exit_code, 0);
  double rotation[2] = {0.0, 0.0};
  for (const bool constraint : {false, true}) {
    const std::string out = shell_quoted(dir / (constraint ? "with.json" : "without.json"));
    const RunResult cal =
        run_magbench(dir, std::string("calibrate --method ml --field 50 -q --gyro gx,gy,gz --time t ") +
                              (constraint ? "--gyro-constraint " : "") + csv + " -o " + out);
    ASSERT_EQ(cal.exit_code, 0) << cal.err;
    const nlohmann::json doc = nlohmann::json::parse(read_text(dir / (constraint ? "with.json" : "without.json")));
    EXPECT_EQ(doc["alignment"].contains("gyro_constraint"), constraint);
    if (constraint) {
      EXPECT_EQ(doc["alignment"]["gyro_constraint"]["pairs"], 2999);
      EXPECT_NEAR(doc["alignment"]["gyro_constraint"]["period_s"].get<double>(), 0.02, 1e-12);
      EXPECT_NEAR(doc["alignment"]["gyro_constraint"]["gyro_bias_rad_s"][0].get<double>(), 0.01, 1e-3);
      EXPECT_NEAR(doc["alignment"]["gyro_constraint"]["gyro_bias_rad_s"][1].get<double>(), -0.005, 1e-3);
    }
    const RunResult eval = run_magbench(dir, "evaluate " + out + " " + truth);
    ASSERT_EQ(eval.exit_code, 0) << eval.err;
    rotation[constraint ? 1 : 0] = nlohmann::json::parse(eval.out)["body_frame"]["rotation_error_deg"].get<double>();
  }
  EXPECT_LT(rotation[1], 0.7 * rotation[0]) << rotation[0] << " -> " << rotation[1];
  for (const std::string& args : {std::string("--gyro gx,gy,gz "), std::string("--time t "),
                                  std::string("--no-accel --gyro gx,gy,gz --time t ")}) {
    const RunResult refused = run_magbench(
        dir, "calibrate --method ml -q --gyro-constraint " + args + csv + " -o " + shell_quoted(dir / "no.json"));
    EXPECT_EQ(refused.exit_code, 2) << args;
    EXPECT_TRUE(refused.out.empty());
    EXPECT_NE(refused.err.find("--gyro-constraint is a constraint of the alignment: give --gyro and --time"),
              std::string::npos)
        << refused.err;
    EXPECT_FALSE(std::filesystem::exists(dir / "no.json"));
  }
}

}  // namespace
}  // namespace magbench
