#include "magbench/solvers/external.hpp"

#include <fmt/format.h>
#include <unistd.h>

#include <Eigen/LU>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <string_view>

#include "magbench/io/json_document.hpp"
#include "magbench/io/subprocess.hpp"

namespace magbench {
namespace {

constexpr std::size_t kKeptStderrChars = 4000;

// The program's standard error for a message: surrounding blank space trimmed, the end kept when it is long
// (a traceback's last lines say what went wrong).
std::string trimmed_stderr(const std::string& text) {
  const auto first = text.find_first_not_of(" \t\r\n");
  if (first == std::string::npos) return {};
  const auto last = text.find_last_not_of(" \t\r\n");
  std::string kept = text.substr(first, last - first + 1);
  if (kept.size() > kKeptStderrChars) kept = "..." + kept.substr(kept.size() - kKeptStderrChars);
  return kept;
}

std::string with_stderr(std::string message, const SubprocessResult& run) {
  const std::string err = trimmed_stderr(run.standard_error);
  return err.empty() ? message + " (nothing on its stderr)" : fmt::format("{}; its stderr:\n{}", message, err);
}

// The samples as the program reads them: a header, then one row per sample, every double written so that
// it reads back to the same bits.
template <int Dim>
std::string samples_csv(const Samples<Dim>& samples) {
  std::string out = Dim == 3 ? "x,y,z\n" : "x,y\n";
  out.reserve(out.size() + static_cast<std::size_t>(samples.cols()) * Dim * 25);
  for (Eigen::Index i = 0; i < samples.cols(); ++i) {
    for (int j = 0; j < Dim; ++j) {
      if (j > 0) out += ',';
      fmt::format_to(std::back_inserter(out), "{}", samples(j, i));
    }
    out += '\n';
  }
  return out;
}

double finite_number(const nlohmann::json& value, const std::string& where) {
  if (!value.is_number()) throw InputError(fmt::format("{} is {}, not a number", where, value.dump()));
  const double x = value.get<double>();
  if (!std::isfinite(x)) throw InputError(fmt::format("{} is not finite", where));
  return x;
}

// The calibration in the program's answer. Throws InputError saying what is wrong with it.
template <int Dim>
void read_answer(const nlohmann::json& answer, SolverSummary<Dim>& summary, const Samples<Dim>& samples) {
  if (!answer.is_object()) throw InputError(fmt::format("expected a JSON object, found {}", answer.type_name()));
  // `what` names the list in messages: "offset", or "matrix" row 2.
  const auto vector_of = [&](const nlohmann::json& value, const std::string& what) {
    if (!value.is_array() || value.size() != static_cast<std::size_t>(Dim)) {
      throw InputError(fmt::format("{} must be a list of {} numbers ({}), found {}", what, Dim,
                                   Dim == 3 ? "3-D" : "--planar", value.dump()));
    }
    Vector<Dim> v;
    for (int j = 0; j < Dim; ++j) {
      v(j) = finite_number(value[static_cast<std::size_t>(j)], fmt::format("entry {} of {}", j + 1, what));
    }
    return v;
  };
  if (!answer.contains("offset")) throw InputError("\"offset\" is missing");
  if (!answer.contains("matrix")) throw InputError("\"matrix\" (W, a list of rows) is missing");
  summary.calibration.offset = vector_of(answer["offset"], "\"offset\"");
  const nlohmann::json& matrix = answer["matrix"];
  if (!matrix.is_array() || matrix.size() != static_cast<std::size_t>(Dim)) {
    throw InputError(fmt::format("\"matrix\" must be {} rows of {} numbers, found {}", Dim, Dim, matrix.dump()));
  }
  for (int r = 0; r < Dim; ++r) {
    summary.calibration.compensation_matrix.row(r) =
        vector_of(matrix[static_cast<std::size_t>(r)], fmt::format("\"matrix\" row {}", r + 1)).transpose();
  }
  if (!(std::abs(summary.calibration.compensation_matrix.determinant()) > 0.0))
    throw InputError("\"matrix\" is singular");
  if (answer.contains("field")) {
    const double field = finite_number(answer["field"], "\"field\"");
    if (!(field > 0.0)) throw InputError(fmt::format("\"field\" must be positive, found {}", field));
    summary.calibration.field_norm = field;
  } else {
    // Without it, the radius W gives the data: the mean corrected magnitude (what Calibration::field_norm is).
    summary.calibration.field_norm = summary.calibration.apply(samples).colwise().norm().mean();
  }
  bool converged = true;
  if (answer.contains("converged")) {
    if (!answer["converged"].is_boolean())
      throw InputError(fmt::format("\"converged\" must be true or false, found {}", answer["converged"].dump()));
    converged = answer["converged"].get<bool>();
  }
  if (answer.contains("iterations")) {
    if (!is_whole_number(answer["iterations"]) || answer["iterations"].get<std::uint64_t>() > 1000000000u) {
      throw InputError(fmt::format("\"iterations\" must be a whole number, found {}", answer["iterations"].dump()));
    }
    summary.iterations = answer["iterations"].get<int>();
  }
  summary.status = converged ? SolverStatus::kConverged : SolverStatus::kNoConvergence;
  if (!converged) summary.message = "the program reported \"converged\": false";
}

}  // namespace

bool runs_external_process(const Solver& solver) { return dynamic_cast<const ExternalSolver*>(&solver) != nullptr; }

bool is_external_method(const std::string& method) {
  return std::string_view(method).substr(0, std::strlen(kExternalPrefix)) == kExternalPrefix;
}

std::string resolve_external_method(const std::string& method, const std::string& base_dir) {
  if (!is_external_method(method)) return method;
  const std::filesystem::path program(method.substr(std::strlen(kExternalPrefix)));
  if (program.empty() || program.is_absolute()) return method;
  return kExternalPrefix + (std::filesystem::path(base_dir) / program).lexically_normal().string();
}

ExternalSolver::ExternalSolver(std::string program) : program_(std::move(program)) {
  if (program_.empty()) {
    throw InputError(
        "method 'external:' names no program: give external:PATH, the path of an executable "
        "(docs/external.md)");
  }
  std::error_code error;
  const auto status = std::filesystem::status(program_, error);
  if (!std::filesystem::exists(status)) {
    throw InputError(
        fmt::format("method 'external:{}': no such file (PATH is a file's path, relative to the current "
                    "folder or, in an experiment, to the experiment's; $PATH is not searched)",
                    program_));
  }
  if (!std::filesystem::is_regular_file(status)) {
    throw InputError(fmt::format("method 'external:{}': not a regular file", program_));
  }
  if (::access(program_.c_str(), X_OK) != 0) {
    throw InputError(
        fmt::format("method 'external:{}': not executable (chmod +x it, and give a script a #! line)", program_));
  }
}

std::string ExternalSolver::description() const {
  return fmt::format("the program {}, run as an external process (docs/external.md)", program_);
}

OptionTable<ExternalOptions> ExternalOptions::table() {
  OptionTable<ExternalOptions> table;
  table.real("timeout_s", &ExternalOptions::timeout_s, 1e-3, 1e6,
             "wall-clock limit of one run of the program, seconds: beyond it the program is killed and the solve "
             "fails");
  return table;
}

std::vector<OptionSpec> external_option_specs() { return ExternalOptions::table().specs(); }

std::string ExternalSolver::float_precision_scope() const {
  return "the samples rounded to float before they are written to the program; what the program computes in is its own";
}

template <int Dim>
SolverSummary<Dim> ExternalSolver::run_program(const SolverInput<Dim>& input) const {
  SolverSummary<Dim> summary;
  summary.status = SolverStatus::kNumericalFailure;
  std::vector<std::string> arguments;
  if (input.options.field_norm) {
    arguments.push_back("--field");
    arguments.push_back(fmt::format("{}", *input.options.field_norm));
  }
  if (Dim == 2) arguments.push_back("--planar");
  SubprocessOptions process_options;
  process_options.timeout_s = typed_options<ExternalOptions>(input.values, input.options).timeout_s;
  const SubprocessResult run = run_subprocess(program_, arguments, samples_csv<Dim>(input.samples), process_options);
  summary.diagnostics.emplace_back("process_wall_time_s", run.wall_time_s);
  const std::string who = fmt::format("external program {}", program_);
  if (!run.spawn_error.empty()) {
    summary.message = fmt::format("{} could not be started: {}", who, run.spawn_error);
    return summary;
  }
  if (run.timed_out) {
    summary.message = with_stderr(
        fmt::format("{} ran longer than timeout_s = {:g} s and was killed", who, process_options.timeout_s), run);
    return summary;
  }
  if (run.stdout_overflow) {
    summary.message =
        with_stderr(fmt::format("{} wrote more than {} bytes on its stdout (one JSON object expected) and "
                                "was killed",
                                who, process_options.max_stdout_bytes),
                    run);
    return summary;
  }
  if (!run.exited) {
    summary.message =
        with_stderr(fmt::format("{} was killed by signal {} ({})", who, run.signal, ::strsignal(run.signal)), run);
    return summary;
  }
  if (run.exit_code != 0) {
    summary.message = with_stderr(fmt::format("{} exited with status {}", who, run.exit_code), run);
    return summary;
  }
  try {
    read_answer<Dim>(parse_json_text(run.standard_output, "its stdout"), summary, input.samples);
  } catch (const InputError& e) {
    summary.status = SolverStatus::kNumericalFailure;
    summary.calibration = Calibration<Dim>{};
    summary.message = with_stderr(fmt::format("{} answered with no usable calibration: {}", who, e.what()), run);
  }
  return summary;
}

SolverSummary<3> ExternalSolver::solve_spatial(const SolverInput<3>& input) const { return run_program<3>(input); }

SolverSummary<2> ExternalSolver::solve_planar(const SolverInput<2>& input) const { return run_program<2>(input); }

std::string external_protocol_summary() {
  return "a program of your own as a solver: the executable PATH (no shell, no $PATH search; in an experiment "
         "relative to its file), run once per solve:\n"
         "  stdin   the samples as CSV, header x,y,z (x,y with --planar), one row per sample, raw units\n"
         "  argv    --field F when a reference field is given, --planar for a 2-D calibration\n"
         "  stdout  one JSON object: \"offset\" [o1, o2, o3] and \"matrix\" [[w11, w12, w13], ...] (W, rows; corrected "
         "= W (raw - offset)); optional \"field\" (|W (raw - offset)|, default the mean over the samples), "
         "\"converged\" (default true), \"iterations\"\n"
         "  failure a non-zero exit, a signal, no JSON object, wrong shapes or a non-finite number: the solve fails "
         "(calibrate exit 1) with the program's stderr in the message; --opt timeout_s=S (default 60) kills it\n"
         "  time    the wall time of the process, its start-up included: reported as external_process, not "
         "comparable with the in-process solvers' times\n"
         "  details docs/external.md; an example in Python: examples/external_solver/\n";
}

template SolverSummary<3> ExternalSolver::run_program<3>(const SolverInput<3>&) const;
template SolverSummary<2> ExternalSolver::run_program<2>(const SolverInput<2>&) const;

}  // namespace magbench
