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
// `calibrate`). Units are those of the data (ArduPilot expects milligauss, PX4 gauss, MotionCal microtesla).
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "models/calibration.hpp"

namespace magbench {

enum class ExportFormat { kJson, kC, kArduPilot, kPx4, kMatlab, kMagneto, kMotionCal };

// The names `--emit` takes, in the order above.
const std::vector<std::string>& export_format_names();
ExportFormat parse_export_format(const std::string& name);  // throws InputError listing the names
const char* export_format_name(ExportFormat format);

// The text of a 3-D calibration in one of the formats other than kJson (whose document `calibrate` writes).
// `provenance` goes into a comment (method, samples). Throws InputError for a non-symmetric W where
// the format needs a symmetric one.
std::string export_calibration(const Calibration<3>& calibration, ExportFormat format, const std::string& provenance);

// Reads an exported calibration back (kJson: any document with offset, matrix and field). Formats
// without a field (ardupilot, px4) give the field of their comment line when present, else 1. Throws
// InputError naming the source and the missing or malformed entry.
// The format of an exported calibration, from its content; throws InputError naming the source.
ExportFormat detect_export_format(std::string_view text, const std::string& source);

Calibration<3> import_calibration(std::string_view text, ExportFormat format, const std::string& source);

}  // namespace magbench
