#include "magbench/firmware/gates.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>

#include "magbench/models/sphere_regions.hpp"

namespace magbench {
namespace {

GateCheck make(const char* firmware, const char* check, double value, std::string limit, bool pass,
               std::string note = "") {
  return {firmware, check, value, std::move(limit), pass ? GateVerdict::kPass : GateVerdict::kFail, std::move(note)};
}

GateCheck unknown(const char* firmware, const char* check, std::string limit) {
  return {firmware, check, 0.0, std::move(limit), GateVerdict::kUnknown, "the limit is absolute: give --units"};
}

}  // namespace

const char* gate_verdict_name(GateVerdict verdict) {
  switch (verdict) {
    case GateVerdict::kPass:
      return "pass";
    case GateVerdict::kFail:
      return "FAIL";
    case GateVerdict::kWarning:
      return "warning";
    case GateVerdict::kUnknown:
      return "unknown";
  }
  return "unknown";
}

std::vector<std::string> GateReport::firmwares() const {
  std::vector<std::string> names;
  for (const auto& c : checks) {
    if (std::find(names.begin(), names.end(), c.firmware) == names.end()) names.push_back(c.firmware);
  }
  return names;
}

GateVerdict GateReport::verdict(const std::string& firmware) const {
  GateVerdict v = GateVerdict::kPass;
  for (const auto& c : checks) {
    if (c.firmware != firmware) continue;
    if (c.verdict == GateVerdict::kFail) return GateVerdict::kFail;
    if (c.verdict == GateVerdict::kUnknown) v = GateVerdict::kUnknown;
  }
  return v;
}

double gauss_per_unit(const std::string& units) {
  if (units == "nT") return 1e-5;
  if (units == "uT") return 1e-2;
  if (units == "mG") return 1e-3;
  if (units == "G") return 1.0;
  throw InputError(fmt::format("--units '{}': expected nT, uT, mG or G", units));
}

GateReport evaluate_gates(const Calibration<3>& calibration, const Samples<3>& raw,
                          std::optional<double> gauss_per_data_unit, const GateLimits& limits) {
  const Calibration<3> cal = to_canonical(calibration, CanonicalForm::kSymmetric);
  const Matrix3& w = cal.compensation_matrix;
  const double field = cal.field_norm;
  const Samples<3> corrected = cal.apply(raw);
  const Eigen::ArrayXd magnitude = corrected.colwise().norm().transpose().array();
  const auto n = static_cast<double>(raw.cols());
  GateReport report;
  auto& out = report.checks;

  // ArduPilot, in milligauss: the residual RMS is sqrt of its "fitness" (mean squared residual).
  const double fitness = cal.residual_rms(raw);
  const double offset_max = cal.offset.cwiseAbs().maxCoeff();
  if (gauss_per_data_unit) {
    const double mg = 1000.0 * *gauss_per_data_unit;
    out.push_back(make("ardupilot", "fitness", fitness * mg,
                       fmt::format("<= {} mG (COMPASS_CAL_FIT)", limits.ardupilot_fit_mgauss),
                       fitness * mg <= limits.ardupilot_fit_mgauss, "RMS of field - |corrected|"));
    out.push_back(make("ardupilot", "radius", field * mg, "150 .. 950 mG", field * mg > 150.0 && field * mg < 950.0));
    out.push_back(make("ardupilot", "offset", offset_max * mg,
                       fmt::format("< {} mG per axis (COMPASS_OFFS_MAX)", limits.ardupilot_offset_max_mgauss),
                       offset_max * mg < limits.ardupilot_offset_max_mgauss, "largest |COMPASS_OFS_*|"));
  } else {
    out.push_back(
        unknown("ardupilot", "fitness", fmt::format("<= {} mG (COMPASS_CAL_FIT)", limits.ardupilot_fit_mgauss)));
    out.push_back(unknown("ardupilot", "radius", "150 .. 950 mG"));
    out.push_back(unknown("ardupilot", "offset", fmt::format("< {} mG per axis", limits.ardupilot_offset_max_mgauss)));
  }
  const Vector3 diagonal = w.diagonal();
  const bool diagonal_ok = (diagonal.array() > 0.2).all() && (diagonal.array() < 5.0).all();
  Eigen::Index furthest = 0;
  (diagonal.array() - 1.0).abs().maxCoeff(&furthest);
  const double worst_diagonal = diagonal(furthest);
  out.push_back(
      make("ardupilot", "diagonal", worst_diagonal, "0.2 .. 5", diagonal_ok, "COMPASS_DIA_* furthest from 1"));
  const double off_diagonal = std::max({std::abs(w(0, 1)), std::abs(w(0, 2)), std::abs(w(1, 2))});
  out.push_back(make("ardupilot", "off-diagonal", off_diagonal, "< 1", off_diagonal < 1.0, "largest |COMPASS_ODI_*|"));

  // PX4, in gauss.
  const bool finite = w.allFinite() && cal.offset.allFinite() && std::isfinite(field);
  out.push_back(make("px4", "finite", finite ? 1.0 : 0.0, "every value finite", finite));
  if (gauss_per_data_unit) {
    const double g = field * *gauss_per_data_unit;
    out.push_back(make("px4", "radius", g, "0.2 .. 0.7 G", g >= 0.2 && g < 0.7));
    const double o = offset_max * *gauss_per_data_unit;
    GateCheck c = make("px4", "offset", o, "<= 1.3 G per axis (warning only)", true, "largest |CAL_MAG0_*OFF|");
    if (o > 1.3) c.verdict = GateVerdict::kWarning;
    out.push_back(c);
  } else {
    out.push_back(unknown("px4", "radius", "0.2 .. 0.7 G"));
    out.push_back(unknown("px4", "offset", "<= 1.3 G per axis (warning only)"));
  }
  out.push_back(
      make("px4", "scale", diagonal.minCoeff(), "> 0", diagonal.minCoeff() > 0.0, "smallest CAL_MAG0_*SCALE"));

  // MotionCal, on the corrected samples: its four figures in percent (gaps in regions).
  std::array<int, 100> count{};
  std::array<Vector3, 100> sum;
  sum.fill(Vector3::Zero());
  for (Eigen::Index i = 0; i < corrected.cols(); ++i) {
    if (magnitude(i) == 0.0) continue;
    const int r = sphere_region(corrected.col(i));
    ++count[static_cast<std::size_t>(r)];
    sum[static_cast<std::size_t>(r)] += corrected.col(i);
  }
  double gaps = 0.0;
  for (const int c : count) gaps += c == 0 ? 1.0 : c == 1 ? 0.2 : c == 2 ? 0.01 : 0.0;
  out.push_back(
      make("motioncal", "gaps", gaps, "< 15", gaps < 15.0, "empty regions of 100 (1 each; 0.2 for one sample)"));
  const double mean = magnitude.mean();
  const double variance = std::sqrt((magnitude - mean).square().sum() / n) / mean * 100.0;
  out.push_back(make("motioncal", "variance", variance, "< 4.5 %", variance < 4.5, "sd / mean of |corrected|"));
  Vector3 wobble_sum = Vector3::Zero();
  int occupied = 0;
  for (int r = 0; r < 100; ++r) {
    if (count[static_cast<std::size_t>(r)] == 0) continue;
    wobble_sum +=
        sum[static_cast<std::size_t>(r)] / count[static_cast<std::size_t>(r)] - mean * sphere_region_centre(r);
    ++occupied;
  }
  const double wobble = occupied == 0 ? 100.0 : (wobble_sum / occupied).norm() / mean * 100.0;
  out.push_back(make("motioncal", "wobble", wobble, "< 4 %", wobble < 4.0, "mean offset of region centroids"));
  const double fit_error =
      std::sqrt((magnitude.square() - field * field).square().sum() / n) * 100.0 / (2.0 * field * field);
  out.push_back(make("motioncal", "fit error", fit_error, "< 5 %", fit_error < 5.0, "RMS of |c|^2 - B^2 over 2 B^2"));
  return report;
}

}  // namespace magbench
