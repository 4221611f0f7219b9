#include "firmware/exports.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <charconv>
#include <cmath>
#include <cstring>

#include "io/json_io.hpp"

namespace magbench {
namespace {

const std::vector<std::string> kNames = {"json", "c", "ardupilot", "px4", "matlab", "magneto", "motioncal"};

// The n numbers that follow `label`, separated by blanks and punctuation of the formats.
std::vector<double> numbers_after(std::string_view text, std::string_view label, int n, const std::string& source,
                                  ExportFormat format) {
  const std::size_t at = text.find(label);
  if (at == std::string_view::npos) {
    throw InputError(fmt::format("{}: no '{}' found: expected a MagBench {} export", source, label, export_format_name(format)));
  }
  std::vector<double> values;
  std::size_t pos = at + label.size();
  while (static_cast<int>(values.size()) < n) {
    while (pos < text.size() && std::strchr(" \t\r\n,;:=[]{}()", text[pos]) != nullptr) ++pos;
    double x = 0.0;
    const char* begin = text.data() + pos;
    const auto [ptr, ec] = std::from_chars(begin, text.data() + text.size(), x);
    if (pos >= text.size() || ec != std::errc() || !std::isfinite(x)) {
      throw InputError(fmt::format("{}: expected {} after '{}'", text_location(text, pos, source),
                                   n == 1 ? std::string("a finite number") : fmt::format("{} finite numbers", n), label));
    }
    values.push_back(x);
    pos += static_cast<std::size_t>(ptr - begin);
  }
  return values;
}

std::string row(const Matrix3& m, int r, const char* separator) {
  return fmt::format("{}{}{}{}{}", m(r, 0), separator, m(r, 1), separator, m(r, 2));
}

// Formats whose parameters describe a symmetric matrix: the symmetric polar factor, symmetric to the last
// bit (the factorisation leaves differences of an ulp between W_ij and W_ji).
Calibration<3> require_symmetric(Calibration<3> cal, ExportFormat format) {
  Matrix3& w = cal.compensation_matrix;
  if ((w - w.transpose()).norm() > 1e-12 * w.norm()) {
    throw InputError(fmt::format("--emit {} stores a symmetric matrix: calibrate with --canonical symmetric (the default)",
                                 export_format_name(format)));
  }
  w = (0.5 * (w + w.transpose())).eval();
  return cal;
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

std::string export_calibration(const Calibration<3>& calibration, ExportFormat format, const std::string& provenance) {
  const bool symmetric_only =
      format == ExportFormat::kArduPilot || format == ExportFormat::kPx4 || format == ExportFormat::kMotionCal;
  const Calibration<3> cal = symmetric_only ? require_symmetric(calibration, format) : calibration;
  const Matrix3& w = cal.compensation_matrix;
  const Vector3& o = cal.offset;
  switch (format) {
    case ExportFormat::kJson:
      break;
    case ExportFormat::kC:
      return fmt::format(
          "/* MagBench calibration ({}).\n"
          " * corrected = magbench_compensation_matrix * (raw - magbench_hard_iron_offset), in the units of the data;\n"
          " * |corrected| = magbench_field_norm for a perfect sample. */\n"
          "#ifndef MAGBENCH_CALIBRATION_H\n#define MAGBENCH_CALIBRATION_H\n\n"
          "static const double magbench_hard_iron_offset[3] = {{{}, {}, {}}};\n"
          "static const double magbench_compensation_matrix[3][3] = {{\n"
          "    {{{}}},\n    {{{}}},\n    {{{}}}}};\n"
          "static const double magbench_field_norm = {};\n\n#endif\n",
          provenance, o(0), o(1), o(2), row(w, 0, ", "), row(w, 1, ", "), row(w, 2, ", "), cal.field_norm);
    case ExportFormat::kArduPilot:
      return fmt::format(
          "# MagBench calibration for ArduPilot ({}); field {}\n"
          "# ArduPilot: mag += COMPASS_OFS; mag = [DIA_X ODI_X ODI_Y; ODI_X DIA_Y ODI_Z; ODI_Y ODI_Z DIA_Z] * mag\n"
          "COMPASS_OFS_X,{}\nCOMPASS_OFS_Y,{}\nCOMPASS_OFS_Z,{}\n"
          "COMPASS_DIA_X,{}\nCOMPASS_DIA_Y,{}\nCOMPASS_DIA_Z,{}\n"
          "COMPASS_ODI_X,{}\nCOMPASS_ODI_Y,{}\nCOMPASS_ODI_Z,{}\n",
          provenance, cal.field_norm, -o(0), -o(1), -o(2), w(0, 0), w(1, 1), w(2, 2), w(0, 1), w(0, 2), w(1, 2));
    case ExportFormat::kPx4:
      return fmt::format(
          "# MagBench calibration for PX4 ({}); field {}\n"
          "# PX4: mag = [XSCALE XODIAG YODIAG; XODIAG YSCALE ZODIAG; YODIAG ZODIAG ZSCALE] * (mag - OFF)\n"
          "param set CAL_MAG0_XOFF {}\nparam set CAL_MAG0_YOFF {}\nparam set CAL_MAG0_ZOFF {}\n"
          "param set CAL_MAG0_XSCALE {}\nparam set CAL_MAG0_YSCALE {}\nparam set CAL_MAG0_ZSCALE {}\n"
          "param set CAL_MAG0_XODIAG {}\nparam set CAL_MAG0_YODIAG {}\nparam set CAL_MAG0_ZODIAG {}\n",
          provenance, cal.field_norm, o(0), o(1), o(2), w(0, 0), w(1, 1), w(2, 2), w(0, 1), w(0, 2), w(1, 2));
    case ExportFormat::kMatlab: {
      const Matrix3 a = w.transpose();
      return fmt::format(
          "% MagBench calibration ({}), in magcal's convention for row vectors: C = (D - b) * A\n"
          "A = [{}; {}; {}];\nb = [{} {} {}];\nexpmfs = {};\n",
          provenance, row(a, 0, " "), row(a, 1, " "), row(a, 2, " "), o(0), o(1), o(2), cal.field_norm);
    }
    case ExportFormat::kMagneto:
      return fmt::format(
          "MagBench calibration ({}) in Magneto's form: h_calibrated = A^-1 * (h - b)\n"
          "Norm of the magnetic field: {}\n"
          "Combined bias (b):\n{}  {}  {}\n"
          "Correction for combined scale factors, misalignments and soft iron (A^-1):\n{}\n{}\n{}\n",
          provenance, cal.field_norm, o(0), o(1), o(2), row(w, 0, "  "), row(w, 1, "  "), row(w, 2, "  "));
    case ExportFormat::kMotionCal:
      return fmt::format(
          "MagBench calibration ({}) in MotionCal's form: corrected = mapping * (raw - offset)\n"
          "Magnetic Offset\n{}  {}  {}\n"
          "Magnetic Mapping\n{}\n{}\n{}\n"
          "Magnetic Field\n{}\n",
          provenance, o(0), o(1), o(2), row(w, 0, "  "), row(w, 1, "  "), row(w, 2, "  "), cal.field_norm);
  }
  throw InputError("the json form is written by calibrate itself");
}

ExportFormat detect_export_format(std::string_view text, const std::string& source) {
  const std::size_t first = text.find_first_not_of(" \t\r\n");
  if (first != std::string_view::npos && text[first] == '{') return ExportFormat::kJson;
  const std::pair<const char*, ExportFormat> markers[] = {
      {"magbench_compensation_matrix", ExportFormat::kC}, {"COMPASS_OFS_X", ExportFormat::kArduPilot},
      {"CAL_MAG0_XOFF", ExportFormat::kPx4},             {"expmfs", ExportFormat::kMatlab},
      {"Combined bias (b):", ExportFormat::kMagneto},     {"Magnetic Mapping", ExportFormat::kMotionCal}};
  for (const auto& [marker, format] : markers) {
    if (text.find(marker) != std::string_view::npos) return format;
  }
  throw InputError(fmt::format("{}: not a calibration: expected the JSON of `magbench calibrate` or one of its --emit "
                               "formats ({})",
                               source, fmt::join(kNames, ", ")));
}

Calibration<3> import_calibration(std::string_view text, ExportFormat format, const std::string& source) {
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
  auto numbers = [&](std::string_view label, int n) { return numbers_after(text, label, n, source, format); };
  auto get1 = [&](std::string_view label) { return numbers(label, 1)[0]; };
  // The named values in order (so that the first missing or malformed one is reported).
  auto get = [&](std::initializer_list<std::string_view> labels) {
    std::vector<double> v;
    for (const auto label : labels) v.push_back(get1(label));
    return v;
  };
  // The optional "field F" of the comment line of ardupilot and px4 exports.
  auto field_of_comment = [&]() { return text.find("; field ") == std::string_view::npos ? 1.0 : get1("; field "); };
  switch (format) {
    case ExportFormat::kJson: {
      const auto any = calibration_from_json(parse_json_text(std::string(text), source), source);
      if (!std::holds_alternative<Calibration<3>>(any)) throw InputError(fmt::format("{}: a planar calibration", source));
      return std::get<Calibration<3>>(any);
    }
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
      break;
    case ExportFormat::kPx4:
      cal.offset = vector_of(get({"CAL_MAG0_XOFF ", "CAL_MAG0_YOFF ", "CAL_MAG0_ZOFF "}));
      w = symmetric_of(get({"CAL_MAG0_XSCALE ", "CAL_MAG0_YSCALE ", "CAL_MAG0_ZSCALE ", "CAL_MAG0_XODIAG ",
                            "CAL_MAG0_YODIAG ", "CAL_MAG0_ZODIAG "}));
      cal.field_norm = field_of_comment();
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
  return cal;
}

}  // namespace magbench
