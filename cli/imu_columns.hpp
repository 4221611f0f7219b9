// calibrate --accel/--gyro/--time (docs/alignment.md): reading the IMU's columns beside the magnetometer's,
// in one pass so that the rows stay together, and the alignment's JSON.
#pragma once

#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "magbench/alignment/estimator.hpp"
#include "cli/commands.hpp"

namespace magbench::cli {

struct ImuData {
  std::vector<std::string> accel_columns;  // as found in the header (or numbers)
  std::vector<std::string> gyro_columns;
  std::string time_column;
  bool accel_detected = false;  // found in the header, not given
  Samples<3> accel;
  std::optional<Samples<3>> gyro;  // rad/s
  std::optional<std::vector<double>> time_s;
};

// The magnetometer's table (its three columns only, as read_recording gives them) and, when the recording
// has accelerometer columns (--accel, or auto-detected), the IMU's. Throws InputError naming the file, line
// and column for a missing, repeated or non-numeric column, and a time column that does not increase.
SampleTable read_calibration_recording(const CalibrateArgs& args, std::optional<ImuData>& imu);

// "alignment", "inclination_deg", "alignment_samples" of calibrate's JSON.
void add_alignment_json(nlohmann::json& out, const AlignmentSummary& summary, const ImuData& imu,
                        const AlignmentOptions& options);

}  // namespace magbench::cli
