// Registers a solver of its own, "minmax" (the hard-iron estimate many hobby sketches ship: the centre of
// each axis' range, and each axis scaled to the same half-range), finds it through the registry, calibrates
// with it and ranks it against MagBench's solvers on simulated recordings with the library's comparison
// (what `magbench compare` runs). Exit 0 when all of that works and the numbers are what they must be.
#include <cstdio>
#include <memory>
#include <stdexcept>

#include "magbench/compare/experiment.hpp"
#include "magbench/simulate/simulator.hpp"
#include "magbench/solvers/registry.hpp"

namespace {

class MinMaxSolver final : public magbench::Solver {
 public:
  std::string name() const override { return "minmax"; }
  std::string description() const override {
    return "centre of each axis' range; each axis scaled to the mean half-range";
  }
  std::vector<magbench::FitKind> fit_kinds() const override { return {magbench::FitKind::kDiagonal}; }

 protected:
  // Solver::solve has checked the samples and options; this returns W, the offset and |W (y - o)|.
  magbench::SolverSummary<3> solve_spatial(const magbench::SolverInput<3>& input) const override {
    const magbench::Vector3 low = input.samples.rowwise().minCoeff(), high = input.samples.rowwise().maxCoeff();
    const magbench::Vector3 half_range = 0.5 * (high - low);
    magbench::SolverSummary<3> summary;
    summary.status = magbench::SolverStatus::kConverged;
    summary.iterations = 1;
    summary.calibration.offset = 0.5 * (high + low);
    summary.calibration.compensation_matrix = half_range.cwiseInverse().asDiagonal();
    summary.calibration.field_norm = 1.0;  // W maps each axis' range to [-1, 1]
    return summary;
  }
};

}  // namespace

int main() {
  // Registration first, before any thread uses the registry (solvers/registry.hpp).
  magbench::register_solver(std::make_unique<MinMaxSolver>());
  try {
    magbench::register_solver(std::make_unique<MinMaxSolver>());
    std::puts("a second 'minmax' was accepted");
    return 1;
  } catch (const std::invalid_argument& e) {
    std::printf("refused as documented: %s\n", e.what());
  }

  // Found by name like the built-in ones.
  const nlohmann::json scenario = {
      {"sensor", {{"hard_iron", {10.0, -5.0, 3.0}}}}, {"noise", {{"sigma", 0.0}}}, {"sampling", {{"samples", 2000}}}};
  const magbench::Recording recording = magbench::simulate(magbench::scenario_from_json(scenario, "example"));
  magbench::SolverOptions options;
  options.field_norm = recording.truth.field_norm();
  const auto summary = magbench::find_solver("minmax").solve(recording.raw, options);
  const double offset_error = (summary.calibration.offset - recording.truth.offset).norm();
  std::printf("minmax: %s, offset error %.3g\n", summary.BriefReport().c_str(), offset_error);
  if (!summary.converged() || !(offset_error < 0.05 * recording.truth.field_norm())) return 1;

  // Ranked beside the built-in solvers by the comparison `magbench compare` runs.
  const nlohmann::json experiment = {
      {"description", "a registered solver beside two of MagBench's"},
      {"scenario",
       {{"sensor", {{"hard_iron", {10.0, -5.0, 3.0}}, {"scale_factors", {1.1, 0.9, 1.0}}}},
        {"noise", {{"sigma", 0.05}}},
        {"sampling", {{"samples", 500}}}}},
      {"solvers", {{{"method", "minmax"}}, {{"method", "sphere"}}, {{"method", "als"}}}},
      {"trials", 4}};
  const magbench::Experiment e = magbench::experiment_from_json(experiment, "example.json", ".");
  magbench::ComparisonOptions comparison;
  comparison.threads = 1;
  const std::vector<magbench::ComparisonRow> rows = magbench::run_comparison(e, comparison);
  std::fputs(magbench::comparison_markdown(e.name, e.description, rows).c_str(), stdout);
  if (rows.size() != 3 || rows[0].solver != "minmax" || rows[0].failures != 0) return 1;
  // Scale factors of 10 % that minmax fits per axis and sphere does not: minmax's shape error is the smaller.
  return rows[0].shape_rms < rows[1].shape_rms ? 0 : 1;
}
