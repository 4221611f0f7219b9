#include "magbench/io/json_io.hpp"

#include <fmt/format.h>

#include <Eigen/LU>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <iterator>
#include <set>
#include <stdexcept>
#include <string_view>

#include "magbench/io/atomic_file.hpp"
#include "magbench/models/error_model.hpp"
#include "magbench/solvers/refinement.hpp"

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
json summary_to_json(const SolverSummary<Dim>& summary, const Samples<Dim>& samples, const std::string& method) {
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
      {"residual_rms", summary.converged() ? cal.residual_rms(samples) : 0.0},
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
  // in 2-D, C = diag(s1, s2) [[cos alpha, sin alpha], [0, 1]] (solvers/refinement.hpp).
  const ParameterVector<Dim> theta = parameters_of<Dim>(cal);
  Eigen::Matrix<double, Dim*(Dim - 1) / 2, 1> angles_deg = theta.template segment<Dim*(Dim - 1) / 2>(Dim);
  for (int k = 0; k < angles_deg.size(); ++k) angles_deg(k) = rad_to_deg(angles_deg(k));
  out["instrument"] = {{"scale_factors", to_json_array(theta.template head<Dim>())},
                       {"nonorthogonality_deg", to_json_array(angles_deg)}};
  return out;
}

template json summary_to_json<2>(const SolverSummary<2>&, const Samples<2>&, const std::string&);
template json summary_to_json<3>(const SolverSummary<3>&, const Samples<3>&, const std::string&);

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

std::string text_location(std::string_view text, std::size_t offset, const std::string& source) {
  const std::size_t at = std::min(offset, text.size());
  const auto line = 1 + std::count(text.begin(), text.begin() + static_cast<std::ptrdiff_t>(at), '\n');
  const std::size_t last_newline = at == 0 ? std::string_view::npos : text.rfind('\n', at - 1);
  const std::size_t column = last_newline == std::string_view::npos ? at + 1 : at - last_newline;
  return fmt::format("{}:{}:{}", source, line, column);
}

namespace {

// A second pass over a JSON text that nlohmann accepted (or refused only for a number's range): where
// each value starts, by JSON pointer, and the first problem nlohmann's DOM does not report with a place.
class JsonScanner {
 public:
  JsonScanner(std::string_view text, bool record_offsets) : text_(text), record_(record_offsets) {
    if (text_.substr(0, 3) == "\xEF\xBB\xBF") pos_ = 3;  // nlohmann skips a UTF-8 byte-order mark too
  }

  void scan() { value("", 0); }

  std::map<std::string, std::size_t> offsets;
  std::string problem;
  std::size_t problem_at = 0;

 private:
  // Deeper than any MagBench file; also bounds this recursion.
  static constexpr int kMaxDepth = 256;

  char peek() const { return pos_ < text_.size() ? text_[pos_] : '\0'; }
  void skip_space() {
    while (pos_ < text_.size() &&
           (text_[pos_] == ' ' || text_[pos_] == '\t' || text_[pos_] == '\n' || text_[pos_] == '\r'))
      ++pos_;
  }
  bool fail(std::size_t at, std::string what) {
    if (problem.empty()) {
      problem = std::move(what);
      problem_at = at;
    }
    stopped_ = true;
    return false;
  }

  // The decoded string at pos_ (an opening quote), pos_ left after it.
  bool string_token(std::string& decoded) {
    const std::size_t start = pos_++;
    while (pos_ < text_.size() && text_[pos_] != '"') pos_ += text_[pos_] == '\\' ? 2 : 1;
    if (pos_ >= text_.size()) return stopped_ = true, false;
    ++pos_;
    decoded = json::parse(text_.substr(start, pos_ - start), nullptr, false).get<std::string>();
    return true;
  }

  static std::string pointer_token(const std::string& key) {
    std::string escaped;
    for (const char c : key) escaped += c == '~' ? std::string("~0") : c == '/' ? std::string("~1") : std::string(1, c);
    return escaped;
  }

  bool value(const std::string& pointer, int depth) {
    skip_space();
    if (record_) offsets.emplace(pointer, pos_);
    if (depth > kMaxDepth) return fail(pos_, fmt::format("nested deeper than {} levels", kMaxDepth));
    const char c = peek();
    if (c == '{' || c == '[') {
      const bool object = c == '{';
      ++pos_;
      skip_space();
      if (peek() == (object ? '}' : ']')) return ++pos_, true;
      std::set<std::string> keys;
      for (std::size_t index = 0;; ++index) {
        std::string child = fmt::format("{}/{}", pointer, index);
        if (object) {
          skip_space();
          const std::size_t key_at = pos_;
          std::string key;
          if (peek() != '"' || !string_token(key)) return stopped_ = true, false;
          if (!keys.insert(key).second) {
            return fail(key_at, fmt::format("the key \"{}\" appears twice in this object (the reader would keep "
                                            "only the last silently): remove one",
                                            key));
          }
          skip_space();
          if (peek() != ':') return stopped_ = true, false;
          ++pos_;
          child = pointer + "/" + pointer_token(key);
        }
        if (!value(child, depth + 1)) return false;
        skip_space();
        if (peek() == ',') {
          ++pos_;
          continue;
        }
        if (peek() != (object ? '}' : ']')) return stopped_ = true, false;
        ++pos_;
        return true;
      }
    }
    if (c == '"') {
      std::string ignored;
      return string_token(ignored);
    }
    const std::size_t start = pos_;
    while (pos_ < text_.size() &&
           std::string_view("+-.0123456789eEtruefalsn").find(text_[pos_]) != std::string_view::npos)
      ++pos_;
    if (pos_ == start) return stopped_ = true, false;
    if (c == '-' || (c >= '0' && c <= '9')) {
      const std::string number(text_.substr(start, pos_ - start));
      if (!std::isfinite(std::strtod(number.c_str(), nullptr))) {
        return fail(start, fmt::format("the number {} is beyond the range of a double (about 1.8e308)", number));
      }
    }
    return true;
  }

  std::string_view text_;
  bool record_;
  std::size_t pos_ = 0;
  bool stopped_ = false;
};

JsonDocument parse_document(std::string text, const std::string& source, bool record_offsets) {
  JsonDocument doc;
  doc.source = source;
  std::string parse_failure;
  try {
    doc.value = json::parse(text);
  } catch (const json::parse_error& e) {
    // nlohmann counts bytes from 1; the location is of the byte it stopped at.
    throw InputError(
        fmt::format("{}: not valid JSON: {}", text_location(text, e.byte == 0 ? 0 : e.byte - 1, source), e.what()));
  } catch (const json::exception& e) {
    parse_failure = e.what();  // a number out of range (406): the scan below finds where
  }
  JsonScanner scanner(text, record_offsets && parse_failure.empty());
  try {
    scanner.scan();
  } catch (const json::exception&) {
    // Only possible past what nlohmann refused: the text may break off anywhere after it.
  }
  if (!scanner.problem.empty()) {
    throw InputError(fmt::format("{}: {}", text_location(text, scanner.problem_at, source), scanner.problem));
  }
  if (!parse_failure.empty()) throw InputError(fmt::format("{}: not valid JSON: {}", source, parse_failure));
  doc.offsets = std::move(scanner.offsets);
  doc.text = std::move(text);
  return doc;
}

}  // namespace

std::string JsonDocument::where(const std::string& pointer) const {
  const auto it = offsets.find(pointer);
  return it == offsets.end() ? source : text_location(text, it->second, source);
}

json parse_json_text(const std::string& text, const std::string& source) {
  return parse_document(text, source, false).value;
}

JsonDocument read_json_document(const std::string& path) { return parse_document(read_text_file(path), path, true); }

JsonDocument parse_json_document(const std::string& text, const std::string& source) {
  return parse_document(text, source, true);
}

bool is_whole_number(const json& value) {
  return value.is_number_unsigned() || (value.is_number_integer() && value.get<std::int64_t>() >= 0);
}

std::string read_text_file(const std::string& path) {
  check_input_file(path);
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(fmt::format("{}: cannot open the file", path));
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

json read_json_file(const std::string& path) { return parse_json_text(read_text_file(path), path); }

}  // namespace magbench
