// Mount orientation (issue 15): the standard rotations of ArduPilot and PX4, the nearest one to an alignment, and
// the aligned --emit ardupilot / px4 exports applied the way each firmware applies them.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <map>
#include <random>
#include <set>
#include <string>

#include "magbench/firmware/exports.hpp"
#include "magbench/firmware/orientation.hpp"
#include "orientation_support.hpp"
#include "test_support.hpp"

namespace magbench {
namespace {

using namespace magbench::testing;

// A matrix from the images of the sensor axes in the body frame: column j is P e_j.
Matrix3 from_columns(const Vector3& x_image, const Vector3& y_image, const Vector3& z_image) {
  Matrix3 m;
  m << x_image, y_image, z_image;
  return m;
}

Matrix3 axis_angle(const Vector3& axis, double degrees) {
  return Eigen::AngleAxisd(deg_to_rad(degrees), axis.normalized()).toRotationMatrix();
}

TEST(OrientationTables, EnumerationsAreTheFirmwaresWithoutCustomOrMax) {
  // ArduPilot rotations.h @08b63b0 ends with ROTATION_PITCH_7 = 41; ROLL_45 / ROLL_315 follow (42, 43).
  const auto& ardupilot = standard_rotations(Firmware::kArduPilot);
  ASSERT_EQ(ardupilot.size(), 44u);
  const auto& px4 = standard_rotations(Firmware::kPx4);
  ASSERT_EQ(px4.size(), 48u);  // PX4 rotation.h @019b565: ROTATION_NONE = 0 .. ROTATION_ROLL_270_YAW_315 = 47
  for (const auto* table : {&ardupilot, &px4}) {
    for (std::size_t i = 0; i < table->size(); ++i) {
      EXPECT_EQ((*table)[i].number, static_cast<int>(i));  // numbered without gaps, in enumeration order
      EXPECT_EQ(std::string((*table)[i].name).find("CUSTOM"), std::string::npos);
      const Matrix3 p = rotation_matrix((*table)[i]);
      EXPECT_LT((p.transpose() * p - Matrix3::Identity()).norm(), 1e-15) << (*table)[i].name;
      EXPECT_NEAR(p.determinant(), 1.0, 1e-15) << (*table)[i].name;
    }
  }
  EXPECT_STREQ(rotation_entry(Firmware::kArduPilot, 38).name, "ROTATION_ROLL_90_PITCH_68_YAW_293");
  EXPECT_STREQ(rotation_entry(Firmware::kPx4, 44).name, "ROTATION_PITCH_9_YAW_180");
}

// The matrices written out from each firmware's own code (vector3.cpp Vector3<T>::rotate, rotation.cpp rotate_3f,
// quaternion.cpp from_rotation), not from the roll/pitch/yaw our table holds.
TEST(OrientationTables, NamedEntriesMatchTheFirmwaresOwnMatrices) {
  const Vector3 ex = Vector3::UnitX(), ey = Vector3::UnitY(), ez = Vector3::UnitZ();
  // ArduPilot YAW_90: "tmp = x; x = -y; y = tmp": the sensor's x axis points along the body's y (to the right).
  EXPECT_EQ(rotation_matrix(rotation_entry(Firmware::kArduPilot, 2)), from_columns(ey, -ex, ez));
  // ArduPilot PITCH_270: "tmp = z; z = x; x = -tmp": (x, y, z) -> (-z, y, x).
  EXPECT_EQ(rotation_matrix(rotation_entry(Firmware::kArduPilot, 25)), from_columns(ez, ey, -ex));
  // ArduPilot ROLL_90_PITCH_90: roll 90 (x, -z, y), then pitch 90 (z', y', -x'): (x, y, z) -> (y, -z, -x).
  EXPECT_EQ(rotation_matrix(rotation_entry(Firmware::kArduPilot, 28)), from_columns(-ez, ex, -ey));
  // ArduPilot ROLL_180_YAW_90: "tmp = x; x = y; y = tmp; z = -z".
  EXPECT_EQ(rotation_matrix(rotation_entry(Firmware::kArduPilot, 10)), from_columns(ey, ex, -ez));
  // ArduPilot PITCH_7: x = cos x + sin z, z = -sin x + cos z with vector3.cpp's constants.
  const double s7 = 0.1218693434051474899781908334262, c7 = 0.99254615164132198312785249072476;
  Matrix3 pitch7;
  pitch7 << c7, 0, s7, 0, 1, 0, -s7, 0, c7;
  EXPECT_LT((rotation_matrix(rotation_entry(Firmware::kArduPilot, 41)) - pitch7).norm(), 1e-15);
  // ArduPilot 38, written out in vector3.cpp (6 digits): roll 90, pitch 68.8, yaw 293.3.
  Matrix3 ap38;
  ap38 << 0.143039, 0.368776, -0.918446, -0.332133, -0.856289, -0.395546, -0.932324, 0.361625, 0.0;
  EXPECT_LT((rotation_matrix(rotation_entry(Firmware::kArduPilot, 38)) - ap38).cwiseAbs().maxCoeff(), 1e-6);
  // ArduPilot ROLL_45: quaternion (cos 22.5, sin 22.5, 0, 0), +45 degrees about x.
  const double h = std::sqrt(0.5);
  EXPECT_LT((rotation_matrix(rotation_entry(Firmware::kArduPilot, 42)) -
             from_columns(ex, Vector3(0, h, h), Vector3(0, -h, h)))
                .norm(),
            1e-16);
  // PX4 ROLL_270_YAW_180 (41): rotate_3f "x = -x; tmp = y; y = -z; z = -tmp": (x, y, z) -> (-x, -z, -y).
  EXPECT_EQ(rotation_matrix(rotation_entry(Firmware::kPx4, 41)), from_columns(-ex, -ez, -ey));
  // PX4 ROLL_90_YAW_90 (18): rotate_3f @495b129 "tmp = x; x = z; z = y; y = tmp": (x, y, z) -> (z, x, y).
  EXPECT_EQ(rotation_matrix(rotation_entry(Firmware::kPx4, 18)), from_columns(ey, ez, ex));
  // PX4 PITCH_9_YAW_180 (44), rotate_3f's constants.
  Matrix3 px44;
  px44 << -0.987688, 0, -0.156434, 0, -1, 0, -0.156434, 0, 0.987688;
  EXPECT_LT((rotation_matrix(rotation_entry(Firmware::kPx4, 44)) - px44).cwiseAbs().maxCoeff(), 1e-6);
}

TEST(OrientationNearest, EveryStandardRotationIsItsOwnNearestWithZeroResidual) {
  std::map<Firmware, std::set<std::pair<int, int>>> duplicates;
  for (const Firmware firmware : {Firmware::kArduPilot, Firmware::kPx4}) {
    for (const StandardRotation& r : standard_rotations(firmware)) {
      const Matrix3 p = rotation_matrix(r);
      const MountOrientation found = nearest_standard_rotation(p, firmware);
      EXPECT_LT(found.residual_deg, 1e-6) << r.name;
      EXPECT_FALSE(found.warning()) << r.name;
      EXPECT_LT((found.standard - p).norm(), 1e-12) << r.name;
      EXPECT_LE(found.number, r.number) << r.name;
      if (found.number != r.number) duplicates[firmware].insert({found.number, r.number});
    }
  }
  // ArduPilot lists two rotations twice; its quaternion.cpp (@ed6274b, from_rotation) gives each pair one case.
  const std::set<std::pair<int, int>> ardupilot_duplicates = {{10, 27}, {14, 26}};
  EXPECT_EQ(duplicates[Firmware::kArduPilot], ardupilot_duplicates);
  // PX4 has those two and, among the entries it added after 40, three more rotations already listed: PITCH_90_YAW_180
  // = ROLL_180_PITCH_90, ROLL_270_YAW_180 = ROLL_90_PITCH_180, ROLL_270_YAW_270 = ROLL_90_PITCH_180_YAW_90 (each
  // checked by hand from rotate_3f: (x, y, z) -> (-z, -y, -x), (-x, -z, -y), (z, -x, -y)).
  const std::set<std::pair<int, int>> px4_duplicates = {{10, 27}, {14, 26}, {29, 43}, {31, 41}, {36, 42}};
  EXPECT_EQ(duplicates[Firmware::kPx4], px4_duplicates);
}

TEST(OrientationNearest, TwoDegreesOffAStandardRotationIsFoundWithTwoDegreesResidual) {
  std::mt19937 rng(15);
  std::normal_distribution<double> normal;
  for (const Firmware firmware : {Firmware::kArduPilot, Firmware::kPx4}) {
    for (const int number : {0, 3, 19, 28, 38, 40}) {
      const Vector3 axis(normal(rng), normal(rng), normal(rng));
      const Matrix3 p = rotation_matrix(rotation_entry(firmware, number));
      for (const Matrix3& r : {Matrix3(axis_angle(axis, 2.0) * p), Matrix3(p * axis_angle(axis, -2.0))}) {
        const MountOrientation found = nearest_standard_rotation(r, firmware);
        EXPECT_EQ(found.number, number);
        EXPECT_NEAR(found.residual_deg, 2.0, 1e-9);
        EXPECT_FALSE(found.warning());
        EXPECT_LT((found.residual * found.standard - r).norm(), 1e-12);  // R = E P
      }
    }
  }
}

TEST(OrientationNearest, AMinus30DegreeYawMountIsNoStandardRotationAndWarns) {
  const Matrix3 r = rotation_from_euler_deg(0, 0, -30);
  for (const Firmware firmware : {Firmware::kArduPilot, Firmware::kPx4}) {
    const MountOrientation found = nearest_standard_rotation(r, firmware);
    EXPECT_GE(found.residual_deg, 15.0 - 1e-9);
    EXPECT_NEAR(found.residual_deg, 15.0, 1e-9);  // halfway between YAW_315 and NONE
    EXPECT_EQ(found.name, "ROTATION_YAW_315");
    EXPECT_TRUE(found.warning());
    EXPECT_NE(mount_orientation_warning(found).find("ROTATION_YAW_315"), std::string::npos);
  }
  // 3 degrees is still a standard mount; a little more is not.
  EXPECT_FALSE(nearest_standard_rotation(rotation_from_euler_deg(0, 0, 92.99), Firmware::kPx4).warning());
  EXPECT_TRUE(nearest_standard_rotation(rotation_from_euler_deg(0, 0, 93.01), Firmware::kPx4).warning());
}

// The enumerations agree up to 40 and differ after it (ArduPilot rotations.h @08b63b0, PX4 rotation.h @019b565).
TEST(OrientationNearest, ArduPilotAndPx4NumbersDifferWhereTheirEnumerationsDo) {
  EXPECT_STREQ(rotation_entry(Firmware::kArduPilot, 41).name, "ROTATION_PITCH_7");
  EXPECT_STREQ(rotation_entry(Firmware::kPx4, 41).name, "ROTATION_ROLL_270_YAW_180");
  for (int n = 0; n <= 37; ++n) {  // same names and angles
    EXPECT_STREQ(rotation_entry(Firmware::kArduPilot, n).name, rotation_entry(Firmware::kPx4, n).name);
    EXPECT_EQ(rotation_matrix(rotation_entry(Firmware::kArduPilot, n)),
              rotation_matrix(rotation_entry(Firmware::kPx4, n)));
  }
  // A board pitched 7 degrees: ArduPilot has it (41), PX4 does not (nearest: none, 7 degrees off).
  const nlohmann::json pitch7 = mount_orientation_json(rotation_from_euler_deg(0, 7, 0));
  EXPECT_EQ(pitch7["ardupilot"]["number"], 41);
  EXPECT_EQ(pitch7["ardupilot"]["warning"], false);
  EXPECT_EQ(pitch7["px4"]["name"], "ROTATION_NONE");
  EXPECT_NEAR(pitch7["px4"]["residual_deg"].get<double>(), 7.0, 1e-9);
  EXPECT_EQ(pitch7["px4"]["warning"], true);
  // PX4's 44 (pitch 9, yaw 180) is ArduPilot's YAW_180 nine degrees off.
  const nlohmann::json px44 = mount_orientation_json(rotation_from_euler_deg(0, 9, 180));
  EXPECT_EQ(px44["px4"]["number"], 44);
  EXPECT_EQ(px44["ardupilot"]["name"], "ROTATION_YAW_180");
  EXPECT_NEAR(px44["ardupilot"]["residual_deg"].get<double>(), 9.0, 1e-9);
  // Entry 38 has the same name and number in both, but PX4 builds it from whole degrees (68, 293) and ArduPilot
  // from 68.8, 293.3: the same number is a different mount, most of a degree apart.
  const double apart = rotation_angle_deg(rotation_matrix(rotation_entry(Firmware::kArduPilot, 38)) *
                                          rotation_matrix(rotation_entry(Firmware::kPx4, 38)).transpose());
  EXPECT_GT(apart, 0.5);
  EXPECT_LT(apart, 1.5);
}

TEST(OrientationNearest, JsonGivesBothFirmwaresAndRefusesWhatIsNotARotation) {
  const nlohmann::json j = mount_orientation_json(rotation_from_euler_deg(0, 0, -30));
  for (const char* firmware : {"ardupilot", "px4"}) {
    ASSERT_TRUE(j.contains(firmware));
    EXPECT_EQ(j[firmware]["name"], "ROTATION_YAW_315");
    EXPECT_EQ(j[firmware]["number"], 7);
    EXPECT_NEAR(j[firmware]["residual_deg"].get<double>(), 15.0, 1e-9);
    EXPECT_EQ(j[firmware]["warning"], true);
  }
  EXPECT_EQ(j["ardupilot"]["parameter"], "COMPASS_ORIENT");
  EXPECT_EQ(j["px4"]["parameter"], "CAL_MAG0_ROT");
  EXPECT_THROW(mount_orientation_json(Vector3(1, 1, -1).asDiagonal().toDenseMatrix()), InputError);  // a reflection
  EXPECT_THROW(mount_orientation_json(2.0 * Matrix3::Identity()), InputError);
  EXPECT_THROW(mount_orientation_json(Matrix3::Constant(std::nan(""))), InputError);
}

TEST(OrientationNearest, PolarDecompositionSplitsABodyFrameMatrix) {
  Matrix3 w;
  w << 1.1, 0.05, -0.02, 0.05, 0.93, 0.01, -0.02, 0.01, 1.02;
  const Matrix3 r = rotation_from_euler_deg(10, -20, 130);
  const PolarFactors f = polar_decomposition(r * w);
  EXPECT_LT((f.rotation - r).norm(), 1e-12);
  EXPECT_LT((f.symmetric - w).norm(), 1e-12);
}

// --- aligned exports, applied as the firmware applies them ---

struct Aligned {
  Calibration<3> cal;  // W symmetric (magnetometer frame), offset and field in uT
  Matrix3 r;           // sensor -> body
  Vector3 body(const Vector3& raw_ut) const { return r * cal.compensation_matrix * (raw_ut - cal.offset); }
};

Aligned aligned(const Matrix3& r) {
  Aligned a;
  a.cal.compensation_matrix << 1.08, 0.04, -0.03, 0.04, 0.95, 0.02, -0.03, 0.02, 1.01;
  a.cal.offset = Vector3(12.5, -7.25, 30.0);
  a.cal.field_norm = 48.0;
  a.r = r;
  return a;
}

// The integer after `label` in the text.
int int_after(const std::string& text, const std::string& label) {
  const std::size_t at = text.find(label);
  EXPECT_NE(at, std::string::npos) << label;
  return std::stoi(text.substr(at + label.size()));
}

std::vector<Vector3> raw_samples() {
  std::mt19937 rng(7);
  std::normal_distribution<double> normal(0.0, 40.0);
  std::vector<Vector3> out;
  for (int i = 0; i < 200; ++i) out.emplace_back(normal(rng), normal(rng), normal(rng));
  return out;
}

// The number after `label` (a parameter's value), read from the text itself, not by import_calibration (which
Matrix3 symmetric_from(const std::string& text, const std::string& d, const std::string& o, const std::string& sep) {
  auto v = [&](const std::string& prefix, const char* axis, const std::string& suffix) {
    return number_after(text, prefix + axis + suffix);
  };
  Matrix3 m;
  if (sep == ",") {  // ArduPilot: COMPASS_DIA_X, ...
    m << v(d, "X", ","), v(o, "X", ","), v(o, "Y", ","), v(o, "X", ","), v(d, "Y", ","), v(o, "Z", ","), v(o, "Y", ","),
        v(o, "Z", ","), v(d, "Z", ",");
  } else {  // PX4: param set CAL_MAG0_XSCALE ...
    m << v(d, "X", "SCALE "), v(o, "X", "ODIAG "), v(o, "Y", "ODIAG "), v(o, "X", "ODIAG "), v(d, "Y", "SCALE "),
        v(o, "Z", "ODIAG "), v(o, "Y", "ODIAG "), v(o, "Z", "ODIAG "), v(d, "Z", "SCALE ");
  }
  return m;
}

// ArduPilot: body = M (P raw + OFS), in milligauss (1 uT = 10 mG). PX4: body = P S (raw - OFF), in gauss.
Vector3 firmware_body(const std::string& text, ExportFormat format, const Vector3& raw_ut) {
  Vector3 out;
  if (format == ExportFormat::kArduPilot) {
    const Matrix3 p = rotation_matrix(rotation_entry(Firmware::kArduPilot, int_after(text, "\nCOMPASS_ORIENT,")));
    const Vector3 ofs(number_after(text, "\nCOMPASS_OFS_X,"), number_after(text, "\nCOMPASS_OFS_Y,"),
                      number_after(text, "\nCOMPASS_OFS_Z,"));
    const Matrix3 m = symmetric_from(text, "\nCOMPASS_DIA_", "\nCOMPASS_ODI_", ",");
    out = m * (p * (10.0 * raw_ut) + ofs) / 10.0;
  } else {
    const Matrix3 p = rotation_matrix(rotation_entry(Firmware::kPx4, int_after(text, "\nparam set CAL_MAG0_ROT ")));
    const Vector3 off(number_after(text, "\nparam set CAL_MAG0_XOFF "),
                      number_after(text, "\nparam set CAL_MAG0_YOFF "),
                      number_after(text, "\nparam set CAL_MAG0_ZOFF "));
    const Matrix3 sm = symmetric_from(text, "\nparam set CAL_MAG0_", "\nparam set CAL_MAG0_", " ");
    out = p * sm * (raw_ut / 100.0 - off) * 100.0;
  }
  // Read back, the export is that body-frame calibration (in the firmware's units).
  const Calibration<3> parsed = std::get<Calibration<3>>(import_calibration(text, format, "x").calibration);
  const double unit = format == ExportFormat::kArduPilot ? 10.0 : 0.01;
  EXPECT_LT((parsed.apply(Samples<3>(unit * raw_ut)).col(0) / unit - out).norm(), 1e-9 * out.norm());
  return out;
}

TEST(OrientationExport, AStandardMountReproducesTheAlignedBodyFrameOutput) {
  for (const ExportFormat format : {ExportFormat::kArduPilot, ExportFormat::kPx4}) {
    const Firmware firmware = format == ExportFormat::kArduPilot ? Firmware::kArduPilot : Firmware::kPx4;
    for (const int number : {0, 6, 19, 33, 40}) {
      const Aligned a = aligned(rotation_matrix(rotation_entry(firmware, number)));
      const std::string text = export_calibration(a.cal, format, "test", "uT", 1.0, ExportAlignment{a.r});
      EXPECT_EQ(int_after(text, format == ExportFormat::kArduPilot ? "\nCOMPASS_ORIENT," : "\nparam set CAL_MAG0_ROT "),
                number);
      EXPECT_NE(text.find("Residual not represented: 0.0000 deg"), std::string::npos) << text;
      for (const Vector3& raw : raw_samples()) {
        const Vector3 want = a.body(raw);
        EXPECT_LT((firmware_body(text, format, raw) - want).norm(), 1e-9 * want.norm()) << number;
      }
    }
  }
}

TEST(OrientationExport, AResidualIsStatedAndIsExactlyTheDirectionErrorLeft) {
  const Vector3 axis(0.3, -0.5, 0.8);
  for (const ExportFormat format : {ExportFormat::kArduPilot, ExportFormat::kPx4}) {
    const Firmware firmware = format == ExportFormat::kArduPilot ? Firmware::kArduPilot : Firmware::kPx4;
    const Matrix3 e = axis_angle(axis, 2.0);
    const Aligned a = aligned(e * rotation_matrix(rotation_entry(firmware, 17)));
    const std::string text = export_calibration(a.cal, format, "test", "uT", 1.0, ExportAlignment{a.r});
    EXPECT_EQ(int_after(text, format == ExportFormat::kArduPilot ? "\nCOMPASS_ORIENT," : "\nparam set CAL_MAG0_ROT "),
              17);
    const Vector3 n = axis.normalized();
    EXPECT_NE(text.find(fmt::format("Residual not represented: 2.0000 deg about the body axis ({:.4f}, {:.4f}, {:.4f})",
                                    n(0), n(1), n(2))),
              std::string::npos)
        << text;
    double largest = 0.0;
    for (const Vector3& raw : raw_samples()) {
      const Vector3 want = a.body(raw);
      const Vector3 got = firmware_body(text, format, raw);
      EXPECT_NEAR(got.norm(), want.norm(), 1e-9 * want.norm());  // the magnitude is exact
      EXPECT_LT((e * got - want).norm(), 1e-9 * want.norm());    // and the direction off by the residual E
      largest = std::max(largest, angle_between_deg(got, want));
    }
    EXPECT_LE(largest, 2.0 + 1e-9);
    EXPECT_GT(largest, 1.5);  // the stated residual is there, not hidden
  }
}

TEST(OrientationExport, RefusesAMountNoStandardRotationDescribesForPx4AndOtherFormats) {
  const Aligned a = aligned(rotation_from_euler_deg(0, 0, -30));
  // PX4 has no custom rotation in the sources read (ArduPilot writes its custom one: tests/test_mount_emit.cpp).
  try {
    export_calibration(a.cal, ExportFormat::kPx4, "test", "uT", 1.0, ExportAlignment{a.r});
    ADD_FAILURE() << "a -30 degree mount was exported";
  } catch (const InputError& error) {
    const std::string what = error.what();
    EXPECT_NE(what.find("15.0 degrees"), std::string::npos) << what;
    EXPECT_NE(what.find("ROTATION_YAW_315"), std::string::npos) << what;
  }
  ASSERT_TRUE(unrepresentable_mount(ExportFormat::kPx4, a.r).has_value());
  EXPECT_FALSE(unrepresentable_mount(ExportFormat::kArduPilot, a.r).has_value());
  EXPECT_FALSE(
      unrepresentable_mount(ExportFormat::kPx4, rotation_from_euler_deg(0, 0, -43)).has_value());  // 2 deg off 315
  const std::string custom =
      export_calibration(a.cal, ExportFormat::kArduPilot, "test", "uT", 1.0, ExportAlignment{a.r});
  EXPECT_NE(custom.find("\nCOMPASS_ORIENT,101\n"), std::string::npos) << custom;
  for (const Vector3& raw : raw_samples()) {  // exact: rotate by from_euler(CUST_ROT1_*), then the symmetric matrix
    const Vector3 want = a.body(raw);
    const Matrix3 p =
        rotation_from_euler_deg(number_after(custom, "\nCUST_ROT1_ROLL,"), number_after(custom, "\nCUST_ROT1_PITCH,"),
                                number_after(custom, "\nCUST_ROT1_YAW,"));
    const Vector3 ofs(number_after(custom, "\nCOMPASS_OFS_X,"), number_after(custom, "\nCOMPASS_OFS_Y,"),
                      number_after(custom, "\nCOMPASS_OFS_Z,"));
    const Matrix3 m = symmetric_from(custom, "\nCOMPASS_DIA_", "\nCOMPASS_ODI_", ",");
    EXPECT_LT((m * (p * (10.0 * raw) + ofs) / 10.0 - want).norm(), 1e-9 * want.norm());
    // and read back, the body-frame calibration itself
    const Calibration<3> parsed =
        std::get<Calibration<3>>(import_calibration(custom, ExportFormat::kArduPilot, "x").calibration);
    EXPECT_LT((parsed.apply(Samples<3>(10.0 * raw)).col(0) / 10.0 - want).norm(), 1e-9 * want.norm());
  }
  // An orientation number that is no rotation is refused where it stands.
  std::string bad = custom;
  bad.replace(bad.find("\nCOMPASS_ORIENT,101"), 19, "\nCOMPASS_ORIENT,77");
  EXPECT_THROW(import_calibration(bad, ExportFormat::kArduPilot, "x"), InputError);
  EXPECT_THROW(export_calibration(a.cal, ExportFormat::kC, "t", "uT", 1.0, ExportAlignment{}), InputError);
  EXPECT_THROW(export_calibration(a.cal, ExportFormat::kArduPilot, "t", "", 1.0, ExportAlignment{}),
               InputError);  // no units
  Calibration<3> skew = a.cal;
  skew.compensation_matrix(0, 1) += 0.1;
  EXPECT_THROW(export_calibration(skew, ExportFormat::kPx4, "t", "uT", 1.0, ExportAlignment{}), InputError);
}

TEST(OrientationExport, WithoutAnAlignmentNoOrientationParameterIsWritten) {
  const Aligned a = aligned(Matrix3::Identity());
  const std::string ardupilot = export_calibration(a.cal, ExportFormat::kArduPilot, "t", "uT");
  EXPECT_EQ(ardupilot.find("COMPASS_ORIENT,"), std::string::npos);
  const std::string px4 = export_calibration(a.cal, ExportFormat::kPx4, "t", "uT");
  EXPECT_EQ(px4.find("param set CAL_MAG0_ROT"), std::string::npos);
  // An identity alignment writes the same numbers as no alignment, plus the orientation 0.
  const std::string aligned_px4 = export_calibration(a.cal, ExportFormat::kPx4, "t", "uT", 1.0, ExportAlignment{});
  EXPECT_NE(aligned_px4.find("param set CAL_MAG0_ROT 0\n" + px4.substr(px4.find("param set CAL_MAG0_XOFF"))),
            std::string::npos)
      << aligned_px4;
}

}  // namespace
}  // namespace magbench
