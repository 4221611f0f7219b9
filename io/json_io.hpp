// JSON forms of calibrations, truths and metrics: the keys scripts depend on.
#pragma once

#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <variant>

#include "magbench/models/metrics.hpp"
#include "magbench/simulate/simulator.hpp"
#include "magbench/solvers/solver.hpp"

namespace magbench {

// {"method", "samples", "offset", "matrix", "field", "converged", "iterations", "residual_rms", "status",
//  "fit", "canonical", "planar", "instrument"}: matrix is the summary's W, row-major, in the canonical form the
// solve was asked for (SolverOptions::canonical_form; std::invalid_argument for a W in none); residual_rms is
// what that calibration leaves on the samples it was given (one pass over them, here).
template <int Dim>
nlohmann::json summary_to_json(const SolverSummary<Dim>& summary, const Samples<Dim>& samples,
                               const std::string& method);

// A calibration read back from any JSON with "offset", "matrix" and "field" (a calibrate output, or a
// truth file). Two-entry offsets give a planar calibration. Throws InputError naming the source.
using AnyCalibration = std::variant<Calibration<2>, Calibration<3>>;
AnyCalibration calibration_from_json(const nlohmann::json& document, const std::string& source);

// The truth of a simulation: the resolved scenario, C, b, the field, and the true calibration (so a truth
// file is also a calibration file).
nlohmann::json truth_to_json(const Scenario& scenario, const Recording& recording);
Truth truth_from_json(const nlohmann::json& document, const std::string& source);

// Refuses scoring a planar (2-D) calibration against the truth of a 3-D recording: the 2-D model holds for a
// sensor turned level, and against a 3-D truth the horizontal channels' errors would read as that
// recording's. Throws InputError naming both sources.
void check_calibration_fits_truth(const AnyCalibration& calibration, const std::string& calibration_source,
                                  const nlohmann::json& truth_document, const std::string& truth_source);

nlohmann::json metrics_to_json(const ErrorMetrics& metrics);

// Parses a JSON file or text; throws InputError with the source, line and column of a syntax error, a
// number beyond double's range (1e400) or a repeated key in an object (which nlohmann would keep the
// last of without a word).
nlohmann::json read_json_file(const std::string& path);
nlohmann::json parse_json_text(const std::string& text, const std::string& source);

// A parsed JSON file that also knows where each of its values starts, for errors found after parsing
// (a wrong type, a value out of range) to name the file:line:column.
struct JsonDocument {
  nlohmann::json value;
  std::string source;
  std::string text;
  std::map<std::string, std::size_t> offsets;  // JSON pointer ("/figures/0/cell") -> byte offset of its value
  // "source:line:column" of the value at the pointer, or the source alone when it has no such value.
  std::string where(const std::string& pointer) const;
};
JsonDocument read_json_document(const std::string& path);
JsonDocument parse_json_document(const std::string& text, const std::string& source);
// A non-negative JSON integer: nlohmann keeps one built in code as signed and one parsed from text as unsigned.
bool is_whole_number(const nlohmann::json& value);
// "source:line:column" (1-based) of a byte offset in a text, for an editor to jump to.
std::string text_location(std::string_view text, std::size_t offset, const std::string& source);
// The whole file as text; throws InputError when it cannot be opened.
std::string read_text_file(const std::string& path);

}  // namespace magbench
