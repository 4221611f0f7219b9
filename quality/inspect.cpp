#include "magbench/quality/inspect.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

#include "magbench/models/cramer_rao.hpp"
#include "magbench/models/metrics.hpp"
#include "magbench/models/sphere_regions.hpp"
#include "magbench/models/statistics.hpp"
#include "magbench/solvers/registry.hpp"

namespace magbench {
namespace {

constexpr double kPlanarThinness = 0.05;  // smallest/largest principal spread below this: a plane
constexpr double kOutlierSds = 6.0;
constexpr double kStillSpread = 0.02;   // RMS spread of the readings over their mean magnitude
constexpr double kNearDeg = 10.0;       // a test direction within this of a sample is covered
constexpr double kConcentrated = 0.7;   // covered share over that of as many uniform samples
constexpr double kPoorCondition = 1e4;  // Jacobi-scaled: above this, parameters trade against each other
constexpr double kSingularCondition = 1e10;
constexpr double kOneAxisTiltDeg = 30.0;  // the field's angle to the rotation plane spans less: one axis
constexpr double kAxisAlignedDeg = 10.0;  // a rotation axis this close to a sensor axis is that axis
constexpr int kGapTestDirections = 2000;  // about 4.5 degrees apart
constexpr Eigen::Index kGapSampleLimit = 20000;
const char* const kAxis[3] = {"X", "Y", "Z"};

template <int Dim>
void check_usable(const Samples<Dim>& raw, std::size_t repeated_rows) {
  if (raw.cols() > 0 && (raw.colwise() - raw.col(0)).cwiseAbs().maxCoeff() == 0.0) {
    throw InputError(
        fmt::format("every one of the {} rows is the same reading: the sensor is stuck or was not moved "
                    "(a calibration needs readings in many orientations)",
                    static_cast<std::size_t>(raw.cols()) + repeated_rows));
  }
  if (raw.cols() < 10) {
    throw InputError(
        fmt::format("only {} distinct samples: a calibration needs at least 10, in many orientations", raw.cols()));
  }
}

template <int Dim>
double thinness_of(const Samples<Dim>& raw) {
  const Samples<Dim> centred = raw.colwise() - raw.rowwise().mean();
  const Eigen::SelfAdjointEigenSolver<Matrix<Dim>> eig(centred * centred.transpose() / static_cast<double>(raw.cols()));
  return std::sqrt(std::max(eig.eigenvalues()(0), 0.0) / eig.eigenvalues()(Dim - 1));
}

// Axes stuck at their extreme value in many samples: a saturated sensor.
template <int Dim>
std::vector<std::string> saturated_axes(const Samples<Dim>& raw, std::size_t min_count) {
  std::vector<std::string> out;
  for (int k = 0; k < Dim; ++k) {
    for (const double extreme : {raw.row(k).maxCoeff(), raw.row(k).minCoeff()}) {
      const auto n = static_cast<std::size_t>((raw.row(k).array() == extreme).count());
      if (n >= std::max<std::size_t>(min_count, static_cast<std::size_t>(0.002 * static_cast<double>(raw.cols())))) {
        out.push_back(fmt::format("{} at {} ({} samples)", kAxis[k], extreme, n));
      }
    }
  }
  return out;
}

// The first fit that converges: robust refinement, the ellipsoid, then hard iron only.
template <int Dim>
std::pair<std::string, SolverSummary<Dim>> preliminary_fit(const Samples<Dim>& raw, std::optional<double> field) {
  const std::pair<const char*, std::vector<std::string>> tries[] = {
      {"ceres", {"init=ellipsoid", "loss=huber", "uncertainty=off"}}, {"ellipsoid", {}}, {"sphere", {}}};
  SolverSummary<Dim> last;
  for (const auto& [method, opts] : tries) {
    SolverOptions options;
    options.field_norm = field;
    options.method_options = opts;
    options.canonical_form.reset();  // the preliminary fit as its solver computed it
    last = find_solver(method).solve(raw, options);
    if (last.converged()) return {method == std::string("ceres") ? "ceres (huber loss, from ellipsoid)" : method, last};
  }
  throw InputError(
      fmt::format("no preliminary fit converged ({}): the samples do not describe an ellipsoid", last.message));
}

// Residuals in per-axis noise units: (|W (y - o)| - F) / |W^T u|, whose sd is the per-axis noise.
template <int Dim>
Eigen::ArrayXd axis_residuals(const Calibration<Dim>& cal, const Samples<Dim>& raw) {
  Eigen::ArrayXd e(raw.cols());
  for (Eigen::Index i = 0; i < raw.cols(); ++i) {
    const Vector<Dim> c = cal.compensation_matrix * (raw.col(i) - cal.offset);
    const double norm = c.norm();
    e(i) = (norm - cal.field_norm) / (cal.compensation_matrix.transpose() * (c / norm)).norm();
  }
  return e;
}

// The raw radius against the reference field: a units mistake, or iron nearby.
void field_mismatch(const InspectOptions& options, InspectReport& r) {
  if (!options.field_norm || r.raw_radius <= 0.0) return;
  const double ratio = r.raw_radius / *options.field_norm;
  if (std::abs(ratio - 1.0) <= kFieldMismatchShare) return;
  r.findings.push_back(
      {fmt::format(
           "the recording's radius {:.4g} is {:.3g} times the reference field {:.4g} ({}), beyond the {:.0f} % a "
           "sensor's gain explains: a units mistake, or iron nearby",
           r.raw_radius, ratio, *options.field_norm, options.field_source, 100.0 * kFieldMismatchShare),
       "check --units and --scale against the sensor's datasheet (nT, uT, mG, G differ by factors of 10 or more); if "
       "they are right, record away from steel, cars, desks and electronics"});
}

template <int Dim>
void noise_and_outliers(const Calibration<Dim>& cal, const Samples<Dim>& raw, InspectReport& r) {
  const Eigen::ArrayXd e = axis_residuals(cal, raw);
  const std::vector<double> values(e.data(), e.data() + e.size());
  const double centre = median_high(values);
  const double robust_sd = robust_sigma(values, centre);
  r.noise_sigma = robust_sd;
  // Noise-free data have no spread to judge by: only departures beyond rounding count.
  const double floor = 1e-9 * cal.field_norm / cal.compensation_matrix.norm();
  const double limit = std::max(kOutlierSds * robust_sd, floor);
  for (Eigen::Index i = 0; i < e.size(); ++i) {
    if (std::abs(e(i) - centre) > limit) r.outlier_indices.push_back(i);
  }
  r.outliers = static_cast<Eigen::Index>(r.outlier_indices.size());
  // The field in raw units: the fitted field over the mean gain of W.
  const double raw_field = cal.field_norm / std::pow(std::abs(cal.compensation_matrix.determinant()), 1.0 / Dim);
  r.raw_radius = raw_field;
  r.noise_relative = robust_sd / raw_field;
  if (r.noise_relative > kNoisyRecordingShare) {
    r.findings.push_back(
        {fmt::format(
             "the noise is about {:.2g} % of the field per axis ({:.3g} raw units), more than a sensor held still "
             "shows (below {:.0f} %): vibration, currents or motion during the recording",
             100.0 * r.noise_relative, robust_sd, 100.0 * kNoisyRecordingShare),
         "record on the ground with motors and radios off, turning the sensor by hand (an in-flight log is no "
         "calibration recording); any fit of these samples is only as good as that noise"});
  }
  if (r.outliers > 0) {
    r.findings.push_back(
        {fmt::format("{} samples ({:.2g} %) lie more than {} robust sd ({:.3g} raw units) off the fitted ellipsoid",
                     r.outliers, 100.0 * static_cast<double>(r.outliers) / static_cast<double>(raw.cols()), kOutlierSds,
                     robust_sd),
         "check for moving iron, motors or currents near the sensor while recording; calibrate with --method robust, "
         "which finds them and fits the other samples alone (or with a robust loss: --method ceres --opt "
         "loss=huber)"});
  }
}

template <int Dim>
void common_findings(const Samples<Dim>& raw, const InspectOptions& options, InspectReport& r) {
  r.samples = raw.cols();
  r.repeated_rows = options.repeated_rows;
  r.thinness = thinness_of(raw);
  r.saturated = saturated_axes(raw, options.saturation_min_count);
  const double repeated_share = static_cast<double>(options.repeated_rows) /
                                static_cast<double>(options.repeated_rows + static_cast<std::size_t>(raw.cols()));
  if (repeated_share >= 0.01) {  // a few coincidences happen in quantised data
    const double share = 100.0 * static_cast<double>(options.repeated_rows) /
                         static_cast<double>(options.repeated_rows + static_cast<std::size_t>(raw.cols()));
    r.findings.push_back(
        {fmt::format("{} rows ({:.3g} %) repeat the row before them (a sample-and-hold sensor read faster "
                     "than it measures, or a stalled bus): collapsed",
                     options.repeated_rows, share),
         "read the sensor at its output rate (or on data-ready); keep the repeats with --keep-repeats"});
  }
  for (const auto& s : r.saturated) {
    r.findings.push_back(
        {fmt::format("axis {}: the sensor saturates (the same extreme reading again and again)", s),
         "choose a larger measurement range, or move the sensor away from magnets and iron; drop those samples"});
  }
  if (raw.cols() < 100) {
    r.findings.push_back(
        {fmt::format("only {} samples", raw.cols()), "record a few hundred or more, spread over all orientations"});
  }
}

// Coverage of the sphere by the sample directions: MotionCal's 100 equal-area regions, the largest cap
// holding no direction, the cap about the mean holding them all, the elevation range per axis; and how
// concentrated the directions are, with the centre of the largest empty cap.
struct Coverage {
  double concentration = 1.0;
  double near_share = 1.0;
  Vector3 emptiest = Vector3::UnitZ();
};

Coverage measure_coverage(const Samples<3>& directions, InspectReport& r) {
  std::array<bool, 100> hit{};
  for (Eigen::Index i = 0; i < directions.cols(); ++i)
    hit[static_cast<std::size_t>(sphere_region(directions.col(i)))] = true;
  r.coverage = static_cast<double>(std::count(hit.begin(), hit.end(), true)) / 100.0;
  const Eigen::Index stride = std::max<Eigen::Index>(1, directions.cols() / kGapSampleLimit);
  Coverage c;
  const Samples<3> test = fibonacci_sphere(kGapTestDirections);
  double worst_dot = 1.0;
  Eigen::Index near = 0;
  const double near_dot = std::cos(deg_to_rad(kNearDeg));
  for (Eigen::Index t = 0; t < test.cols(); ++t) {
    double best = -1.0;
    for (Eigen::Index i = 0; i < directions.cols(); i += stride)
      best = std::max(best, test.col(t).dot(directions.col(i)));
    near += best >= near_dot ? 1 : 0;
    if (best < worst_dot) {
      worst_dot = best;
      c.emptiest = test.col(t);
    }
  }
  // Uniform directions as many as these cover 1 - exp(-n a / 4 pi) of the sphere with caps of area a;
  // rotations about a few axes leave their samples on bands and cover much less.
  const double used = static_cast<double>((directions.cols() + stride - 1) / stride);
  const double uniform_share = 1.0 - std::exp(-used * (1.0 - near_dot) / 2.0);
  c.near_share = static_cast<double>(near) / static_cast<double>(test.cols());
  c.concentration = c.near_share / uniform_share;
  r.largest_gap_deg = rad_to_deg(std::acos(std::clamp(worst_dot, -1.0, 1.0)));
  const Vector3 sum = directions.rowwise().sum();
  if (sum.norm() > 1e-9 * static_cast<double>(directions.cols())) {
    const double lowest = (sum.normalized().transpose() * directions).minCoeff();
    r.cap_half_angle_deg = rad_to_deg(std::acos(std::clamp(lowest, -1.0, 1.0)));
  }
  for (int k = 0; k < 3; ++k) {
    r.elevation_min_deg(k) = rad_to_deg(std::asin(std::clamp(directions.row(k).minCoeff(), -1.0, 1.0)));
    r.elevation_max_deg(k) = rad_to_deg(std::asin(std::clamp(directions.row(k).maxCoeff(), -1.0, 1.0)));
  }

  return c;
}

// Turned about one axis only: the directions keep their angle to one plane within kOneAxisTiltDeg (the
// axis: least spread of the directions) and stay clear of the plane's axis (a ring, where a cap would reach
// it). Percentiles 1 and 99 so that a few outliers do not hide it. Fills rotation_axis and tilt_range_deg.
bool turned_about_one_axis(const Samples<3>& directions, InspectReport& r) {
  const Samples<3> centred = directions.colwise() - directions.rowwise().mean();
  const Eigen::SelfAdjointEigenSolver<Matrix3> eig(centred * centred.transpose());
  Vector3 axis = eig.eigenvectors().col(0);
  Eigen::Index largest = 0;
  axis.cwiseAbs().maxCoeff(&largest);
  if (axis(largest) < 0.0) axis = -axis;
  std::vector<double> elevation(static_cast<std::size_t>(directions.cols()));
  for (Eigen::Index i = 0; i < directions.cols(); ++i) {
    elevation[static_cast<std::size_t>(i)] = rad_to_deg(std::asin(std::clamp(axis.dot(directions.col(i)), -1.0, 1.0)));
  }
  std::sort(elevation.begin(), elevation.end());
  const auto at = [&](double share) {
    return elevation[static_cast<std::size_t>(share * static_cast<double>(elevation.size() - 1))];
  };
  const double low = at(0.01), high = at(0.99), range = high - low;
  if (range >= kOneAxisTiltDeg || std::max(std::abs(low), std::abs(high)) >= 90.0 - range / 2.0) return false;
  r.rotation_axis = axis;
  r.tilt_range_deg = range;
  const bool aligned = axis(largest) >= std::cos(deg_to_rad(kAxisAlignedDeg));
  const int a = static_cast<int>(largest == 0 ? 1 : 0), b = static_cast<int>(largest == 2 ? 1 : 2);
  const std::string planar = !aligned ? std::string()
                             : largest == 2
                                 ? std::string("--planar (the X and Y columns)")
                                 : fmt::format("--planar --columns naming the {} and {} columns", kAxis[a], kAxis[b]);
  r.findings.push_back(
      {fmt::format(
           "the sensor turned about one axis only, ({:.2f}, {:.2f}, {:.2f}) in sensor axes: the field's angle to "
           "the plane across it spans {:.0f} degrees; a 3-D fit cannot pin the gain and offset along that axis "
           "(a firmware's gate may still pass it)",
           axis(0), axis(1), axis(2), range),
       aligned
           ? fmt::format("for a level compass calibrate in 2-D: {}; for a 3-D calibration tumble the sensor through "
                         "every orientation",
                         planar)
           : std::string("the axis is not a sensor axis, so --planar (two sensor axes) does not fit either: mount the "
                         "sensor with an axis along the turn, or tumble it for a 3-D calibration")});
  return true;
}

void classify_motion(const Coverage& c, bool one_axis, InspectReport& r) {
  // How the sensor moved.
  if (one_axis) {
    r.motion = Motion::kPlanar;
  } else if (r.cap_half_angle_deg < 110.0) {
    r.motion = Motion::kCap;
  } else if (c.concentration < kConcentrated) {
    r.motion = Motion::kGreatCircles;
  } else {
    r.motion = Motion::kFullTumble;
  }
  if (r.motion == Motion::kGreatCircles) {
    r.findings.push_back(
        {fmt::format("the directions lie on a few bands (rotations about a few axes): {:.0f} % of the sphere "
                     "is within {} degrees of a sample, {:.0f} % of what as many tumbled samples would reach",
                     100.0 * c.near_share, kNearDeg, 100.0 * c.concentration),
         "also tumble the sensor between those rotations, so that the field visits the whole sphere"});
  }
  if (r.motion == Motion::kCap || (!one_axis && r.largest_gap_deg > 45.0)) {
    r.findings.push_back(
        {fmt::format("the directions cover {:.0f} % of the sphere's 100 regions; the largest cap with no sample has a "
                     "half-angle of {:.0f} degrees, around ({:.2f}, {:.2f}, {:.2f}) in sensor axes",
                     100.0 * r.coverage, r.largest_gap_deg, c.emptiest(0), c.emptiest(1), c.emptiest(2)),
         fmt::format("turn the sensor so that the field points into that empty part (a {} so far)",
                     motion_name(r.motion))});
  }
  for (int k = 0; k < 3; ++k) {
    const double span = r.elevation_max_deg(k) - r.elevation_min_deg(k);
    if (span >= 90.0) continue;
    const int a = (k + 1) % 3, b = (k + 2) % 3;
    r.findings.push_back(
        {fmt::format("the field's angle to the sensor's {}{} plane only spans {:.0f} to {:.0f} degrees",
                     kAxis[std::min(a, b)], kAxis[std::max(a, b)], r.elevation_min_deg(k), r.elevation_max_deg(k)),
         fmt::format("rotate about the {} or {} axis too, so that the {} axis points up and down",
                     kAxis[std::min(a, b)], kAxis[std::max(a, b)], kAxis[k])});
  }
}

// Conditioning: the Fisher information at the preliminary fit, with unit diagonal (scale-free).
void measure_conditioning(const Samples<3>& raw, InspectReport& r) {
  const Eigen::Matrix<double, 9, 9> fisher = fisher_information(r.preliminary, raw, 1.0);
  const Eigen::Matrix<double, 9, 1> scale = fisher.diagonal().cwiseSqrt().cwiseInverse();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 9, 9>> eig(scale.asDiagonal() * fisher *
                                                                       scale.asDiagonal());
  const double smallest = std::max(eig.eigenvalues()(0), 0.0);
  r.condition_number = smallest > 0.0 ? eig.eigenvalues()(8) / smallest : std::numeric_limits<double>::infinity();
  if (r.condition_number > kPoorCondition) {
    std::vector<std::string> weak;
    for (int p = 0; p < 9; ++p) {
      if (std::abs(eig.eigenvectors()(p, 0)) > 0.3)
        weak.push_back(calibration_parameter_names()[static_cast<std::size_t>(p)]);
    }
    if (r.condition_number > kSingularCondition) r.undetermined = weak;
    r.findings.push_back(
        {fmt::format("the calibration is {} on these samples (condition number {:.3g}): {} cannot be told apart",
                     r.condition_number > kSingularCondition ? "undetermined" : "poorly determined", r.condition_number,
                     fmt::join(weak, ", ")),
         "cover more orientations; or fit fewer parameters: --fit diag, or --method sphere for the offset only"});
  }
}

}  // namespace

const char* motion_name(Motion motion) {
  switch (motion) {
    case Motion::kStill:
      return "still";
    case Motion::kPlanar:
      return "planar";
    case Motion::kCap:
      return "cap";
    case Motion::kGreatCircles:
      return "great circles";
    case Motion::kFullTumble:
      return "full tumble";
  }
  return "unknown";
}

const std::vector<std::string>& calibration_parameter_names() {
  static const std::vector<std::string> names = {"gain X", "cross-axis XY", "cross-axis XZ", "gain Y",  "cross-axis YZ",
                                                 "gain Z", "offset X",      "offset Y",      "offset Z"};
  return names;
}

InspectReport inspect_recording(const Samples<3>& raw, const InspectOptions& options) {
  check_usable(raw, options.repeated_rows);
  InspectReport r;
  common_findings(raw, options, r);
  // Held still: the readings move less than the noise-free field would under any rotation worth the name.
  const Vector3 mean = raw.rowwise().mean();
  const double spread = std::sqrt((raw.colwise() - mean).squaredNorm() / static_cast<double>(raw.cols()));
  if (spread < kStillSpread * mean.norm()) {
    r.motion = Motion::kStill;
    r.findings.push_back(
        {fmt::format("the readings hardly change (RMS spread {:.3g}, {:.2g} % of their mean {:.3g}): the "
                     "sensor was held still",
                     spread, 100.0 * spread / mean.norm(), mean.norm()),
         "rotate the sensor through every orientation (a slow tumble, or figure eights)"});
    return r;
  }
  if (r.thinness < kPlanarThinness) {
    r.motion = Motion::kPlanar;
    r.condition_number = std::numeric_limits<double>::infinity();
    r.undetermined = {"the offset and gain along the plane's normal"};
    r.findings.push_back(
        {fmt::format("the samples lie in a plane (spread across it {:.2g} of the spread along it): the "
                     "sensor turned about one axis only",
                     r.thinness),
         "for a level compass calibrate with --planar; for a 3-D calibration also rotate about a "
         "horizontal axis (tilt the sensor through every direction)"});
    return r;
  }
  const auto [method, fit] = preliminary_fit(raw, options.field_norm);
  r.preliminary_method = method;
  r.preliminary = fit.calibration;
  const Samples<3> corrected = r.preliminary.apply(raw);
  const Samples<3> directions = corrected.colwise().normalized();

  const Coverage coverage = measure_coverage(directions, r);
  classify_motion(coverage, turned_about_one_axis(directions, r), r);
  measure_conditioning(raw, r);
  noise_and_outliers(r.preliminary, raw, r);
  field_mismatch(options, r);
  return r;
}

InspectReport inspect_planar_recording(const Samples<2>& raw, const InspectOptions& options) {
  check_usable(raw, options.repeated_rows);
  InspectReport r;
  common_findings(raw, options, r);
  r.motion = Motion::kPlanar;
  if (r.thinness < kPlanarThinness) {
    throw InputError(
        fmt::format("the 2-D samples lie along a line (spread across it {:.2g} of the spread along it): the "
                    "sensor was not turned",
                    r.thinness));
  }
  const auto [method, fit] = preliminary_fit(raw, options.field_norm);
  r.preliminary_method = method;
  r.preliminary.compensation_matrix.topLeftCorner<2, 2>() = fit.calibration.compensation_matrix;
  r.preliminary.offset.head<2>() = fit.calibration.offset;
  r.preliminary.field_norm = fit.calibration.field_norm;
  const Samples<2> corrected = fit.calibration.apply(raw);
  std::vector<double> heading(static_cast<std::size_t>(raw.cols()));
  std::array<bool, 36> hit{};
  for (Eigen::Index i = 0; i < raw.cols(); ++i) {
    const double h = std::fmod(rad_to_deg(std::atan2(corrected(1, i), corrected(0, i))) + 360.0, 360.0);
    heading[static_cast<std::size_t>(i)] = h;
    hit[static_cast<std::size_t>(std::clamp(static_cast<int>(h / 10.0), 0, 35))] = true;
  }
  r.coverage = static_cast<double>(std::count(hit.begin(), hit.end(), true)) / 36.0;
  std::sort(heading.begin(), heading.end());
  double gap = heading.front() + 360.0 - heading.back();
  double gap_start = heading.back();
  for (std::size_t i = 1; i < heading.size(); ++i) {
    if (heading[i] - heading[i - 1] > gap) {
      gap = heading[i] - heading[i - 1];
      gap_start = heading[i - 1];
    }
  }
  r.largest_gap_deg = gap;
  if (gap > 30.0) {
    r.findings.push_back({fmt::format("no heading between {:.0f} and {:.0f} degrees (a gap of {:.0f}); {:.0f} % of the "
                                      "36 ten-degree sectors hold a sample",
                                      gap_start, std::fmod(gap_start + gap, 360.0), gap, 100.0 * r.coverage),
                          "turn the sensor through the full circle, slowly and evenly"});
  }
  noise_and_outliers(fit.calibration, raw, r);
  field_mismatch(options, r);
  return r;
}

}  // namespace magbench
