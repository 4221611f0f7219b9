// The acceptance checks firmware applies to a compass calibration, applied to any solver's result:
// ArduPilot's CompassCalibrator::fit_acceptable, PX4's check_calibration_result and MotionCal's four quality
// figures (gaps, variance, wobble, fit error), with their published default limits.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "magbench/models/calibration.hpp"

namespace magbench {

struct GateLimits {
  double ardupilot_fit_mgauss = 16.0;           // COMPASS_CAL_FIT
  double ardupilot_offset_max_mgauss = 1800.0;  // COMPASS_OFFS_MAX
};

enum class GateVerdict { kPass, kFail, kWarning, kUnknown };
const char* gate_verdict_name(GateVerdict verdict);  // "pass", "FAIL", "warning", "unknown"

struct GateCheck {
  std::string firmware;  // "ardupilot", "px4", "motioncal"
  std::string check;     // "fitness", "radius", ...
  double value = 0.0;    // the figure, in the units of `limit`
  std::string limit;     // e.g. "<= 16 mG"
  GateVerdict verdict = GateVerdict::kUnknown;
  std::string note;  // why unknown, or what the figure is
};

struct GateReport {
  std::vector<GateCheck> checks;
  // The firmware the checks are of, in the order their first check appears.
  std::vector<std::string> firmwares() const;
  // kFail if any check of the firmware fails, else kUnknown if any is unknown, else kPass (warnings pass).
  GateVerdict verdict(const std::string& firmware) const;
};

// Units of the data as gauss per data unit: "nT" 1e-5, "uT" 0.01, "mG" 0.001, "G" 1. Throws InputError.
double gauss_per_unit(const std::string& units);

// `gauss_per_data_unit` converts the data's units to the limits' (absent: checks with absolute limits are
// unknown). The checks use the symmetric form of W, as the firmware stores it, on every raw sample.
GateReport evaluate_gates(const Calibration<3>& calibration, const Samples<3>& raw,
                          std::optional<double> gauss_per_data_unit, const GateLimits& limits = {});

}  // namespace magbench
