// The sensor simulator: raw readings of a scenario, deterministic for a given seed.
#pragma once

#include <vector>

#include "magbench/models/metrics.hpp"
#include "magbench/simulate/scenario.hpp"

namespace magbench {

struct Recording {
  Samples<3> raw;              // one reading per column, raw units
  std::vector<double> time_s;  // sample times, for time-series patterns (tumble); empty otherwise
  Samples<3> body_field;       // the true field in the sensor frame, per sample, before distortion
  std::vector<int> outlier_indices;
  Truth truth;
  // With an IMU (Scenario::imu): accelerometer (m/s^2) and gyroscope (rad/s) readings in the body frame, one
  // per column beside `raw`; body_field is then in the magnetometer's own axes (raw = C body_field + b).
  Samples<3> accel;
  Samples<3> gyro;
  Samples<3> up;  // the noise-free direction of the specific force (up), body frame, per sample
};

// Simulates `scenario.samples` readings with the random stream of `scenario.seed`.
Recording simulate(const Scenario& scenario);

}  // namespace magbench
