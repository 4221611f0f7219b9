#include "magbench/firmware/exports.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstring>

#include "magbench/firmware/orientation.hpp"
#include "magbench/io/json_io.hpp"

namespace magbench {
namespace {

const std::vector<std::string> kNames = {"json", "c", "ardupilot", "px4", "matlab", "magneto", "motioncal"};
constexpr const char* kSeparators = " \t\r\n,;:=[]{}()";

std::size_t line_of(std::string_view text, std::size_t offset) {
  return 1 +
         static_cast<std::size_t>(std::count(text.begin(), text.begin() + static_cast<std::ptrdiff_t>(offset), '\n'));
}

// The label's one occurrence in the text; a second one is refused (which of the two would the user mean?).
std::size_t find_once(std::string_view text, std::string_view label, const std::string& source, ExportFormat format) {
  const std::size_t at = text.find(label);
  if (at == std::string_view::npos) {
    throw InputError(
        fmt::format("{}: no '{}' found: expected a MagBench {} export", source, label, export_format_name(format)));
  }
  if (const std::size_t again = text.find(label, at + 1); again != std::string_view::npos) {
    std::string_view name = label;
    while (!name.empty() && std::strchr(kSeparators, name.front()) != nullptr) name.remove_prefix(1);
    while (!name.empty() && std::strchr(kSeparators, name.back()) != nullptr) name.remove_suffix(1);
    const std::size_t name_at = label.find(name);
    throw InputError(fmt::format("{}: '{}' appears again (first on line {})",
                                 text_location(text, again + name_at, source), name, line_of(text, at + name_at)));
  }
  return at;
}

// The n numbers that follow `label`, separated by blanks and punctuation of the formats. Each number must
// end at a separator: "1.2.3" is refused, not read as 1.2.
std::vector<double> numbers_after(std::string_view text, std::string_view label, int n, const std::string& source,
                                  ExportFormat format) {
  std::vector<double> values;
  std::size_t pos = find_once(text, label, source, format) + label.size();
  while (static_cast<int>(values.size()) < n) {
    while (pos < text.size() && std::strchr(kSeparators, text[pos]) != nullptr) ++pos;
    std::size_t end = pos;
    while (end < text.size() && std::strchr(kSeparators, text[end]) == nullptr) ++end;
    double x = 0.0;
    const char* begin = text.data() + pos;
    const auto [ptr, ec] = std::from_chars(begin, text.data() + end, x);
    if (pos >= text.size() || ec != std::errc() || ptr != text.data() + end || !std::isfinite(x)) {
      throw InputError(fmt::format(
          "{}: expected {} after '{}', found {}", text_location(text, pos, source),
          n == 1 ? std::string("a finite number") : fmt::format("{} finite numbers", n), label,
          pos >= text.size() ? std::string("the end of the file") : fmt::format("'{}'", text.substr(pos, end - pos))));
    }
    values.push_back(x);
    pos = end;
  }
  return values;
}

template <typename M>
std::string row(const M& m, int r, const char* separator) {
  std::string out;
  for (int c = 0; c < m.cols(); ++c) out += fmt::format("{}{}", c == 0 ? "" : separator, m(r, c));
  return out;
}

// Formats whose parameters describe a symmetric matrix: the symmetric polar factor, symmetric to the last
// bit (the factorisation leaves differences of an ulp between W_ij and W_ji).
Calibration<3> require_symmetric(Calibration<3> cal, ExportFormat format) {
  Matrix3& w = cal.compensation_matrix;
  if ((w - w.transpose()).norm() > 1e-12 * w.norm()) {
    throw InputError(
        fmt::format("--emit {} stores a symmetric matrix: calibrate with --canonical symmetric (the default)",
                    export_format_name(format)));
  }
  w = (0.5 * (w + w.transpose())).eval();
  return cal;
}

// The one line every export carries for `apply`: "data units: uT; input scale: 0.15".
std::string units_line(const std::string& data_units, double input_scale) {
  return fmt::format("data units: {}; input scale: {}", data_units.empty() ? "not recorded" : data_units, input_scale);
}

template <int Dim>
void check_exportable(const Calibration<Dim>& calibration) {
  if (const std::string problem = calibration_problem(calibration); !problem.empty()) {
    throw InputError(fmt::format("the calibration cannot be exported: {}", problem));
  }
}

const char* firmware_long_name(ExportFormat format) {
  switch (format) {
    case ExportFormat::kArduPilot:
      return "ArduPilot";
    case ExportFormat::kPx4:
      return "PX4";
    case ExportFormat::kMotionCal:
      return "MotionCal";
    default:
      return "";
  }
}

const char* unit_long_name(const std::string& units) {
  return units == "mG" ? "milligauss" : units == "G" ? "gauss" : units == "uT" ? "microtesla" : "nanotesla";
}

// The residual an aligned export could not represent, for its header: angle and axis (body frame).
std::string residual_text(const MountOrientation& o) {
  const Matrix3 skew = o.residual - o.residual.transpose();
  Vector3 axis(skew(2, 1), skew(0, 2), skew(1, 0));
  const std::string about = axis.norm() > 0.0 ? fmt::format(" about the body axis ({:.4f}, {:.4f}, {:.4f})",
                                                            (axis = axis.normalized())(0), axis(1), axis(2))
                                              : std::string();
  return fmt::format("{:.4f} deg{}", o.residual_deg, about);
}

// The firmware formats store offsets in their own units, so the data's must be known.
void check_data_units(ExportFormat format, const std::string& data_units) {
  const std::string firmware = firmware_units(format);
  if (!firmware.empty() && data_units.empty()) {
    throw InputError(
        fmt::format("--emit {}: {} stores the offset in {}: give the units of the data with --units nT|uT|mG|G",
                    export_format_name(format), firmware_long_name(format), unit_long_name(firmware)));
  }
  if (!data_units.empty()) nanotesla_per_unit(data_units);
}

// Roll, pitch, yaw (degrees) of R = Rz(yaw) Ry(pitch) Rx(roll): the convention of the firmwares' from_euler.
Vector3 roll_pitch_yaw_of(const Matrix3& r) {
  const double pitch = std::asin(std::clamp(-r(2, 0), -1.0, 1.0));
  return Vector3(rad_to_deg(std::atan2(r(2, 1), r(2, 2))), rad_to_deg(pitch), rad_to_deg(std::atan2(r(1, 0), r(0, 0))));
}

std::string px4_unrepresentable_mount_message(const MountOrientation& o, const Matrix3& sensor_to_body) {
  const Vector3 rpy = roll_pitch_yaw_of(sensor_to_body);
  return fmt::format(
      "--emit px4: {}; PX4's symmetric matrix cannot carry the residual, so its heading would be off by up to {:.1f} "
      "degrees. The PX4 sources read here accept standard rotations only (src/lib/sensor_calibration/Magnetometer.cpp "
      "@3e1c9d7 resets CAL_MAG0_ROT >= ROTATION_MAX to ROTATION_NONE); newer PX4 documents a custom Euler rotation "
      "(CAL_MAG0_ROLL/PITCH/YAW), not written here: the alignment is roll {:.3f}, pitch {:.3f}, yaw {:.3f} deg "
      "(Rz(yaw) Ry(pitch) Rx(roll)). --emit ardupilot writes it as a custom rotation, --emit json/c/matlab/magneto "
      "the body-frame matrix",
      mount_orientation_warning(o), o.residual_deg, rpy(0), rpy(1), rpy(2));
}

// ArduPilot's custom rotation (AP_CustomRotations, ArduPilot 4.2 and later): COMPASS_ORIENT 101 =
// ROTATION_CUSTOM_1 turns the reading by m = from_euler(CUST_ROT1_ROLL, _PITCH, _YAW) = Rz(yaw) Ry(pitch) Rx(roll)
// (libraries/AP_CustomRotations/AP_CustomRotations.cpp @0787455, AP_CustomRotation::init and rotate: v = m v;
// parameter names: AP_CustomRotations_params.cpp @ef273c6 "ROLL"/"PITCH"/"YAW" in the "1_" subgroup of
// AP_Vehicle's "CUST_ROT" group, enabled by CUST_ROT_ENABLE; values 100/101/102 listed for COMPASS_ORIENT in
// libraries/AP_Compass/AP_Compass.cpp @ee0be05). rotate_field applies it where it applies a standard rotation,
// before correct_field (AP_Compass_Backend.cpp @b9a5c47, where 4.1's ROTATION_CUSTOM = 100 with
// COMPASS_CUS_ROLL/PIT/YAW is built by the same from_euler), so the whole alignment R is carried exactly.
struct ArduPilotCustomRotation {
  Vector3 roll_pitch_yaw_deg;  // R = Rz(yaw) Ry(pitch) Rx(roll)
  Matrix3 matrix;              // that product, from the angles as written
};

// ArduPilot's parameter file; with an orientation, the aligned form (exports.hpp: COMPASS_ORIENT = P, OFS = -P o,
// M = P W P^T, `cal` already in that rotated frame); with a custom rotation, P is its matrix.
std::string ardupilot_text(const Calibration<3>& cal, const std::string& provenance, const std::string& units,
                           const MountOrientation* orientation, const ArduPilotCustomRotation* custom = nullptr) {
  const Matrix3& w = cal.compensation_matrix;
  const Vector3& o = cal.offset;
  std::string frame, orientation_lines;
  if (orientation == nullptr) {
    frame =
        "# Frame: ArduPilot applies these after rotating the reading by COMPASS_ORIENT (AHRS_ORIENTATION for an\n"
        "# internal compass), so they are for a recording in that rotated frame.\n";
  } else if (custom == nullptr) {
    frame = fmt::format(
        "# Frame: body (aligned with the accelerometer). ArduPilot rotates the reading by COMPASS_ORIENT = P, then\n"
        "# applies these (AP_Compass_Backend: rotate_field, then correct_field), so they are the calibration in\n"
        "# the rotated frame: offset P*o, matrix P W P^T (o, W the magnetometer-frame fit).\n"
        "# Orientation: COMPASS_ORIENT {} = {}, the nearest standard rotation to the alignment (sensor to\n"
        "# body). Residual not represented: {}.\n"
        "# ArduPilot's matrix is symmetric, so it cannot carry a rotation: the output is the aligned\n"
        "# calibration's turned back by the residual, its magnitude exact. COMPASS_ORIENT rotates an external\n"
        "# compass; an internal one is rotated by AHRS_ORIENTATION instead.\n",
        orientation->number, orientation->name, residual_text(*orientation));
    orientation_lines = fmt::format("COMPASS_ORIENT,{}\n", orientation->number);
  } else {
    const Vector3& rpy = custom->roll_pitch_yaw_deg;
    frame = fmt::format(
        "# Frame: body (aligned with the accelerometer). The nearest standard rotation, COMPASS_ORIENT {} = {},\n"
        "# leaves {},\n"
        "# more than {} degrees, which ArduPilot's symmetric matrix cannot carry (not representable).\n"
        "# Orientation: so the whole alignment (sensor to body) is written as ArduPilot's custom rotation, exactly:\n"
        "# COMPASS_ORIENT 101 = ROTATION_CUSTOM_1, CUST_ROT1_ROLL/PITCH/YAW = roll {:.4f}, pitch {:.4f}, yaw {:.4f} "
        "deg\n"
        "# (P = Rz(yaw) Ry(pitch) Rx(roll); ArduPilot 4.2 and later, CUST_ROT_ENABLE 1, then reboot; 4.1 and older:\n"
        "# COMPASS_ORIENT 100 with COMPASS_CUS_ROLL/PIT/YAW the same angles). Residual not represented: none.\n"
        "# ArduPilot rotates the reading by P, then applies these (rotate_field, then correct_field): offset P*o,\n"
        "# matrix P W P^T (o, W the magnetometer-frame fit). COMPASS_ORIENT rotates an external compass; an\n"
        "# internal one is rotated by AHRS_ORIENTATION instead.\n",
        orientation->number, orientation->name, residual_text(*orientation), kMountResidualWarningDeg, rpy(0), rpy(1),
        rpy(2));
    orientation_lines = fmt::format(
        "COMPASS_ORIENT,101\nCUST_ROT_ENABLE,1\nCUST_ROT1_ROLL,{}\nCUST_ROT1_PITCH,{}\n"
        "CUST_ROT1_YAW,{}\n",
        rpy(0), rpy(1), rpy(2));
  }
  return fmt::format(
      "# MagBench calibration for ArduPilot ({}); field {} mG\n"
      "# Units: COMPASS_OFS_* and the field in milligauss, ArduPilot's, converted from the data's; DIA and ODI are\n"
      "# dimensionless. {}\n"
      "{}"
      "# ArduPilot: mag += COMPASS_OFS; mag = [DIA_X ODI_X ODI_Y; ODI_X DIA_Y ODI_Z; ODI_Y ODI_Z DIA_Z] * mag\n"
      "{}"
      "COMPASS_OFS_X,{}\nCOMPASS_OFS_Y,{}\nCOMPASS_OFS_Z,{}\n"
      "COMPASS_DIA_X,{}\nCOMPASS_DIA_Y,{}\nCOMPASS_DIA_Z,{}\n"
      "COMPASS_ODI_X,{}\nCOMPASS_ODI_Y,{}\nCOMPASS_ODI_Z,{}\n",
      provenance, cal.field_norm, units, frame, orientation_lines, -o(0), -o(1), -o(2), w(0, 0), w(1, 1), w(2, 2),
      w(0, 1), w(0, 2), w(1, 2));
}

// PX4's `param set` lines; with an orientation, the aligned form (CAL_MAG0_ROT = P, OFF and S the fit's).
std::string px4_text(const Calibration<3>& cal, const std::string& provenance, const std::string& units,
                     const MountOrientation* orientation) {
  const Matrix3& w = cal.compensation_matrix;
  const Vector3& o = cal.offset;
  const std::string frame =
      orientation == nullptr
          ? std::string(
                "# Frame: the sensor frame, applied before the board-orientation rotation (CAL_MAG0_ROT, "
                "SENS_BOARD_ROT).\n")
          : fmt::format(
                "# Frame: the sensor frame; PX4 applies these, then rotates by CAL_MAG0_ROT = P into the body frame\n"
                "# (aligned with the accelerometer): body = P * S * (mag - OFF) (calibration::Magnetometer::Correct).\n"
                "# Orientation: CAL_MAG0_ROT {} = {}, the nearest standard rotation to the alignment (sensor to\n"
                "# body). Residual not represented: {}.\n"
                "# PX4's matrix is symmetric, so it cannot carry a rotation: the output is the aligned calibration's\n"
                "# turned back by the residual, its magnitude exact. CAL_MAG0_ROT rotates an external magnetometer; "
                "an\n"
                "# internal one is rotated by SENS_BOARD_ROT instead.\n",
                orientation->number, orientation->name, residual_text(*orientation));
  return fmt::format(
      "# MagBench calibration for PX4 ({}); field {} G\n"
      "# Units: CAL_MAG0_*OFF and the field in gauss, PX4's, converted from the data's; *SCALE and *ODIAG are\n"
      "# dimensionless. {}\n"
      "{}"
      "# PX4: mag = [XSCALE XODIAG YODIAG; XODIAG YSCALE ZODIAG; YODIAG ZODIAG ZSCALE] * (mag - OFF)\n"
      "{}"
      "param set CAL_MAG0_XOFF {}\nparam set CAL_MAG0_YOFF {}\nparam set CAL_MAG0_ZOFF {}\n"
      "param set CAL_MAG0_XSCALE {}\nparam set CAL_MAG0_YSCALE {}\nparam set CAL_MAG0_ZSCALE {}\n"
      "param set CAL_MAG0_XODIAG {}\nparam set CAL_MAG0_YODIAG {}\nparam set CAL_MAG0_ZODIAG {}\n",
      provenance, cal.field_norm, units, frame,
      orientation == nullptr ? std::string() : fmt::format("param set CAL_MAG0_ROT {}\n", orientation->number), o(0),
      o(1), o(2), w(0, 0), w(1, 1), w(2, 2), w(0, 1), w(0, 2), w(1, 2));
}

}  // namespace

const std::vector<std::string>& export_format_names() { return kNames; }

const char* export_format_name(ExportFormat format) { return kNames[static_cast<std::size_t>(format)].c_str(); }

ExportFormat parse_export_format(const std::string& name) {
  for (std::size_t i = 0; i < kNames.size(); ++i) {
    if (kNames[i] == name) return static_cast<ExportFormat>(i);
  }
  throw InputError(fmt::format("--emit '{}': expected one of {}", name, fmt::join(kNames, ", ")));
}

const char* firmware_units(ExportFormat format) {
  switch (format) {
    case ExportFormat::kArduPilot:
      return "mG";
    case ExportFormat::kPx4:
      return "G";
    case ExportFormat::kMotionCal:
      return "uT";
    default:
      return "";
  }
}

std::string export_calibration(const Calibration<3>& calibration, ExportFormat format, const std::string& provenance,
                               const std::string& data_units, double input_scale, const std::string& frame) {
  check_exportable(calibration);
  check_data_units(format, data_units);
  const std::string axes = frame.empty() ? "the recording's axes" : frame;
  const std::string firmware = firmware_units(format);
  const bool symmetric_only =
      format == ExportFormat::kArduPilot || format == ExportFormat::kPx4 || format == ExportFormat::kMotionCal;
  Calibration<3> cal = symmetric_only ? require_symmetric(calibration, format) : calibration;
  if (!firmware.empty()) cal = convert_units(cal, data_units, firmware);
  const Matrix3& w = cal.compensation_matrix;
  const Vector3& o = cal.offset;
  const std::string units = units_line(data_units, input_scale);
  switch (format) {
    case ExportFormat::kJson:
      break;
    case ExportFormat::kC:
      return fmt::format(
          "/* MagBench calibration ({}).\n"
          " * corrected = magbench_compensation_matrix * (raw - magbench_hard_iron_offset), in the units of the data;\n"
          " * |corrected| = magbench_field_norm for a perfect sample. Frame: {}; the matrix is\n"
          " * dimensionless.\n"
          " * {} */\n"
          "#ifndef MAGBENCH_CALIBRATION_H\n#define MAGBENCH_CALIBRATION_H\n\n"
          "static const double magbench_hard_iron_offset[3] = {{{}, {}, {}}};\n"
          "static const double magbench_compensation_matrix[3][3] = {{\n"
          "    {{{}}},\n    {{{}}},\n    {{{}}}}};\n"
          "static const double magbench_field_norm = {};\n\n#endif\n",
          provenance, axes, units, o(0), o(1), o(2), row(w, 0, ", "), row(w, 1, ", "), row(w, 2, ", "), cal.field_norm);
    case ExportFormat::kArduPilot:
      return ardupilot_text(cal, provenance, units, nullptr);
    case ExportFormat::kPx4:
      return px4_text(cal, provenance, units, nullptr);
    case ExportFormat::kMatlab: {
      const Matrix3 a = w.transpose();
      return fmt::format(
          "% MagBench calibration ({}), in magcal's convention for row vectors: C = (D - b) * A\n"
          "% {} (b and expmfs in the data's units, A dimensionless). Frame: {}.\n"
          "A = [{}; {}; {}];\nb = [{} {} {}];\nexpmfs = {};\n",
          provenance, units, axes, row(a, 0, " "), row(a, 1, " "), row(a, 2, " "), o(0), o(1), o(2), cal.field_norm);
    }
    case ExportFormat::kMagneto:
      return fmt::format(
          "MagBench calibration ({}) in Magneto's form: h_calibrated = A^-1 * (h - b)\n"
          "{} (b and the norm in the data's units, A^-1 dimensionless). Frame: {}.\n"
          "Norm of the magnetic field: {}\n"
          "Combined bias (b):\n{}  {}  {}\n"
          "Correction for combined scale factors, misalignments and soft iron (A^-1):\n{}\n{}\n{}\n",
          provenance, units, axes, cal.field_norm, o(0), o(1), o(2), row(w, 0, "  "), row(w, 1, "  "), row(w, 2, "  "));
    case ExportFormat::kMotionCal:
      return fmt::format(
          "MagBench calibration ({}) in MotionCal's form: corrected = mapping * (raw - offset)\n"
          "Units: offset and field in microtesla, MotionCal's, converted from the data's; the mapping is "
          "dimensionless.\n"
          "{}\n"
          "Frame: the raw sensor axes MotionCal receives.\n"
          "Magnetic Offset\n{}  {}  {}\n"
          "Magnetic Mapping\n{}\n{}\n{}\n"
          "Magnetic Field\n{}\n",
          provenance, units, o(0), o(1), o(2), row(w, 0, "  "), row(w, 1, "  "), row(w, 2, "  "), cal.field_norm);
  }
  throw InputError("the json form is written by calibrate itself");
}

std::string export_calibration(const Calibration<3>& calibration, ExportFormat format, const std::string& provenance,
                               const std::string& data_units, double input_scale, const ExportAlignment& alignment) {
  if (format != ExportFormat::kArduPilot && format != ExportFormat::kPx4) {
    throw InputError(
        fmt::format("--emit {}: the mount orientation of an aligned calibration is written by --emit ardupilot "
                    "and px4 only",
                    export_format_name(format)));
  }
  const Firmware firmware = format == ExportFormat::kArduPilot ? Firmware::kArduPilot : Firmware::kPx4;
  check_exportable(calibration);
  check_data_units(format, data_units);
  Calibration<3> cal = require_symmetric(calibration, format);
  const MountOrientation orientation = nearest_standard_rotation(alignment.sensor_to_body, firmware);
  if (orientation.warning() && firmware == Firmware::kArduPilot) {
    // Beyond 3 degrees: ArduPilot's custom rotation carries R exactly (ArduPilotCustomRotation above).
    ArduPilotCustomRotation custom;
    custom.roll_pitch_yaw_deg = roll_pitch_yaw_of(alignment.sensor_to_body);
    custom.matrix = rotation_from_euler_deg(custom.roll_pitch_yaw_deg(0), custom.roll_pitch_yaw_deg(1),
                                            custom.roll_pitch_yaw_deg(2));
    cal = convert_units(cal, data_units, firmware_units(format));
    const Matrix3& p = custom.matrix;
    cal.offset = (p * cal.offset).eval();
    const Matrix3 m = p * cal.compensation_matrix * p.transpose();
    cal.compensation_matrix = 0.5 * (m + m.transpose());
    return ardupilot_text(cal, provenance, units_line(data_units, input_scale), &orientation, &custom);
  }
  if (orientation.warning()) {
    throw InputError(px4_unrepresentable_mount_message(orientation, alignment.sensor_to_body));
  }
  cal = convert_units(cal, data_units, firmware_units(format));
  const std::string units = units_line(data_units, input_scale);
  if (firmware == Firmware::kPx4) return px4_text(cal, provenance, units, &orientation);
  // ArduPilot corrects after rotating: body = M (P raw + OFS) = P W (raw - o) for M = P W P^T, OFS = -P o.
  const Matrix3& p = orientation.standard;
  cal.offset = (p * cal.offset).eval();
  const Matrix3 m = p * cal.compensation_matrix * p.transpose();
  cal.compensation_matrix = 0.5 * (m + m.transpose());  // symmetric to the last bit, as ArduPilot stores it
  return ardupilot_text(cal, provenance, units, &orientation);
}

std::optional<std::string> unrepresentable_mount(ExportFormat format, const Matrix3& sensor_to_body) {
  if (format != ExportFormat::kPx4) return std::nullopt;
  const MountOrientation orientation = nearest_standard_rotation(sensor_to_body, Firmware::kPx4);
  if (!orientation.warning()) return std::nullopt;
  return px4_unrepresentable_mount_message(orientation, sensor_to_body);
}

std::string export_calibration(const Calibration<2>& cal, ExportFormat format, const std::string& provenance,
                               const std::string& data_units, double input_scale) {
  if (format != ExportFormat::kC && format != ExportFormat::kMatlab) {
    throw InputError(
        fmt::format("--emit {} with --planar: the format has no 2-D form (its calibrations are 3-D); a planar "
                    "calibration exports as json, c or matlab",
                    export_format_name(format)));
  }
  check_exportable(cal);
  if (!data_units.empty()) nanotesla_per_unit(data_units);
  const Matrix<2>& w = cal.compensation_matrix;
  const Vector<2>& o = cal.offset;
  const std::string units = units_line(data_units, input_scale);
  if (format == ExportFormat::kC) {
    return fmt::format(
        "/* MagBench planar calibration ({}), of x and y only.\n"
        " * corrected = magbench_compensation_matrix * (raw - magbench_hard_iron_offset), in the units of the data;\n"
        " * |corrected| = magbench_field_norm (the horizontal field) for a perfect sample. Frame: the recording's\n"
        " * axes; the matrix is dimensionless.\n"
        " * {} */\n"
        "#ifndef MAGBENCH_CALIBRATION_H\n#define MAGBENCH_CALIBRATION_H\n\n"
        "static const double magbench_hard_iron_offset[2] = {{{}, {}}};\n"
        "static const double magbench_compensation_matrix[2][2] = {{\n"
        "    {{{}}},\n    {{{}}}}};\n"
        "static const double magbench_field_norm = {};\n\n#endif\n",
        provenance, units, o(0), o(1), row(w, 0, ", "), row(w, 1, ", "), cal.field_norm);
  }
  const Matrix<2> a = w.transpose();
  return fmt::format(
      "% MagBench planar calibration ({}), of x and y only, for row vectors: C = (D - b) * A\n"
      "% {} (b and expmfs in the data's units, A dimensionless). Frame: the recording's axes.\n"
      "A = [{}; {}];\nb = [{} {}];\nexpmfs = {};\n",
      provenance, units, row(a, 0, " "), row(a, 1, " "), o(0), o(1), cal.field_norm);
}

ExportFormat detect_export_format(std::string_view text, const std::string& source) {
  const std::size_t first = text.find_first_not_of(" \t\r\n");
  if (first != std::string_view::npos && text[first] == '{') return ExportFormat::kJson;
  const std::pair<const char*, ExportFormat> markers[] = {{"magbench_compensation_matrix", ExportFormat::kC},
                                                          {"COMPASS_OFS_X", ExportFormat::kArduPilot},
                                                          {"CAL_MAG0_XOFF", ExportFormat::kPx4},
                                                          {"expmfs", ExportFormat::kMatlab},
                                                          {"Combined bias (b):", ExportFormat::kMagneto},
                                                          {"Magnetic Mapping", ExportFormat::kMotionCal}};
  for (const auto& [marker, format] : markers) {
    if (text.find(marker) != std::string_view::npos) return format;
  }
  throw InputError(
      fmt::format("{}: not a calibration: expected the JSON of `magbench calibrate` or one of its --emit "
                  "formats ({})",
                  source, fmt::join(kNames, ", ")));
}

namespace {

// The units and scale line of an export, when it has one.
void read_units_line(std::string_view text, const std::string& source, ExportFormat format, ImportedCalibration& out) {
  constexpr std::string_view kUnits = "data units: ";
  if (text.find(kUnits) == std::string_view::npos) return;
  const std::size_t at = find_once(text, kUnits, source, format) + kUnits.size();
  std::size_t end = at;
  while (end < text.size() && std::isalpha(static_cast<unsigned char>(text[end])) != 0) ++end;
  const std::string units(text.substr(at, end - at));
  if (units != "not") {
    try {
      nanotesla_per_unit(units);
    } catch (const InputError&) {
      throw InputError(
          fmt::format("{}: data units '{}': expected nT, uT, mG or G", text_location(text, at, source), units));
    }
    out.data_units = units;
  }
  if (text.find("input scale: ") != std::string_view::npos) {
    const double scale = numbers_after(text, "input scale: ", 1, source, format)[0];
    if (!(scale != 0.0)) throw InputError(fmt::format("{}: the input scale must be non-zero", source));
    out.input_scale = scale;
  }
}

ImportedCalibration import_json(std::string_view text, const std::string& source) {
  const nlohmann::json doc = parse_json_text(std::string(text), source);
  ImportedCalibration out{calibration_from_json(doc, source), "", "", std::nullopt};
  if (doc.contains("units")) {
    const nlohmann::json& units = doc.at("units");
    if (!units.is_string()) throw InputError(fmt::format("{}: \"units\": expected nT, uT, mG or G", source));
    try {
      nanotesla_per_unit(units.get<std::string>());
    } catch (const InputError&) {
      throw InputError(fmt::format("{}: \"units\": '{}': expected nT, uT, mG or G", source, units.get<std::string>()));
    }
    out.units = out.data_units = units.get<std::string>();
  }
  if (doc.contains("input") && doc.at("input").is_object() && doc.at("input").contains("scale")) {
    const nlohmann::json& scale = doc.at("input").at("scale");
    if (!scale.is_number() || !std::isfinite(scale.get<double>()) || scale.get<double>() == 0.0) {
      throw InputError(fmt::format("{}: \"input\": \"scale\": expected a finite, non-zero number", source));
    }
    out.input_scale = scale.get<double>();
  }
  return out;
}

// The orientation parameter of an aligned export: a standard rotation of `firmware`, or ArduPilot's custom rotation
// 101 with its CUST_ROT1_ROLL/PITCH/YAW (from_euler = Rz Ry Rx). Throws InputError at the number otherwise.
template <typename Get>
Matrix3 orientation_of(std::string_view text, std::string_view label, Firmware firmware, const std::string& source,
                       const Get& get1) {
  const double number = get1(label);
  if (firmware == Firmware::kArduPilot && number == 101.0) {
    return rotation_from_euler_deg(get1("\nCUST_ROT1_ROLL,"), get1("\nCUST_ROT1_PITCH,"), get1("\nCUST_ROT1_YAW,"));
  }
  for (const StandardRotation& r : standard_rotations(firmware)) {
    if (static_cast<double>(r.number) == number) return rotation_matrix(r);
  }
  throw InputError(fmt::format(
      "{}: {} {}: not a standard rotation of {}{}", text_location(text, text.find(label) + label.size(), source),
      orientation_parameter(firmware), number, firmware == Firmware::kArduPilot ? "ArduPilot" : "PX4",
      firmware == Firmware::kArduPilot ? " (0..43, or 101 with CUST_ROT1_ROLL/PITCH/YAW)" : " (0..47)"));
}

}  // namespace

ImportedCalibration import_calibration(std::string_view text, ExportFormat format, const std::string& source) {
  if (format == ExportFormat::kJson) return import_json(text, source);
  ImportedCalibration out;
  read_units_line(text, source, format, out);
  out.units = firmware_units(format);
  if (out.units.empty()) out.units = out.data_units;
  auto numbers = [&](std::string_view label, int n) { return numbers_after(text, label, n, source, format); };
  auto get1 = [&](std::string_view label) { return numbers(label, 1)[0]; };
  const bool planar =
      (format == ExportFormat::kC && text.find("magbench_hard_iron_offset[2]") != std::string_view::npos) ||
      (format == ExportFormat::kMatlab && text.find("MagBench planar calibration") != std::string_view::npos);
  if (planar) {
    Calibration<2> cal;
    const bool c = format == ExportFormat::kC;
    const std::vector<double> o = numbers(c ? "magbench_hard_iron_offset[2] =" : "\nb =", 2);
    const std::vector<double> m = numbers(c ? "magbench_compensation_matrix[2][2] =" : "\nA =", 4);
    cal.offset = Vector<2>(o[0], o[1]);
    cal.compensation_matrix << m[0], m[1], m[2], m[3];
    if (!c) cal.compensation_matrix.transposeInPlace();
    cal.field_norm = get1(c ? "magbench_field_norm =" : "\nexpmfs =");
    if (!(cal.field_norm > 0.0)) throw InputError(fmt::format("{}: the field must be positive", source));
    out.calibration = cal;
    return out;
  }
  Calibration<3> cal;
  Matrix3& w = cal.compensation_matrix;
  auto vector_of = [](const std::vector<double>& v) { return Vector3(v[0], v[1], v[2]); };
  auto matrix_of = [](const std::vector<double>& v) {
    Matrix3 m;
    m << v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8];
    return m;
  };
  auto symmetric_of = [](const std::vector<double>& v) {  // diagonal, then the upper off-diagonal (01, 02, 12)
    Matrix3 m;
    m << v[0], v[3], v[4], v[3], v[1], v[5], v[4], v[5], v[2];
    return m;
  };
  // The named values in order (so that the first missing or malformed one is reported).
  auto get = [&](std::initializer_list<std::string_view> labels) {
    std::vector<double> v;
    for (const auto label : labels) v.push_back(get1(label));
    return v;
  };
  // The optional "field F" of the comment line of ardupilot and px4 exports.
  auto field_of_comment = [&]() { return text.find("; field ") == std::string_view::npos ? 1.0 : get1("; field "); };
  switch (format) {
    case ExportFormat::kJson:
      break;
    case ExportFormat::kC:
      cal.offset = vector_of(numbers("magbench_hard_iron_offset[3] =", 3));
      w = matrix_of(numbers("magbench_compensation_matrix[3][3] =", 9));
      cal.field_norm = get1("magbench_field_norm =");
      break;
    case ExportFormat::kArduPilot:
      cal.offset = -vector_of(get({"COMPASS_OFS_X,", "COMPASS_OFS_Y,", "COMPASS_OFS_Z,"}));
      w = symmetric_of(get({"COMPASS_DIA_X,", "COMPASS_DIA_Y,", "COMPASS_DIA_Z,", "COMPASS_ODI_X,", "COMPASS_ODI_Y,",
                            "COMPASS_ODI_Z,"}));
      cal.field_norm = field_of_comment();
      // An aligned export (COMPASS_ORIENT written): ArduPilot rotates first,
      // body = M (P raw + OFS) = M P (raw + P^T OFS), so the calibration read back is the body-frame one, W = M P,
      // offset = P^T (-OFS).
      if (text.find("\nCOMPASS_ORIENT,") != std::string_view::npos) {
        const Matrix3 p = orientation_of(text, "\nCOMPASS_ORIENT,", Firmware::kArduPilot, source, get1);
        w = (w * p).eval();
        cal.offset = (p.transpose() * cal.offset).eval();
      }
      break;
    case ExportFormat::kPx4:
      cal.offset = vector_of(get({"CAL_MAG0_XOFF ", "CAL_MAG0_YOFF ", "CAL_MAG0_ZOFF "}));
      w = symmetric_of(get({"CAL_MAG0_XSCALE ", "CAL_MAG0_YSCALE ", "CAL_MAG0_ZSCALE ", "CAL_MAG0_XODIAG ",
                            "CAL_MAG0_YODIAG ", "CAL_MAG0_ZODIAG "}));
      cal.field_norm = field_of_comment();
      // An aligned export: PX4 rotates after correcting, body = P S (raw - OFF): W = P S.
      if (text.find("\nparam set CAL_MAG0_ROT ") != std::string_view::npos) {
        w = (orientation_of(text, "\nparam set CAL_MAG0_ROT ", Firmware::kPx4, source, get1) * w).eval();
      }
      break;
    case ExportFormat::kMatlab:
      w = matrix_of(numbers("\nA =", 9)).transpose();
      cal.offset = vector_of(numbers("\nb =", 3));
      cal.field_norm = get1("\nexpmfs =");
      break;
    case ExportFormat::kMagneto:
      cal.field_norm = get1("Norm of the magnetic field:");
      cal.offset = vector_of(numbers("Combined bias (b):", 3));
      w = matrix_of(numbers("soft iron (A^-1):", 9));
      break;
    case ExportFormat::kMotionCal:
      cal.offset = vector_of(numbers("Magnetic Offset", 3));
      w = matrix_of(numbers("Magnetic Mapping", 9));
      cal.field_norm = get1("Magnetic Field");
      break;
  }
  if (!(cal.field_norm > 0.0)) throw InputError(fmt::format("{}: the field must be positive", source));
  out.calibration = cal;
  return out;
}

}  // namespace magbench
