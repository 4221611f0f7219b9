// JSON forms of calibrations, truths and metrics: the keys scripts depend on.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <variant>

#include "magbench/io/json_document.hpp"
#include "magbench/models/metrics.hpp"
#include "magbench/simulate/simulator.hpp"
#include "magbench/solvers/solver.hpp"

namespace magbench {

// {"method", "samples", "offset", "matrix", "field", "converged", "iterations", "residual_rms", "status",
//  "fit", "canonical", "planar", "instrument"}: matrix is the summary's W, row-major, in the canonical form the
// solve was asked for (SolverOptions::canonical_form; std::invalid_argument for a W in none); residual_rms is
// what the fit leaves on the samples it was given, Calibration::residual_rms, computed by the caller that has
// the samples (written 0 for a fit that did not converge).
template <int Dim>
nlohmann::json summary_to_json(const SolverSummary<Dim>& summary, double residual_rms, const std::string& method);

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

}  // namespace magbench
