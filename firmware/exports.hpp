// A calibration in the conventions firmware and tools already use, and read back from them.
//
//   c          a C header: the matrix W, the offset and the field as constants (corrected = W (raw - offset))
//   ardupilot  parameter file: COMPASS_OFS_* = -offset (ArduPilot adds it), COMPASS_DIA_* / COMPASS_ODI_* the
//              symmetric matrix [DIA_X ODI_X ODI_Y; ODI_X DIA_Y ODI_Z; ODI_Y ODI_Z DIA_Z]
//   px4        `param set` lines: CAL_MAG0_[XYZ]OFF = offset, CAL_MAG0_[XYZ]SCALE and CAL_MAG0_[XYZ]ODIAG the
//              symmetric matrix [XSCALE XODIAG YODIAG; XODIAG YSCALE ZODIAG; YODIAG ZODIAG ZSCALE]
//   matlab     `A`, `b`, `expmfs` of magcal, for row vectors: C = (D - b) * A, so A = W^T and b = offset^T
//   magneto    Magneto's report: combined bias b and the correction matrix A^-1 (= W) for the field norm
//   motioncal  MotionCal's report: hard-iron offset V, the (inverse soft-iron) magnetic mapping W, field B
//
// Every format keeps the numbers in their shortest exact form, so a read-back is bit-identical. ArduPilot,
// PX4 and MotionCal store a symmetric matrix only: export the symmetric canonical form (the default of
// `calibrate`).
//
// Units. W is dimensionless (raw and corrected are in the same units), so only the offset and the field
// have units. The firmware formats hold them in the firmware's: ArduPilot milligauss, PX4 gauss, MotionCal
// microtesla, converted from the data's units (which must be known: --units); c, matlab and magneto hold the
// data's units. Every export's header records the data units and the recording's --scale on one line,
// "data units: uT; input scale: 0.15", so that `apply` converts back.
//
// Frame: the recording's axes. PX4 applies its calibration in the sensor frame, before the board-orientation
// rotation (CAL_MAG0_ROT, SENS_BOARD_ROT); ArduPilot applies COMPASS_OFS/DIA/ODI after rotating the reading
// by COMPASS_ORIENT (AHRS_ORIENTATION for an internal compass: AP_Compass_Backend rotates, then corrects),
// so an ArduPilot export is right for a recording in that rotated frame; MotionCal works on the raw axes it
// receives.
//
// Planar (2-D) calibrations have a form in json, c and matlab; ArduPilot, PX4, MotionCal and Magneto have
// none (their calibrations are 3-D) and refuse them.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "magbench/io/json_io.hpp"  // AnyCalibration
#include "magbench/models/calibration.hpp"
#include "magbench/models/units.hpp"  // nanotesla_per_unit, convert_units

namespace magbench {

enum class ExportFormat { kJson, kC, kArduPilot, kPx4, kMatlab, kMagneto, kMotionCal };

// The names `--emit` takes, in the order above.
const std::vector<std::string>& export_format_names();
ExportFormat parse_export_format(const std::string& name);  // throws InputError listing the names
const char* export_format_name(ExportFormat format);

// The units a format stores offsets and field in ("mG", "G", "uT"), or "" for those in the data's units.
const char* firmware_units(ExportFormat format);

// The text of a calibration in one of the formats other than kJson (whose document `calibrate` writes).
// `provenance` goes into a comment (method, samples). `data_units` are the data's ("" unknown: refused by
// the firmware formats), `input_scale` the --scale the data were read with. Throws InputError for a
// calibration that fails calibration_problem, a non-symmetric W where the format needs a symmetric one, and
// a planar calibration in a format without a 2-D form. `frame`: the axes the corrected vectors are in, stated
// in the header ("" for the recording's own axes; "the accelerometer's axes" for calibrate --accel).
std::string export_calibration(const Calibration<3>& calibration, ExportFormat format, const std::string& provenance,
                               const std::string& data_units, double input_scale = 1.0, const std::string& frame = "");
std::string export_calibration(const Calibration<2>& calibration, ExportFormat format, const std::string& provenance,
                               const std::string& data_units, double input_scale = 1.0);

// An aligned calibration (issue 15, docs/orientation.md): the body-frame output is
//     body = sensor_to_body * W * (raw - offset)
// with W the calibration's symmetric matrix (the magnitude fit, in the magnetometer's frame) and sensor_to_body the
// rotation R from that frame into the body (accelerometer) frame. (A body-frame matrix A = R W splits into both by
// polar_decomposition, firmware/orientation.hpp.)
//
// --emit ardupilot and px4 of it write the orientation parameter of the nearest standard rotation P (R = E P, E the
// residual in the body frame) and the calibration that P turns into the body frame:
//   ArduPilot rotates, then corrects (AP_Compass_Backend::accumulate_sample: rotate_field, then correct_field):
//       body = M (P raw + OFS), so  COMPASS_ORIENT = P,  OFS = -P offset,  M = P W P^T
//       (then body = P W (raw - offset))
//   PX4 corrects, then rotates (calibration::Magnetometer::Correct: body = P S (raw - OFF)):
//       CAL_MAG0_ROT = P,  OFF = offset,  S = W
//       (then body = P W (raw - offset))
// Both reproduce the aligned calibration exactly when the residual E is the identity. A residual cannot be folded
// into the matrix: both firmwares store a symmetric M or S, and with M (or S) symmetric positive definite the
// rotation factor of M P (or P S) is exactly P, so the firmware's output is the aligned one turned by E^T, its
// magnitude exact. (An exact fold would need M = E P W P^T, or S = P^T E P W, to be symmetric, which for a
// positive definite W holds only for E = I.) The header states E (angle and axis).
//
// A residual above kMountResidualWarningDeg (3 degrees, a mount no standard rotation describes):
//   ArduPilot: written exactly with its custom rotation, COMPASS_ORIENT 101 = ROTATION_CUSTOM_1 with CUST_ROT_ENABLE 1
//     and CUST_ROT1_ROLL/PITCH/YAW the whole R (from_euler = Rz Ry Rx), OFS = -R offset, M = R W R^T;
//   PX4: refused (InputError; `calibrate` checks first with unrepresentable_mount and exits 3): the PX4 sources
//     read accept standard rotations only (docs/orientation.md).
// The other formats are refused (their alignment is not written here), as is an R that is not a rotation. Without
// an alignment, use the overloads above: their output is unchanged.
struct ExportAlignment {
  Matrix3 sensor_to_body = Matrix3::Identity();  // R: corrected magnetometer frame -> body (accelerometer) frame
};
std::string export_calibration(const Calibration<3>& calibration, ExportFormat format, const std::string& provenance,
                               const std::string& data_units, double input_scale, const ExportAlignment& alignment);

// Why `format` cannot write the mount `sensor_to_body` (the message, naming the nearest rotation, the residual and
// the alignment's angles), or nullopt when it can: only PX4 with a residual above 3 degrees.
std::optional<std::string> unrepresentable_mount(ExportFormat format, const Matrix3& sensor_to_body);

// The format of an exported calibration, from its content; throws InputError naming the source.
ExportFormat detect_export_format(std::string_view text, const std::string& source);

struct ImportedCalibration {
  AnyCalibration calibration;         // as written: offset and field in `units`
  std::string units;                  // the units of the numbers as written; "" when not recorded
  std::string data_units;             // the units of the recording it was made from; "" when not recorded
  std::optional<double> input_scale;  // the --scale that recording was read with, when recorded
};

// Reads an exported calibration back (kJson: any document with offset, matrix and field, and the optional
// "units" and "input": {"scale"} of `calibrate`). Formats without a field (ardupilot, px4) give the field of
// their comment line when present, else 1. Throws InputError naming the source, and the line and column of
// a missing, malformed or repeated entry.
ImportedCalibration import_calibration(std::string_view text, ExportFormat format, const std::string& source);

}  // namespace magbench
