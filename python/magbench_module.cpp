// The compiled half of the Python package magbench (python/magbench/__init__.py is the other): thin calls
// into the library the command-line program uses, so that each Python call gives the CLI's numbers and
// messages. Arrays cross as numpy float64; JSON crosses as text (the package parses it with json.loads).
// docs/python.md documents the API.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <optional>
#include <stdexcept>
#include <string>
#include <variant>
#include <vector>

#include "magbench/io/csv.hpp"
#include "magbench/io/json_io.hpp"
#include "magbench/models/metrics.hpp"
#include "magbench/models/units.hpp"
#include "magbench/simulate/scenario.hpp"
#include "magbench/simulate/simulator.hpp"
#include "magbench/solvers/buffer.hpp"
#include "magbench/solvers/registry.hpp"

namespace py = pybind11;

namespace magbench::python {
namespace {

// C-contiguous float64, converted (one copy by numpy) only when the caller's array is not already that.
using InputArray = py::array_t<double, py::array::c_style | py::array::forcecast>;

// An (N, Dim) row-major array is, byte for byte, a Dim x N column-major matrix: the library's Samples<Dim>.
// Solver::solve takes an owned Samples<Dim>, so this is the one copy of the data on the way in.
template <int Dim>
Samples<Dim> samples_from_rows(const InputArray& rows, int first_column = 0) {
  const py::ssize_t count = rows.shape(0), width = rows.shape(1);
  Samples<Dim> samples(Dim, count);
  if (width == Dim && first_column == 0) {
    samples = Eigen::Map<const Samples<Dim>>(rows.data(), Dim, count);
  } else {
    const Eigen::Map<const Eigen::MatrixXd> all(rows.data(), width, count);
    samples = all.middleRows(first_column, Dim);
  }
  return samples;
}

// A Dim x N (column per sample) matrix as an (N, Dim) numpy array.
py::array_t<double> rows_from_columns(const Eigen::MatrixXd& columns) {
  py::array_t<double> out({static_cast<py::ssize_t>(columns.cols()), static_cast<py::ssize_t>(columns.rows())});
  Eigen::Map<Eigen::MatrixXd>(out.mutable_data(), columns.rows(), columns.cols()) = columns;
  return out;
}

template <typename Derived>
py::array_t<double> matrix_array(const Eigen::MatrixBase<Derived>& m) {
  py::array_t<double> out({static_cast<py::ssize_t>(m.rows()), static_cast<py::ssize_t>(m.cols())});
  for (Eigen::Index r = 0; r < m.rows(); ++r) {
    for (Eigen::Index c = 0; c < m.cols(); ++c) out.mutable_at(r, c) = m(r, c);
  }
  return out;
}

template <typename Derived>
py::array_t<double> vector_array(const Eigen::MatrixBase<Derived>& v) {
  py::array_t<double> out(static_cast<py::ssize_t>(v.size()));
  for (Eigen::Index i = 0; i < v.size(); ++i) out.mutable_at(i) = v(i);
  return out;
}

template <int Dim>
py::dict calibrate_dim(const Solver& solver, const Samples<Dim>& samples, const SolverOptions& options) {
  const SolverSummary<Dim> summary = solver.solve(samples, options);
  // As cli/commands.cpp calibrate_with: refused input is bad input (exit 2 there, ValueError here).
  if (summary.status == SolverStatus::kInvalidInput) throw InputError(summary.message);
  py::dict out;
  out["converged"] = summary.converged();
  out["status"] = status_name(summary.status);
  out["message"] = summary.message;
  out["brief_report"] = summary.BriefReport();
  if (summary.converged()) {
    if (const std::string problem = calibration_problem(summary.calibration); !problem.empty()) {
      throw std::runtime_error(
          fmt::format("method '{}' gave a calibration that cannot be used: {}", solver.name(), problem));
    }
  }
  // W in the requested form, from the solver (SolverOptions::canonical_form), as the CLI writes it; a failed
  // fit's last iterate as it is when it has no canonical form.
  const Calibration<Dim>& shipped = summary.calibration;
  out["offset"] = vector_array(shipped.offset);
  out["matrix"] = matrix_array(shipped.compensation_matrix);
  out["field"] = shipped.field_norm;
  out["iterations"] = summary.iterations;
  out["fit"] = fit_kind_name(summary.fit_kind);
  out["samples"] = summary.samples;
  out["json"] = summary.converged()
                    ? summary_to_json<Dim>(summary, summary.calibration.residual_rms(samples), solver.name()).dump(2)
                    : "";
  if (summary.uncertainty) {
    py::dict u;
    u["offset"] = vector_array(summary.uncertainty->offset);
    u["scale_factors"] = vector_array(summary.uncertainty->scale_factors);
    u["nonorthogonality_deg"] = vector_array(summary.uncertainty->nonorthogonality_deg);
    u["residual_sigma"] = summary.uncertainty->residual_sigma;
    out["uncertainty"] = u;
  } else {
    out["uncertainty"] = py::none();
  }
  return out;
}

py::dict calibrate(const InputArray& rows, const std::string& method, std::optional<double> field,
                   std::optional<std::string> fit, bool planar, const std::vector<std::string>& assignments,
                   const std::string& canonical, const std::string& units) {
  if (rows.ndim() != 2 || (rows.shape(1) != 2 && rows.shape(1) != 3)) {
    throw InputError(fmt::format("samples: expected an (N, 3) or (N, 2) array, not one of shape ({})",
                                 fmt::join(std::vector<py::ssize_t>(rows.shape(), rows.shape() + rows.ndim()), ", ")));
  }
  if (canonical != "symmetric" && canonical != "upper") {
    throw InputError(fmt::format("canonical '{}': expected symmetric or upper", canonical));
  }
  const Solver& solver = find_solver(method);
  const bool two_d = planar || rows.shape(1) == 2;
  // The CLI's own refusals before reading (cli/commands.cpp run_calibrate), in the same words.
  if (two_d && !solver.supports_planar()) {
    throw InputError(fmt::format("method '{}' has no planar (2-D) version", solver.name()));
  }
  if (!two_d && !solver.supports_spatial()) {
    throw InputError(fmt::format("method '{}' is planar only: add --planar", solver.name()));
  }
  if (!units.empty()) nanotesla_per_unit(units);
  SolverOptions options;
  options.field_norm = field;
  if (fit) options.fit_kind = parse_fit_kind(*fit);
  options.method_options = assignments;
  options.data_units = units;
  embedded_settings(OptionValues::parse(solver.accepted_option_specs(), assignments, solver.name()), assignments);
  options.canonical_form = canonical == "upper" ? CanonicalForm::kUpperTriangular : CanonicalForm::kSymmetric;
  if (two_d) return calibrate_dim<2>(solver, samples_from_rows<2>(rows), options);
  return calibrate_dim<3>(solver, samples_from_rows<3>(rows), options);
}

py::list methods() {
  py::list out;
  for (const auto& solver : registered_solvers()) {
    std::vector<std::string> kinds;
    for (const FitKind k : solver->fit_kinds()) kinds.emplace_back(fit_kind_name(k));
    py::list option_list;
    for (const OptionSpec& spec : solver->option_specs()) {
      option_list.append(py::dict(py::arg("key") = spec.key, py::arg("default") = spec.default_value,
                                  py::arg("allowed") = spec.allowed(), py::arg("description") = spec.description));
    }
    const char* units = solver->working_units();
    out.append(py::dict(py::arg("name") = solver->name(), py::arg("description") = solver->description(),
                        py::arg("fits") = kinds, py::arg("spatial") = solver->supports_spatial(),
                        py::arg("planar") = solver->supports_planar(),
                        py::arg("working_units") = units ? py::object(py::str(units)) : py::object(py::none()),
                        py::arg("options") = option_list));
  }
  return out;
}

// The reader with the CLI's defaults (cli/commands.cpp read_recording): x,y,z or else mx,my,mz, repeated rows
// collapsed unless kept.
py::array_t<double> read_recording(const std::string& path, const std::vector<std::string>& columns, int dim,
                                   double scale, bool keep_repeats) {
  ReadOptions options;
  options.scale = scale;
  options.collapse_repeats = !keep_repeats;
  if (columns.empty()) {
    const std::vector<std::string> plain = {"x", "y", "z"}, prefixed = {"mx", "my", "mz"};
    options.columns.assign(plain.begin(), plain.begin() + dim);
    options.alternative_columns.assign(prefixed.begin(), prefixed.begin() + dim);
  } else {
    options.columns = columns;
  }
  return rows_from_columns(read_samples(path, options).values);
}

// cli/commands.cpp run_simulate: the scenario with the seed and sample count applied as its overrides are.
py::dict simulate_scenario(const std::string& scenario_text, std::optional<long long> seed,
                           std::optional<long long> samples, const std::vector<std::string>& overrides) {
  const std::string source = "scenario";
  nlohmann::json document = parse_json_text(scenario_text, source);
  for (const auto& assignment : overrides) apply_override(document, assignment);
  if (seed) apply_override(document, fmt::format("seed={}", *seed));
  if (samples) apply_override(document, fmt::format("sampling.samples={}", *samples));
  const Scenario scenario = scenario_from_json(document, source);
  const Recording recording = simulate(scenario);
  if (!recording.raw.allFinite()) {
    throw InputError(fmt::format("{}: the scenario's values give non-finite readings", source));
  }
  py::dict out;
  out["samples"] = rows_from_columns(recording.raw);
  out["truth"] = truth_to_json(scenario, recording).dump(2);
  if (!recording.time_s.empty()) {
    out["time_s"] = vector_array(Eigen::Map<const Eigen::VectorXd>(recording.time_s.data(), recording.time_s.size()));
  }
  if (scenario.imu.enabled) {
    out["accel"] = rows_from_columns(recording.accel);
    out["gyro"] = rows_from_columns(recording.gyro);
  }
  return out;
}

// cli/commands.cpp run_evaluate without --noise and the body-frame scores: the metrics of a calibration
// (any JSON with offset, matrix, field) against a truth (a simulate truth).
std::string evaluate(const std::string& calibration_text, const std::string& truth_text) {
  const std::string calibration_source = "calibration", truth_source = "truth";
  const AnyCalibration calibration =
      calibration_from_json(parse_json_text(calibration_text, calibration_source), calibration_source);
  const nlohmann::json truth_document = parse_json_text(truth_text, truth_source);
  const Truth truth = truth_from_json(truth_document, truth_source);
  check_calibration_fits_truth(calibration, calibration_source, truth_document, truth_source);
  const ErrorMetrics metrics = std::visit(
      [&](const auto& cal) {
        try {
          return evaluate_calibration(cal, truth);
        } catch (const std::invalid_argument& e) {
          throw InputError(fmt::format("{}: {}", calibration_source, e.what()));
        }
      },
      calibration);
  nlohmann::json out = metrics_to_json(metrics);
  out["planar"] = std::holds_alternative<Calibration<2>>(calibration);
  return out.dump(2);
}

}  // namespace
}  // namespace magbench::python

PYBIND11_MODULE(_magbench, module) {
  namespace mp = magbench::python;
  module.doc() = "MagBench's library, for the package magbench (see magbench/__init__.py)";
  // The CLI's bad input (exit 2) is Python's bad argument; its message is the CLI's, without "magbench: ".
  py::register_exception<magbench::InputError>(module, "InputError", PyExc_ValueError);
  module.def("calibrate", &mp::calibrate, py::arg("samples"), py::arg("method"), py::arg("field"), py::arg("fit"),
             py::arg("planar"), py::arg("options"), py::arg("canonical"), py::arg("units"));
  module.def("methods", &mp::methods);
  module.def("read_recording", &mp::read_recording, py::arg("path"), py::arg("columns"), py::arg("dim"),
             py::arg("scale"), py::arg("keep_repeats"));
  module.def("simulate", &mp::simulate_scenario, py::arg("scenario"), py::arg("seed"), py::arg("samples"),
             py::arg("overrides"));
  module.def("evaluate", &mp::evaluate, py::arg("calibration"), py::arg("truth"));
}
