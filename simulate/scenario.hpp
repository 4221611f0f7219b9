// A simulation scenario: the true field, the sensor's error terms, noise and the sampling pattern.
// Scenarios are JSON files (simulate/scenarios/README.md documents every field); every field has a
// default and an unknown field is an error.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>

#include "magbench/models/error_model.hpp"

namespace magbench {

enum class SamplingPattern {
  kUniform,  // all orientations equally likely
  kCap,      // field directions within a spherical cap (partial coverage, the paper's Fig. 4)
  kPlanar,   // rotation about the vertical with optional tilt wobble (the paper's Tables 1-2)
  kTumble,   // a smooth hand-made tumble: a time series, consecutive samples close together
  kYawTilt,  // a vehicle that mostly yaws: constant yaw rate with slow roll and pitch swings (a time series)
};

// An inertial measurement unit beside the magnetometer (docs/alignment.md): the head is turned about its
// centre, so the accelerometer measures gravity only (the specific force, pointing up: -g in north-east-down
// when level) and the gyroscope the body angular rate. The magnetometer's axes are rotated from the body
// (accelerometer) axes by `misalignment_deg`.
struct ImuModel {
  bool enabled = false;                        // the scenario has an "imu" section
  double gravity = 9.80665;                    // m/s^2
  double accel_noise = 0.0;                    // m/s^2 per axis
  Vector3 accel_scale = Vector3::Ones();       // per-axis gain of the accelerometer
  Vector3 accel_bias = Vector3::Zero();        // m/s^2
  Vector3 gyro_bias = Vector3::Zero();         // rad/s
  double gyro_noise = 0.0;                     // rad/s per axis
  Vector3 misalignment_deg = Vector3::Zero();  // roll, pitch, yaw of the magnetometer axes in the body frame
  // M = Rz(yaw) Ry(pitch) Rx(roll): a vector's body coordinates from its magnetometer coordinates, v_b = M v_m.
  Matrix3 misalignment() const;
};

// A ferromagnetic object that moves with the sensor (part of the platform, or the bench the sensor
// turns on). Its remanent part adds hard iron and its induced part soft iron, both scaled by the dipole
// falloff (radius / (radius + distance))^3 from their values at contact.
struct Disturbance {
  std::string object = "none";                    // "none", "A" (round iron block), "B" (iron plate), "custom"
  double distance_cm = 0.0;                       // from the object's surface to the sensor
  double radius_cm = 0.0;                         // from the object's centre to its surface
  Vector3 remanent_at_contact = Vector3::Zero();  // hard iron at distance 0, in units of |B|
  double induced_at_contact = 0.0;                // soft-iron strength k at distance 0: C = k (3 r r^T - I)
  Vector3 direction = Vector3::UnitZ();           // from the object to the sensor, sensor frame

  double falloff() const;
  Vector3 hard_iron(double field_norm) const;
  Matrix3 soft_iron() const;
};

// Seeds are whole numbers up to 2^53 - 1, so that every JSON reader, double-based or not, keeps them exact.
inline constexpr std::uint64_t kLargestSeed = (std::uint64_t{1} << 53) - 1;

struct Scenario {
  std::string description;
  std::string units = "uT";
  // True field in the world frame (north, east, down), field units.
  Vector3 field_vector = Vector3::Zero();
  SensorErrorModel sensor;
  // Noise in the sensor frame, after distortion.
  double noise_sigma = 0.0;        // per axis, raw units
  double quantisation_step = 0.0;  // LSB in raw units, 0 for none
  double saturation = 0.0;         // |raw_j| is clipped to this, 0 for none
  double outlier_fraction = 0.0;   // share of samples given a gross error
  double outlier_min = 0.0;        // gross error magnitude range, raw units (defaults: 10 sigma to |B|/2)
  double outlier_max = 0.0;
  // Sampling.
  SamplingPattern pattern = SamplingPattern::kUniform;
  int samples = 1000;
  double cap_half_angle_deg = 60.0;
  Vector3 cap_axis = Vector3::UnitZ();  // sensor frame
  double tilt_wobble_deg = 0.0;         // planar: roll and pitch uniform in +-this; yaw_tilt: their amplitude
  double sample_rate_hz = 50.0;         // tumble, yaw_tilt
  double angular_rate_dps = 90.0;       // tumble: RMS angular rate; yaw_tilt: the yaw rate
  Disturbance disturbance;
  // A slowly drifting offset (temperature, a part becoming magnetised): the offset moves linearly by
  // drift_offset (raw units) in drift_direction over the recording, from -1/2 to +1/2 of it, so that the
  // truth's offset is its mean.
  double drift_offset = 0.0;
  Vector3 drift_direction = Vector3::UnitX();
  ImuModel imu;
  std::uint64_t seed = 1;

  // The sensor model with the disturbance folded in: what the raw samples obey.
  SensorErrorModel effective_sensor() const;
  double field_norm() const { return field_vector.norm(); }
};

// Parses and validates a scenario; `source` names it in error messages. Throws InputError.
Scenario scenario_from_json(const nlohmann::json& document, const std::string& source);
// The same for a scenario file as read (no --set applied): errors name the file:line:column of the value.
struct JsonDocument;
Scenario scenario_from_json(const JsonDocument& file);
// The fully resolved scenario, every field present (what the truth file records).
nlohmann::json scenario_to_json(const Scenario& scenario);

// Applies "path=value" overrides (path in dots: "sampling.pattern=cap", "noise.sigma=0.1") to a
// scenario document before it is parsed. The value is read as JSON, or as a string when it is not JSON.
void apply_override(nlohmann::json& document, const std::string& assignment);

const char* pattern_name(SamplingPattern pattern);

}  // namespace magbench
