#include "magbench/io/json_io.hpp"

#include <fmt/format.h>

#include <Eigen/LU>
#include <cmath>
#include <stdexcept>

#include "magbench/models/instrument_parameters.hpp"

namespace magbench {
namespace {

using nlohmann::json;

template <typename Derived>
json to_json_array(const Eigen::MatrixBase<Derived>& m) {
  if (m.cols() == 1) {
    json a = json::array();
    for (Eigen::Index i = 0; i < m.rows(); ++i) a.push_back(m(i));
    return a;
  }
  json rows = json::array();
  for (Eigen::Index r = 0; r < m.rows(); ++r) rows.push_back(to_json_array(m.row(r).transpose().eval()));
  return rows;
}

[[noreturn]] void bad(const std::string& source, const std::string& key, const std::string& what) {
  throw InputError(fmt::format("{}: \"{}\": {}", source, key, what));
}

Eigen::VectorXd read_vector(const json& doc, const std::string& key, const std::string& source) {
  if (!doc.contains(key)) bad(source, key, "missing");
  const json& a = doc.at(key);
  if (!a.is_array() || a.empty()) bad(source, key, "expected an array of numbers");
  Eigen::VectorXd v(static_cast<Eigen::Index>(a.size()));
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (!a[i].is_number() || !std::isfinite(a[i].get<double>())) bad(source, key, "expected finite numbers");
    v(static_cast<Eigen::Index>(i)) = a[i].get<double>();
  }
  return v;
}

Eigen::MatrixXd read_matrix(const json& doc, const std::string& key, const std::string& source, Eigen::Index n) {
  if (!doc.contains(key)) bad(source, key, "missing");
  const json& a = doc.at(key);
  if (!a.is_array() || a.size() != static_cast<std::size_t>(n)) bad(source, key, fmt::format("expected {} rows", n));
  Eigen::MatrixXd m(n, n);
  for (Eigen::Index r = 0; r < n; ++r) {
    const json& row = a[static_cast<std::size_t>(r)];
    if (!row.is_array() || row.size() != static_cast<std::size_t>(n))
      bad(source, key, fmt::format("expected {} rows of {} numbers", n, n));
    for (Eigen::Index c = 0; c < n; ++c) {
      const json& x = row[static_cast<std::size_t>(c)];
      if (!x.is_number() || !std::isfinite(x.get<double>())) bad(source, key, "expected finite numbers");
      m(r, c) = x.get<double>();
    }
  }
  return m;
}

double read_positive(const json& doc, const std::string& key, const std::string& source) {
  if (!doc.contains(key) || !doc.at(key).is_number()) bad(source, key, "missing or not a number");
  const double x = doc.at(key).get<double>();
  if (!std::isfinite(x) || x <= 0.0) bad(source, key, "expected a positive number");
  return x;
}

}  // namespace

template <int Dim>
json summary_to_json(const SolverSummary<Dim>& summary, double residual_rms, const std::string& method) {
  if (!summary.canonical_form) {
    throw std::invalid_argument("summary_to_json: W is in no canonical form (SolverOptions::canonical_form)");
  }
  const Calibration<Dim>& cal = summary.calibration;
  json out = {
      {"method", method},
      {"samples", summary.samples},
      {"offset", to_json_array(cal.offset)},
      {"matrix", to_json_array(cal.compensation_matrix)},
      {"field", cal.field_norm},
      {"converged", summary.converged()},
      {"iterations", summary.iterations},
      {"residual_rms", summary.converged() ? residual_rms : 0.0},
      {"status", status_name(summary.status)},
      {"fit", fit_kind_name(summary.fit_kind)},
      {"canonical", canonical_form_name(*summary.canonical_form)},
      {"planar", Dim == 2},
      // The axes W is in: the recording's own (a magnitude-only fit leaves a rotation free); calibrate --accel
      // replaces it with "accelerometer" (cli/imu_columns.cpp), so every output states its frame.
      {"frame", "sensor"},
  };
  if (!summary.history.empty()) {
    json history = json::array();
    for (const auto& h : summary.history) {
      history.push_back({{"increment_norm", h.increment_norm}, {"offset_increment", h.offset_increment}});
    }
    out["history"] = history;
  }
  if (!summary.diagnostics.empty()) {
    json diagnostics = json::object();
    for (const auto& [key, value] : summary.diagnostics) diagnostics[key] = value;
    out["diagnostics"] = diagnostics;
  }
  if (summary.refinement) {
    const RefinementReport& r = *summary.refinement;
    out["refinement"] = {{"initialisation", r.initialisation}, {"termination", r.termination},
                         {"iterations", r.iterations},         {"initial_cost", r.initial_cost},
                         {"final_cost", r.final_cost},         {"loss", r.loss},
                         {"loss_scale", r.loss_scale},         {"brief_report", r.brief_report}};
  }
  if (summary.uncertainty) {
    // Standard deviations of the instrument parameters below (and of the offset), one sigma.
    const ParameterUncertainty<Dim>& u = *summary.uncertainty;
    out["uncertainty"] = {{"offset", to_json_array(u.offset)},
                          {"scale_factors", to_json_array(u.scale_factors)},
                          {"nonorthogonality_deg", to_json_array(u.nonorthogonality_deg)},
                          {"residual_sigma", u.residual_sigma}};
  }
  if (summary.firmware) {
    // As the firmware stores them, by its own names and in its own units (FirmwareReport).
    const FirmwareReport& f = *summary.firmware;
    json firmware = {{"name", f.firmware}, {"units", f.units}};
    for (const auto& [key, value] : f.values) {
      firmware[key] = value.size() == 1 ? json(value(0, 0)) : to_json_array(value);
    }
    for (const auto& [key, count] : f.counts) firmware[key] = count;
    for (const auto& [key, word] : f.words) firmware[key] = word;
    out["firmware"] = firmware;
  }
  // The paper's instrument parameters: C = W^{-1} with W upper triangular is S N (raw units per field unit);
  // in 2-D, C = diag(s1, s2) [[cos alpha, sin alpha], [0, 1]] (models/instrument_parameters.hpp).
  const ParameterVector<Dim> theta = parameters_of<Dim>(cal);
  Eigen::Matrix<double, Dim*(Dim - 1) / 2, 1> angles_deg = theta.template segment<Dim*(Dim - 1) / 2>(Dim);
  for (int k = 0; k < angles_deg.size(); ++k) angles_deg(k) = rad_to_deg(angles_deg(k));
  out["instrument"] = {{"scale_factors", to_json_array(theta.template head<Dim>())},
                       {"nonorthogonality_deg", to_json_array(angles_deg)}};
  return out;
}

template json summary_to_json<2>(const SolverSummary<2>&, double, const std::string&);
template json summary_to_json<3>(const SolverSummary<3>&, double, const std::string&);

AnyCalibration calibration_from_json(const json& doc, const std::string& source) {
  if (!doc.is_object())
    throw InputError(fmt::format("{}: expected a JSON object with offset, matrix and field", source));
  const Eigen::VectorXd offset = read_vector(doc, "offset", source);
  const double field = read_positive(doc, "field", source);
  if (offset.size() == 3) {
    Calibration<3> cal;
    cal.offset = offset;
    cal.compensation_matrix = read_matrix(doc, "matrix", source, 3);
    cal.field_norm = field;
    return cal;
  }
  if (offset.size() == 2) {
    Calibration<2> cal;
    cal.offset = offset;
    cal.compensation_matrix = read_matrix(doc, "matrix", source, 2);
    cal.field_norm = field;
    return cal;
  }
  bad(source, "offset", "expected 3 entries (or 2 for a planar calibration)");
}

json truth_to_json(const Scenario& scenario, const Recording& recording) {
  const Truth& truth = recording.truth;
  const Calibration<3> cal = truth.calibration();
  json document = {
      {"scenario", scenario_to_json(scenario)},
      {"distortion_matrix", to_json_array(truth.distortion_matrix)},
      {"field_vector", to_json_array(truth.field_vector)},
      {"offset", to_json_array(cal.offset)},
      {"matrix", to_json_array(cal.compensation_matrix)},
      {"field", cal.field_norm},
      {"samples", recording.raw.cols()},
      {"outlier_indices", recording.outlier_indices},
  };
  // With an IMU: the magnetometer's axes in the body frame and the body-frame W (docs/alignment.md); "matrix"
  // stays the magnetometer-frame C^{-1}, so the file is still the calibration of a magnitude-only fit.
  if (truth.alignment) {
    document["alignment"] = to_json_array(*truth.alignment);
    document["body_matrix"] = to_json_array(truth.body_calibration().compensation_matrix);
  }
  return document;
}

void check_calibration_fits_truth(const AnyCalibration& calibration, const std::string& calibration_source,
                                  const json& truth_document, const std::string& truth_source) {
  const json* pattern = truth_document.is_object() ? &truth_document : nullptr;
  for (const char* key : {"scenario", "sampling", "pattern"}) {
    pattern = pattern && pattern->is_object() && pattern->contains(key) ? &(*pattern)[key] : nullptr;
  }
  if (std::holds_alternative<Calibration<2>>(calibration) && pattern && *pattern != "planar") {
    throw InputError(
        fmt::format("{}: a planar (2-D) calibration, and {} is the truth of a 3-D recording (sampling "
                    "pattern {}): score it against the truth of a planar simulation, or calibrate "
                    "without --planar",
                    calibration_source, truth_source, pattern->dump()));
  }
}

Truth truth_from_json(const json& doc, const std::string& source) {
  if (!doc.is_object()) throw InputError(fmt::format("{}: expected a truth JSON object", source));
  Truth truth;
  const Eigen::VectorXd offset = read_vector(doc, "offset", source);
  const Eigen::VectorXd field = read_vector(doc, "field_vector", source);
  if (offset.size() != 3) bad(source, "offset", "expected 3 entries");
  if (field.size() != 3 || !(field.norm() > 0.0)) bad(source, "field_vector", "expected a non-zero 3-vector");
  truth.offset = offset;
  truth.field_vector = field;
  truth.distortion_matrix = read_matrix(doc, "distortion_matrix", source, 3);
  if (!(std::abs(truth.distortion_matrix.determinant()) > 0.0)) bad(source, "distortion_matrix", "is singular");
  if (doc.contains("alignment")) {
    const Matrix3 m = read_matrix(doc, "alignment", source, 3);
    if (!((m.transpose() * m - Matrix3::Identity()).norm() < 1e-9 && m.determinant() > 0.0)) {
      bad(source, "alignment", "is not a rotation matrix");
    }
    truth.alignment = m;
  }
  return truth;
}

json metrics_to_json(const ErrorMetrics& m) {
  return {
      {"offset_error", m.offset_error},
      {"offset_error_relative", m.offset_error_relative},
      {"shape_error", m.shape_error},
      {"gain_error", m.gain_error},
      {"magnitude_rms_error", m.magnitude_rms_error},
      {"heading_rms_error_deg", m.heading_rms_error_deg},
      {"heading_max_error_deg", m.heading_max_error_deg},
  };
}

}  // namespace magbench
