// A recording's data quality before any fit: how much of the sphere (or circle) it covers, how the sensor
// was moved, which calibration parameters the data cannot determine, outliers, repeats and saturation,
// with one line of advice per problem.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "magbench/models/calibration.hpp"

namespace magbench {

// Per-axis noise (or a fit's residual spread) above this share of the field is more than a sensor held still
// shows: ArduPilot's default fit limit COMPASS_CAL_FIT (16 mG) is 3.2 % of a 500 mG field, and the noisiest
// real recording in tests/data (QMC5883L, 2.0 % when still, 2.5 % over its hand tumble) stays below it.
inline constexpr double kNoisyRecordingShare = 0.03;

enum class Motion { kStill, kPlanar, kCap, kGreatCircles, kFullTumble };
const char* motion_name(Motion motion);  // "still", "planar", "cap", "great circles", "full tumble"

// A recording's raw radius (the preliminary fit's field over the mean gain of its W) farther than this share
// from the reference field: more than a sensor's gain tolerance (MEMS magnetometers' datasheets state
// sensitivity tolerances from a few percent to about 10 %) and the World Magnetic Model's own error
// (about 150 nT of 50000, 0.3 %), less than any units mistake (the units differ by factors of 10 or more): a units
// mistake, or iron
// nearby (indoors, steel distorts the field's magnitude by tens of percent).
inline constexpr double kFieldMismatchShare = 0.15;

struct InspectOptions {
  std::optional<double> field_norm;      // the reference field, when known
  std::string field_source = "--field";  // where field_norm comes from, for the finding
  std::size_t repeated_rows = 0;         // from the reader, for the report
  std::size_t saturation_min_count = 5;  // samples at an axis' extreme that count as stuck there
};

struct Finding {
  std::string problem;  // one line: what is wrong, with the figure
  std::string advice;   // one line: what to do about it
};

struct InspectReport {
  Motion motion = Motion::kFullTumble;
  Eigen::Index samples = 0;
  std::size_t repeated_rows = 0;
  // 3-D: share of MotionCal's 100 equal-area regions holding a sample direction, and the half-angle of the
  // largest cap without one. Planar: share of 36 ten-degree sectors, and the largest gap between headings.
  double coverage = 0.0;
  double largest_gap_deg = 0.0;
  double cap_half_angle_deg = 180.0;            // the smallest cap about the mean direction holding every direction
  Vector3 elevation_min_deg = Vector3::Zero();  // per sensor axis: range of the field's angle to the axis' normal plane
  Vector3 elevation_max_deg = Vector3::Zero();
  double thinness = 0.0;  // smallest over largest principal spread of the raw samples (0 for a plane)
  // The conditioning of the 9-parameter calibration problem on these directions (Fisher information at
  // the preliminary fit, Jacobi-scaled) and the parameters in its near-null directions.
  double condition_number = 0.0;
  std::vector<std::string> undetermined;
  std::string preliminary_method;  // the fit the directions, outliers and conditioning come from
  Calibration<3> preliminary;
  double noise_sigma = 0.0;     // per-axis noise estimated from the preliminary fit's residuals, raw units
  double noise_relative = 0.0;  // the same over the field in raw units (the raw ellipsoid's mean radius)
  double raw_radius = 0.0;      // that field in raw units: the preliminary fit's field over the mean gain of W
  Eigen::Index outliers = 0;    // residuals beyond 6 robust standard deviations
  std::vector<Eigen::Index> outlier_indices;  // their sample indices, ascending
  // A 3-D recording turned about one axis only (a wind vane, a level turn with some wobble): the axis in
  // sensor coordinates and the spread of the field's angle to the plane across it; zero axis otherwise.
  Vector3 rotation_axis = Vector3::Zero();
  double tilt_range_deg = 0.0;
  std::vector<std::string> saturated;  // e.g. "x at 4095 (312 samples)"
  std::vector<Finding> findings;
};

// Throws InputError for data no fit can use (fewer than 10 distinct samples, all samples equal).
InspectReport inspect_recording(const Samples<3>& raw, const InspectOptions& options);
InspectReport inspect_planar_recording(const Samples<2>& raw, const InspectOptions& options);

// The names of the 9 parameters of the Fisher information (W upper triangle, offset).
const std::vector<std::string>& calibration_parameter_names();

}  // namespace magbench
