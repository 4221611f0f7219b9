#include "magbench/simulate/scenario.hpp"

#include "magbench/io/json_document.hpp"
#include "magbench/models/calibration.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <sstream>
#include <vector>

namespace magbench {
namespace {

using nlohmann::json;

// Every value in raw or field units (and every dimensionless factor) stays within this: the readings the
// solvers accept reach 1e30 (solvers/solver.cpp), and the simulator's products and squares of such values
// stay finite, where a field of 1e155 squared overflowed to rows of nan.
constexpr double kLargestMagnitude = 1e30;

// Reads the fields of one JSON object, remembering which were asked for, so unknown ones can be named.
class FieldReader {
 public:
  FieldReader(const json& object, std::string path, const std::string& source, const JsonDocument* locations)
      : object_(object), path_(std::move(path)), source_(source), locations_(locations) {
    if (!object_.is_object()) fail(path_.empty() ? "the document" : path_, "expected a JSON object");
  }

  bool has(const std::string& key) {
    known_.insert(key);
    return object_.contains(key);
  }

  double number(const std::string& key, double fallback, double low = -kLargestMagnitude,
                double high = kLargestMagnitude) {
    if (!has(key)) return fallback;
    return checked_number(object_.at(key), key, low, high);
  }

  // A whole number, read exactly (a seed of 2^53 + 1 is not rounded, 1.5 is not cut to 1).
  std::uint64_t whole(const std::string& key, std::uint64_t fallback, std::uint64_t low, std::uint64_t high) {
    if (!has(key)) return fallback;
    const json& value = object_.at(key);
    if (!value.is_number_integer())
      fail(key, fmt::format("expected a whole number in {} .. {}, found {}", low, high, value.dump()));
    if (!is_whole_number(value) || value.get<std::uint64_t>() < low || value.get<std::uint64_t>() > high) {
      fail(key, fmt::format("{} is out of range {} .. {}", value.dump(), low, high));
    }
    return value.get<std::uint64_t>();
  }

  std::string text(const std::string& key, const std::string& fallback, const std::vector<std::string>& allowed) {
    if (!has(key)) return fallback;
    const json& value = object_.at(key);
    const std::string found = value.is_string() ? value.get<std::string>() : value.dump();
    for (const auto& name : allowed) {
      if (value.is_string() && found == name) return found;
    }
    if (allowed.empty()) {
      if (value.is_string()) return found;
      fail(key, fmt::format("expected a string, found {}", found));
    }
    fail(key, fmt::format("expected one of {}, found {}", fmt::join(allowed, ", "), found));
  }

  Vector3 vector3(const std::string& key, const Vector3& fallback) {
    if (!has(key)) return fallback;
    const json& value = object_.at(key);
    if (!value.is_array() || value.size() != 3) fail(key, "expected an array of 3 numbers");
    Vector3 v;
    for (int i = 0; i < 3; ++i) v(i) = checked_number(value[i], key, -kLargestMagnitude, kLargestMagnitude);
    return v;
  }

  Matrix3 matrix3(const std::string& key, const Matrix3& fallback) {
    if (!has(key)) return fallback;
    const json& value = object_.at(key);
    if (!value.is_array() || value.size() != 3) fail(key, "expected 3 rows of 3 numbers");
    Matrix3 m;
    for (int r = 0; r < 3; ++r) {
      if (!value[r].is_array() || value[r].size() != 3) fail(key, "expected 3 rows of 3 numbers");
      for (int c = 0; c < 3; ++c) m(r, c) = checked_number(value[r][c], key, -kLargestMagnitude, kLargestMagnitude);
    }
    return m;
  }

  // A nested object; an absent one reads as empty, so its fields take their defaults.
  const json& section(const std::string& key) {
    static const json empty = json::object();
    return has(key) ? object_.at(key) : empty;
  }
  std::string child_path(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }

  // Every field must have been asked for: a misspelt field would otherwise be ignored silently.
  void finish() const {
    for (const auto& item : object_.items()) {
      if (!known_.count(item.key())) {
        fail(item.key(), fmt::format("unknown field; known fields here: {}", fmt::join(known_, ", ")));
      }
    }
  }

  [[noreturn]] void fail(const std::string& key, const std::string& what) const {
    const std::string where = path_.empty() ? key : (key == path_ ? key : child_path(key));
    std::string pointer = "/" + where;
    std::replace(pointer.begin(), pointer.end(), '.', '/');
    throw InputError(fmt::format("{}: {}: {}", locations_ ? locations_->where(pointer) : source_, where, what));
  }

 private:
  double checked_number(const json& value, const std::string& key, double low, double high) const {
    if (!value.is_number()) fail(key, fmt::format("expected a number, found {}", value.dump()));
    const double x = value.get<double>();
    if (!std::isfinite(x) || x < low || x > high) {
      fail(key, fmt::format("{:g} is out of range [{:g}, {:g}]", x, low, high));
    }
    return x;
  }

  const json& object_;
  std::string path_;
  const std::string& source_;
  const JsonDocument* locations_;  // the file's value positions, when the document is that file as read
  std::set<std::string> known_;
};

struct ObjectPreset {
  double radius_cm;
  Vector3 remanent_at_contact;
  double induced_at_contact;
};

// Documented assumptions (simulate/scenarios/README.md): strengths at contact, in units of |B|.
const std::map<std::string, ObjectPreset>& object_presets() {
  static const std::map<std::string, ObjectPreset> presets = {
      {"A", {6.0, Vector3(0.04, -0.03, 0.30), 0.25}},  // round iron block: compact, strongly magnetised
      {"B", {2.0, Vector3(0.02, 0.05, 0.12), 0.45}},   // iron plate: thin and close, mostly induced
  };
  return presets;
}

const std::vector<std::string> kPatternNames = {"uniform", "cap", "planar", "tumble", "yaw_tilt"};

}  // namespace

const char* pattern_name(SamplingPattern pattern) { return kPatternNames[static_cast<std::size_t>(pattern)].c_str(); }

double Disturbance::falloff() const {
  if (object == "none") return 0.0;
  return std::pow(radius_cm / (radius_cm + distance_cm), 3);
}

Vector3 Disturbance::hard_iron(double field_norm) const { return falloff() * field_norm * remanent_at_contact; }

Matrix3 Disturbance::soft_iron() const {
  const Vector3 r = direction.normalized();
  // The field of a dipole induced along the local field, seen from direction r: k (3 r r^T - I).
  return falloff() * induced_at_contact * (3.0 * r * r.transpose() - Matrix3::Identity());
}

Matrix3 ImuModel::misalignment() const {
  return (Eigen::AngleAxisd(deg_to_rad(misalignment_deg(2)), Vector3::UnitZ()) *
          Eigen::AngleAxisd(deg_to_rad(misalignment_deg(1)), Vector3::UnitY()) *
          Eigen::AngleAxisd(deg_to_rad(misalignment_deg(0)), Vector3::UnitX()))
      .toRotationMatrix();
}

SensorErrorModel Scenario::effective_sensor() const {
  SensorErrorModel model = sensor;
  model.hard_iron += disturbance.hard_iron(field_norm());
  model.soft_iron += disturbance.soft_iron();
  return model;
}

namespace {

Scenario read_scenario(const json& document, const std::string& source, const JsonDocument* locations) {
  Scenario s;
  FieldReader top(document, "", source, locations);
  s.description = top.text("description", "", {});
  s.units = top.text("units", s.units, {});
  s.seed = top.whole("seed", 1, 0, kLargestSeed);

  {
    FieldReader f(top.section("field"), "field", source, locations);
    if (f.has("vector")) {
      for (const char* key : {"magnitude", "inclination_deg", "declination_deg"}) {
        if (f.has(key)) f.fail(key, "give either 'vector' or magnitude/inclination/declination, not both");
      }
      s.field_vector = f.vector3("vector", Vector3::Zero());
      if (!(s.field_norm() >= kSmallestField && s.field_norm() <= kLargestField)) {
        f.fail("vector", fmt::format("its magnitude {:g} is outside {:g} .. {:g}", s.field_norm(), kSmallestField,
                                     kLargestField));
      }
    } else {
      const double magnitude = f.number("magnitude", 50.0, kSmallestField, kLargestField);
      const double inclination = deg_to_rad(f.number("inclination_deg", 60.0, -90.0, 90.0));
      const double declination = deg_to_rad(f.number("declination_deg", 0.0, -360.0, 360.0));
      s.field_vector = magnitude * Vector3(std::cos(inclination) * std::cos(declination),
                                           std::cos(inclination) * std::sin(declination), std::sin(inclination));
    }
    f.finish();
  }
  if (!(s.field_norm() > 0.0)) top.fail("field", "the field magnitude must be positive");

  {
    FieldReader f(top.section("sensor"), "sensor", source, locations);
    s.sensor.instrument.scale_factors = f.vector3("scale_factors", Vector3::Ones());
    if (s.sensor.instrument.scale_factors.minCoeff() <= 0.0) f.fail("scale_factors", "must be positive");
    const Vector3 angles = f.vector3("nonorthogonality_deg", Vector3::Zero());
    if (angles.cwiseAbs().maxCoeff() >= 90.0) f.fail("nonorthogonality_deg", "each angle must be within +-90 degrees");
    s.sensor.instrument.alpha_rad = deg_to_rad(angles(0));
    s.sensor.instrument.beta_rad = deg_to_rad(angles(1));
    s.sensor.instrument.gamma_rad = deg_to_rad(angles(2));
    s.sensor.zero_bias = f.vector3("zero_bias", Vector3::Zero());
    s.sensor.hard_iron = f.vector3("hard_iron", Vector3::Zero());
    s.sensor.soft_iron = f.matrix3("soft_iron", Matrix3::Zero());
    f.finish();
  }

  {
    FieldReader f(top.section("noise"), "noise", source, locations);
    s.noise_sigma = f.number("sigma", 0.0, 0.0);
    s.quantisation_step = f.number("quantisation_step", 0.0, 0.0);
    s.saturation = f.number("saturation", 0.0, 0.0);
    s.outlier_fraction = f.number("outlier_fraction", 0.0, 0.0, 1.0);
    s.outlier_min = f.number("outlier_min", -1.0, 0.0);
    s.outlier_max = f.number("outlier_max", -1.0, 0.0);
    f.finish();
  }

  {
    const json& sampling = top.section("sampling");
    FieldReader f(sampling, "sampling", source, locations);
    const std::string pattern = f.text("pattern", "uniform", kPatternNames);
    for (std::size_t i = 0; i < kPatternNames.size(); ++i) {
      if (pattern == kPatternNames[i]) s.pattern = static_cast<SamplingPattern>(i);
    }
    s.samples = static_cast<int>(f.whole("samples", 1000, 1, 100000000));
    s.cap_half_angle_deg = f.number("cap_half_angle_deg", 60.0, 1e-6, 180.0);
    s.cap_axis = f.vector3("cap_axis", Vector3::UnitZ());
    if (!(s.cap_axis.norm() > 0.0)) f.fail("cap_axis", "must be a non-zero vector");
    s.tilt_wobble_deg = f.number("tilt_wobble_deg", 0.0, 0.0, 89.0);
    s.sample_rate_hz = f.number("sample_rate_hz", 50.0, 1e-6);
    s.angular_rate_dps = f.number("angular_rate_dps", 90.0, 0.0);
    f.finish();
  }

  {
    FieldReader f(top.section("disturbance"), "disturbance", source, locations);
    Disturbance& d = s.disturbance;
    d.object = f.text("object", "none", {"none", "A", "B", "custom"});
    ObjectPreset preset{1.0, Vector3::Zero(), 0.0};
    if (auto it = object_presets().find(d.object); it != object_presets().end()) preset = it->second;
    d.distance_cm = f.number("distance_cm", 0.0, 0.0);
    d.radius_cm = f.number("radius_cm", preset.radius_cm, 1e-6);
    d.remanent_at_contact = f.vector3("remanent_at_contact", preset.remanent_at_contact);
    d.induced_at_contact = f.number("induced_at_contact", preset.induced_at_contact);
    d.direction = f.vector3("direction", Vector3::UnitZ());
    if (!(d.direction.norm() > 0.0)) f.fail("direction", "must be a non-zero vector");
    f.finish();
  }

  {
    FieldReader f(top.section("drift"), "drift", source, locations);
    s.drift_offset = f.number("offset", 0.0, 0.0);
    s.drift_direction = f.vector3("direction", Vector3::UnitX());
    if (!(s.drift_direction.norm() > 0.0)) f.fail("direction", "must be a non-zero vector");
    f.finish();
  }

  if (top.has("imu")) {
    FieldReader f(top.section("imu"), "imu", source, locations);
    ImuModel& imu = s.imu;
    imu.enabled = true;
    imu.gravity = f.number("gravity", imu.gravity, 1e-6);
    imu.accel_noise = f.number("accel_noise", 0.0, 0.0);
    imu.accel_scale = f.vector3("accel_scale", Vector3::Ones());
    if (imu.accel_scale.minCoeff() <= 0.0) f.fail("accel_scale", "must be positive");
    imu.accel_bias = f.vector3("accel_bias", Vector3::Zero());
    imu.gyro_bias = f.vector3("gyro_bias", Vector3::Zero());
    imu.gyro_noise = f.number("gyro_noise", 0.0, 0.0);
    imu.misalignment_deg = f.vector3("misalignment_deg", Vector3::Zero());
    if (imu.misalignment_deg.cwiseAbs().maxCoeff() > 360.0)
      f.fail("misalignment_deg", "each angle must be within +-360 degrees");
    f.finish();
    if (s.pattern != SamplingPattern::kTumble && s.pattern != SamplingPattern::kYawTilt) {
      top.fail("imu", fmt::format("an IMU needs a time series: sampling.pattern tumble or yaw_tilt, not {}",
                                  pattern_name(s.pattern)));
    }
  }
  top.finish();

  const Matrix3 c = s.effective_sensor().distortion_matrix();
  if (!(std::abs(c.determinant()) > 1e-12 * std::pow(c.norm(), 3))) {
    top.fail("sensor", "the distortion matrix C = S N (I + C_si) is singular");
  }
  // Gross errors default to 10 sigma .. half the field, both in raw units.
  const double raw_field = s.field_norm() * std::cbrt(std::abs(c.determinant()));
  if (s.outlier_min < 0.0) s.outlier_min = s.noise_sigma > 0.0 ? 10.0 * s.noise_sigma : 0.05 * raw_field;
  if (s.outlier_max < 0.0) s.outlier_max = std::max(0.5 * raw_field, s.outlier_min);
  if (s.outlier_max < s.outlier_min) top.fail("noise", "outlier_max must not be below outlier_min");
  return s;
}

}  // namespace

Scenario scenario_from_json(const json& document, const std::string& source) {
  return read_scenario(document, source, nullptr);
}

Scenario scenario_from_json(const JsonDocument& file) { return read_scenario(file.value, file.source, &file); }

json scenario_to_json(const Scenario& s) {
  const auto vec = [](const Vector3& v) { return json::array({v(0), v(1), v(2)}); };
  json soft = json::array();
  for (int r = 0; r < 3; ++r) soft.push_back(vec(s.sensor.soft_iron.row(r).transpose()));
  const auto& in = s.sensor.instrument;
  json document = {
      {"description", s.description},
      {"units", s.units},
      {"seed", s.seed},
      {"field", {{"vector", vec(s.field_vector)}}},
      {"sensor",
       {{"scale_factors", vec(in.scale_factors)},
        {"nonorthogonality_deg",
         vec(Vector3(rad_to_deg(in.alpha_rad), rad_to_deg(in.beta_rad), rad_to_deg(in.gamma_rad)))},
        {"zero_bias", vec(s.sensor.zero_bias)},
        {"hard_iron", vec(s.sensor.hard_iron)},
        {"soft_iron", soft}}},
      {"noise",
       {{"sigma", s.noise_sigma},
        {"quantisation_step", s.quantisation_step},
        {"saturation", s.saturation},
        {"outlier_fraction", s.outlier_fraction},
        {"outlier_min", s.outlier_min},
        {"outlier_max", s.outlier_max}}},
      {"sampling",
       {{"pattern", pattern_name(s.pattern)},
        {"samples", s.samples},
        {"cap_half_angle_deg", s.cap_half_angle_deg},
        {"cap_axis", vec(s.cap_axis)},
        {"tilt_wobble_deg", s.tilt_wobble_deg},
        {"sample_rate_hz", s.sample_rate_hz},
        {"angular_rate_dps", s.angular_rate_dps}}},
      {"disturbance",
       {{"object", s.disturbance.object},
        {"distance_cm", s.disturbance.distance_cm},
        {"radius_cm", s.disturbance.radius_cm},
        {"remanent_at_contact", vec(s.disturbance.remanent_at_contact)},
        {"induced_at_contact", s.disturbance.induced_at_contact},
        {"direction", vec(s.disturbance.direction)}}},
      {"drift", {{"offset", s.drift_offset}, {"direction", vec(s.drift_direction)}}},
  };
  // Only a scenario with an IMU records one: the truth of every other scenario keeps its bytes.
  if (s.imu.enabled) {
    const ImuModel& imu = s.imu;
    document["imu"] = {{"gravity", imu.gravity},
                       {"accel_noise", imu.accel_noise},
                       {"accel_scale", vec(imu.accel_scale)},
                       {"accel_bias", vec(imu.accel_bias)},
                       {"gyro_bias", vec(imu.gyro_bias)},
                       {"gyro_noise", imu.gyro_noise},
                       {"misalignment_deg", vec(imu.misalignment_deg)}};
  }
  return document;
}

void apply_override(json& document, const std::string& assignment) {
  const auto equals = assignment.find('=');
  if (equals == std::string::npos || equals == 0) {
    throw InputError(fmt::format("--set '{}': expected path=value, for example sampling.pattern=cap", assignment));
  }
  const std::string path = assignment.substr(0, equals);
  const std::string text = assignment.substr(equals + 1);
  try {
    (void)json(assignment).dump();  // the whole assignment goes into the scenario and its messages: it must be UTF-8
  } catch (const json::type_error&) {
    throw InputError("--set: the assignment is not valid UTF-8 text");
  }
  json value = json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (value.is_discarded()) value = text;
  json* node = &document;
  std::stringstream parts(path);
  std::string part;
  std::vector<std::string> keys;
  while (std::getline(parts, part, '.')) keys.push_back(part);
  for (std::size_t i = 0; i < keys.size(); ++i) {
    if (keys[i].empty()) throw InputError(fmt::format("--set '{}': empty field name in the path", assignment));
    if (!node->is_object() && !node->is_null()) {
      throw InputError(i == 0 ? fmt::format("--set '{}': the scenario is not a JSON object", assignment)
                              : fmt::format("--set '{}': '{}' is not an object", assignment, keys[i - 1]));
    }
    node = &(*node)[keys[i]];
  }
  *node = value;
}

}  // namespace magbench
