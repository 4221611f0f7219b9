// The simulator's IMU scenarios (simulate/scenarios/README.md, docs/alignment.md section 8).
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include "magbench/io/json_io.hpp"
#include "magbench/simulate/simulator.hpp"
#include "test_support.hpp"

namespace magbench {
namespace {

using namespace magbench::testing;

nlohmann::json base_document() {
  return nlohmann::json::parse(R"({
    "seed": 9, "field": {"magnitude": 50.0, "inclination_deg": 55.0},
    "sensor": {"scale_factors": [1.05, 0.97, 1.01], "hard_iron": [3.0, -2.0, 5.0]},
    "noise": {"sigma": 0.05},
    "sampling": {"pattern": "tumble", "samples": 500, "sample_rate_hz": 100.0, "angular_rate_dps": 60.0}})");
}

TEST(ImuSim, AddingAnImuKeepsTheMagnetometerReadingsRotatedByTheMisalignment) {
  const Recording without = simulate(scenario_from_json(base_document(), "base"));
  nlohmann::json document = base_document();
  document["imu"] = {{"accel_noise", 0.02}, {"gyro_noise", 0.001}, {"misalignment_deg", {0.0, 0.0, 0.0}}};
  const Recording aligned = simulate(scenario_from_json(document, "imu"));
  EXPECT_EQ(aligned.raw, without.raw);  // the IMU's noise has its own random stream
  document["imu"]["misalignment_deg"] = {3.0, -7.0, 12.0};
  const Recording rotated = simulate(scenario_from_json(document, "imu"));
  const Matrix3 m = *rotated.truth.alignment;
  const Matrix3 expected =
      (Eigen::AngleAxisd(deg_to_rad(12.0), Vector3::UnitZ()) * Eigen::AngleAxisd(deg_to_rad(-7.0), Vector3::UnitY()) *
       Eigen::AngleAxisd(deg_to_rad(3.0), Vector3::UnitX()))
          .toRotationMatrix();
  EXPECT_LT((m - expected).norm(), 1e-12);
  // raw = C M^T b + o: the body-frame W_b = M C^-1 maps the noise-free readings onto the body-frame field.
  const Calibration<3> body = rotated.truth.body_calibration();
  const Samples<3> noise_free = rotated.truth.noise_free_readings(rotated.body_field);
  EXPECT_LT((body.apply(noise_free) - m * rotated.body_field).norm(), 1e-9 * noise_free.norm());
  EXPECT_LT((m * rotated.body_field - without.body_field).norm(), 1e-9 * noise_free.norm());
}

TEST(ImuSim, AccelerometerMeasuresGravityAndGyroscopeTheRate) {
  nlohmann::json document = base_document();
  document["imu"] = {{"accel_scale", {1.0, 1.0, 1.0}}};
  const Recording rec = simulate(scenario_from_json(document, "imu"));
  const double dt = 0.01;
  for (Eigen::Index k = 0; k + 1 < rec.accel.cols(); ++k) {
    EXPECT_NEAR(rec.accel.col(k).norm(), 9.80665, 1e-9);
    // The specific force and the field are both fixed in the world: the angle between them is constant, and
    // each turns in the body by -omega x v over a step.
    EXPECT_NEAR(rec.accel.col(k).normalized().dot(rec.body_field.col(k).normalized()), -std::sin(deg_to_rad(55.0)),
                1e-9);
    const Eigen::AngleAxisd step(rec.gyro.col(k).norm() * dt, rec.gyro.col(k).normalized());
    EXPECT_LT((step.inverse() * rec.accel.col(k) - rec.accel.col(k + 1)).norm(), 1e-9);
  }
}

TEST(ImuSim, WritesTheImuColumnsAndTheBodyFrameTruth) {
  ScratchDir dir;
  nlohmann::json document = base_document();
  document["sampling"]["pattern"] = "yaw_tilt";
  document["sampling"]["tilt_wobble_deg"] = 20.0;
  document["imu"] = {{"misalignment_deg", {5.0, 0.0, 0.0}}};
  write_text(dir / "s.json", document.dump());
  const RunResult run = run_magbench(dir, "simulate " + shell_quoted(dir / "s.json") + " -o " +
                                              shell_quoted(dir / "s.csv") + " --truth " + shell_quoted(dir / "t.json"));
  ASSERT_EQ(run.exit_code, 0) << run.err;
  const std::string csv = read_text(dir / "s.csv");
  EXPECT_EQ(csv.substr(0, csv.find('\n')), "t,mx,my,mz,ax,ay,az,gx,gy,gz");
  const nlohmann::json truth = nlohmann::json::parse(read_text(dir / "t.json"));
  ASSERT_TRUE(truth.contains("alignment") && truth.contains("body_matrix"));
  EXPECT_NEAR(truth["alignment"][1][1].get<double>(), std::cos(deg_to_rad(5.0)), 1e-12);
  EXPECT_EQ(truth["scenario"]["imu"]["misalignment_deg"][0], 5.0);
}

TEST(ImuSim, RefusesAnImuWithoutATimeSeries) {
  nlohmann::json document = base_document();
  document["sampling"]["pattern"] = "uniform";
  document["imu"] = nlohmann::json::object();
  try {
    (void)scenario_from_json(document, "s.json");
    FAIL() << "accepted an imu on a uniform pattern";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("tumble or yaw_tilt"), std::string::npos) << e.what();
  }
  document["sampling"]["pattern"] = "tumble";
  document["imu"] = {{"accel_nois", 0.1}};
  EXPECT_THROW((void)scenario_from_json(document, "s.json"), InputError);
}

}  // namespace
}  // namespace magbench
