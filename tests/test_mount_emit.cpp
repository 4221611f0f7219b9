// calibrate --accel with --emit ardupilot|px4 (issue 15, docs/orientation.md): a simulated IMU tumble whose
// magnetometer is mounted at a standard rotation plus a small extra angle, or at -30 degrees of yaw; the
// emitted parameters applied the way each firmware applies them, against calibrate's own body-frame output.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>

#include "magbench/alignment/estimator.hpp"
#include "magbench/firmware/orientation.hpp"
#include "magbench/io/csv.hpp"
#include "orientation_support.hpp"
#include "test_support.hpp"

namespace magbench {
namespace {

using namespace magbench::testing;
using nlohmann::json;

Vector3 vector_after(const std::string& text, const std::string& prefix, const std::string& x, const std::string& y,
                     const std::string& z, const std::string& suffix) {
  return Vector3(number_after(text, prefix + x + suffix), number_after(text, prefix + y + suffix),
                 number_after(text, prefix + z + suffix));
}

Matrix3 symmetric(const Vector3& diagonal, const Vector3& off) {  // [d0 o0 o1; o0 d1 o2; o1 o2 d2]
  Matrix3 m;
  m << diagonal(0), off(0), off(1), off(0), diagonal(1), off(2), off(1), off(2), diagonal(2);
  return m;
}

Matrix3 matrix_of(const json& rows) {
  Matrix3 m;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m(r, c) = rows[r][c].get<double>();
  return m;
}

// ArduPilot, as AP_Compass_Backend::accumulate_sample does it (@b9a5c47): rotate_field (the standard rotation of
// COMPASS_ORIENT, or for 101 the custom one, from_euler(CUST_ROT1_ROLL, _PITCH, _YAW) = Rz Ry Rx), then
// correct_field: mag += COMPASS_OFS; mag = [DIA/ODI] * mag. Milligauss in, milligauss out (1 uT = 10 mG).
Vector3 ardupilot_body_ut(const std::string& text, const Vector3& raw_ut) {
  const int orient = static_cast<int>(number_after(text, "\nCOMPASS_ORIENT,"));
  const Matrix3 p = orient == 101 ? rotation_from_euler_deg(number_after(text, "\nCUST_ROT1_ROLL,"),
                                                            number_after(text, "\nCUST_ROT1_PITCH,"),
                                                            number_after(text, "\nCUST_ROT1_YAW,"))
                                  : rotation_matrix(rotation_entry(Firmware::kArduPilot, orient));
  const Vector3 ofs = vector_after(text, "\nCOMPASS_OFS_", "X", "Y", "Z", ",");
  const Matrix3 m = symmetric(vector_after(text, "\nCOMPASS_DIA_", "X", "Y", "Z", ","),
                              vector_after(text, "\nCOMPASS_ODI_", "X", "Y", "Z", ","));
  return m * (p * (10.0 * raw_ut) + ofs) / 10.0;
}

// PX4, as calibration::Magnetometer::Correct does it (Magnetometer.hpp @033e9ce): rotation * (scale * (data -
// offset)), the rotation get_rot_matrix(CAL_MAG0_ROT). Gauss in, gauss out (1 uT = 0.01 G).
Vector3 px4_body_ut(const std::string& text, const Vector3& raw_ut) {
  const Matrix3 p = rotation_matrix(
      rotation_entry(Firmware::kPx4, static_cast<int>(number_after(text, "\nparam set CAL_MAG0_ROT "))));
  const Vector3 off = vector_after(text, "\nparam set CAL_MAG0_", "X", "Y", "Z", "OFF ");
  const Matrix3 s = symmetric(vector_after(text, "\nparam set CAL_MAG0_", "X", "Y", "Z", "SCALE "),
                              vector_after(text, "\nparam set CAL_MAG0_", "X", "Y", "Z", "ODIAG "));
  return 100.0 * (p * (s * (raw_ut / 100.0 - off)));
}

class MountEmit : public ::testing::Test {
 protected:
  // A 1500-sample tumble whose magnetometer is mounted at `mount` (sensor -> body; the simulator's
  // misalignment_deg is its roll, pitch, yaw with M = Rz Ry Rx).
  void simulate(const Matrix3& mount) {
    const Vector3 rpy = roll_pitch_yaw_deg(mount);
    const json scenario = {{"seed", 11},
                           {"field", {{"magnitude", 50.0}, {"inclination_deg", 60.0}}},
                           {"sensor", {{"scale_factors", {1.05, 0.96, 1.02}}, {"hard_iron", {10.0, -5.0, 8.0}}}},
                           {"noise", {{"sigma", 0.05}}},
                           {"sampling", {{"pattern", "tumble"}, {"samples", 1500}}},
                           {"imu", {{"accel_noise", 0.02}, {"misalignment_deg", {rpy(0), rpy(1), rpy(2)}}}}};
    write_text(dir / "s.json", scenario.dump());
    const RunResult sim =
        run_magbench(dir, "simulate " + shell_quoted(dir / "s.json") + " -o " + shell_quoted(dir / "imu.csv"));
    ASSERT_EQ(sim.exit_code, 0) << sim.err;
    ReadOptions options;
    options.columns = {"mx", "my", "mz"};
    raw = read_samples((dir / "imu.csv").string(), options).values;
  }
  RunResult calibrate(const std::string& args) {
    return run_magbench(dir,
                        "calibrate --method ml --field 50 --units uT " + args + " " + shell_quoted(dir / "imu.csv"));
  }
  // calibrate's JSON and its body-frame output W_b (raw - o) per sample.
  void aligned_reference() {
    const RunResult run = calibrate("-q");
    ASSERT_EQ(run.exit_code, 0) << run.err;
    doc = json::parse(run.out);
    ASSERT_EQ(doc["frame"], "accelerometer");
    const Matrix3 w = matrix_of(doc["matrix"]);
    const Vector3 o(doc["offset"][0].get<double>(), doc["offset"][1].get<double>(), doc["offset"][2].get<double>());
    body.resize(3, raw.cols());
    for (Eigen::Index k = 0; k < raw.cols(); ++k) body.col(k) = w * (raw.col(k) - o);
    sensor_to_body = matrix_of(doc["mount_orientation"]["sensor_to_body"]);
  }
  // apply of the export reads the orientation parameter back: its output is what the firmware computes, and its
  // header names the body frame.
  void expect_apply_matches_firmware(const std::string& text, const std::string& format) {
    write_text(dir / "cal.txt", text);
    const RunResult applied =
        run_magbench(dir, "apply " + shell_quoted(dir / "cal.txt") + " " + shell_quoted(dir / "imu.csv"));
    ASSERT_EQ(applied.exit_code, 0) << applied.err;
    EXPECT_NE(applied.out.substr(0, applied.out.find('\n')).find("frame: the accelerometer's axes"), std::string::npos)
        << applied.out.substr(0, 300);
    ReadOptions options;
    options.columns = {"x", "y", "z"};  // apply names the corrected columns x, y, z
    const Samples<3> got = parse_samples(applied.out, options, "apply").values;
    ASSERT_EQ(got.cols(), raw.cols());
    for (Eigen::Index k = 0; k < raw.cols(); ++k) {
      const Vector3 want = format == "ardupilot" ? ardupilot_body_ut(text, raw.col(k)) : px4_body_ut(text, raw.col(k));
      EXPECT_LT((got.col(k) - want).norm(), 1e-9 * want.norm()) << format << " " << k;
    }
  }
  ScratchDir dir;
  Samples<3> raw, body;
  json doc;
  Matrix3 sensor_to_body = Matrix3::Identity();
};

TEST_F(MountEmit, AStandardRotationPlusTwoDegreesIsNamedAndTheFirmwareOutputIsOffByTheStatedResidualOnly) {
  // ROTATION_ROLL_90_YAW_45 (17 in both firmwares) and 2 degrees about a skew axis.
  const Matrix3 extra = Eigen::AngleAxisd(deg_to_rad(2.0), Vector3(0.3, -0.5, 0.8).normalized()).toRotationMatrix();
  simulate(extra * rotation_matrix(rotation_entry(Firmware::kArduPilot, 17)));
  aligned_reference();
  for (const char* firmware : {"ardupilot", "px4"}) {
    const json& m = doc["mount_orientation"][firmware];
    EXPECT_EQ(m["number"], 17) << firmware;
    EXPECT_EQ(m["name"], "ROTATION_ROLL_90_YAW_45") << firmware;
    EXPECT_NEAR(m["residual_deg"].get<double>(), 2.0, 0.05) << firmware;  // the estimate's error is ~0.01 deg
    EXPECT_EQ(m["warning"], false) << firmware;
  }
  EXPECT_EQ(doc["mount_orientation"]["ardupilot"]["parameter"], "COMPASS_ORIENT");
  EXPECT_EQ(doc["mount_orientation"]["px4"]["parameter"], "CAL_MAG0_ROT");
  for (const char* format : {"ardupilot", "px4"}) {
    const RunResult run = calibrate(fmt::format("-q --emit {}", format));
    ASSERT_EQ(run.exit_code, 0) << format << run.err;
    EXPECT_EQ(run.err.find("warning"), std::string::npos) << run.err;
    const std::string& text = run.out;
    const bool ardupilot = std::string(format) == "ardupilot";
    EXPECT_EQ(number_after(text, ardupilot ? "\nCOMPASS_ORIENT," : "\nparam set CAL_MAG0_ROT "), 17.0) << text;
    EXPECT_NE(text.find("Frame: "), std::string::npos) << text;
    EXPECT_NE(text.find("Residual not represented: "), std::string::npos) << text;
    const double residual = doc["mount_orientation"][format]["residual_deg"].get<double>();
    const Matrix3 e =
        sensor_to_body *
        rotation_matrix(rotation_entry(ardupilot ? Firmware::kArduPilot : Firmware::kPx4, 17)).transpose();
    double largest = 0.0;
    for (Eigen::Index k = 0; k < raw.cols(); ++k) {
      const Vector3 got = ardupilot ? ardupilot_body_ut(text, raw.col(k)) : px4_body_ut(text, raw.col(k));
      const Vector3 want = body.col(k);
      EXPECT_NEAR(got.norm(), want.norm(), 1e-9 * want.norm());  // the symmetric factor keeps the magnitude
      EXPECT_LT((e * got - want).norm(), 1e-9 * want.norm());    // the direction is off by the residual E alone
      largest = std::max(largest, angle_between_deg(got, want));
    }
    EXPECT_LE(largest, residual + 1e-9) << format;
    EXPECT_GT(largest, 0.75 * residual) << format;  // and it is there, not hidden
    expect_apply_matches_firmware(text, format);
  }
}

TEST_F(MountEmit, AMinus30DegreeMountWarnsIsWrittenAsArduPilotsCustomRotationAndRefusedForPx4) {
  simulate(rotation_from_euler_deg(1.0, -2.0, -30.0));
  const RunResult plain = calibrate("");
  ASSERT_EQ(plain.exit_code, 0) << plain.err;
  const json out = json::parse(plain.out);
  for (const char* firmware : {"ardupilot", "px4"}) {
    EXPECT_EQ(out["mount_orientation"][firmware]["warning"], true) << firmware;
    EXPECT_EQ(out["mount_orientation"][firmware]["name"], "ROTATION_YAW_315") << firmware;
    EXPECT_GT(out["mount_orientation"][firmware]["residual_deg"].get<double>(), 14.0) << firmware;
  }
  EXPECT_NE(plain.err.find("warning: the magnetometer is mounted 15."), std::string::npos) << plain.err;
  EXPECT_NE(plain.err.find("nearest ArduPilot standard rotation (COMPASS_ORIENT = 7, ROTATION_YAW_315)"),
            std::string::npos)
      << plain.err;
  EXPECT_NE(plain.err.find("nearest PX4 standard rotation (CAL_MAG0_ROT = 7, ROTATION_YAW_315)"), std::string::npos)
      << plain.err;

  // PX4: exit 3, one message on stderr, nothing on stdout, no file.
  const RunResult px4 = calibrate("-q --emit px4 -o " + shell_quoted(dir / "cal.px4"));
  EXPECT_EQ(px4.exit_code, 3) << px4.err;
  EXPECT_TRUE(px4.out.empty());
  EXPECT_FALSE(std::filesystem::exists(dir / "cal.px4"));
  EXPECT_EQ(std::count(px4.err.begin(), px4.err.end(), '\n'), 1) << px4.err;  // the refusal alone, no warning before it
  EXPECT_NE(px4.err.find("ROTATION_YAW_315"), std::string::npos) << px4.err;
  EXPECT_NE(px4.err.find("--emit ardupilot writes it as a custom rotation"), std::string::npos) << px4.err;

  // ArduPilot: the custom rotation carries the whole alignment, so the firmware reproduces the body frame exactly.
  aligned_reference();
  const RunResult ardupilot = calibrate("-q --emit ardupilot");
  ASSERT_EQ(ardupilot.exit_code, 0) << ardupilot.err;
  const std::string& text = ardupilot.out;
  EXPECT_EQ(number_after(text, "\nCOMPASS_ORIENT,"), 101.0) << text;
  EXPECT_EQ(number_after(text, "\nCUST_ROT_ENABLE,"), 1.0) << text;
  EXPECT_NE(text.find("Residual not represented: none"), std::string::npos) << text;
  EXPECT_NE(text.find("COMPASS_ORIENT 7 = ROTATION_YAW_315"), std::string::npos) << text;
  EXPECT_NEAR(number_after(text, "\nCUST_ROT1_YAW,"), -30.0, 0.1) << text;
  for (Eigen::Index k = 0; k < raw.cols(); ++k) {
    const Vector3 want = body.col(k);
    EXPECT_LT((ardupilot_body_ut(text, raw.col(k)) - want).norm(), 1e-9 * want.norm()) << k;
  }
  expect_apply_matches_firmware(text, "ardupilot");
}

}  // namespace
}  // namespace magbench
