// calibrate [method] [recording.csv]: calibrates the x,y,z columns of a recording (or, without one, a
// simulated tumble with soft and hard iron and noise) with a registered solver, prints its reports and the
// calibration, corrected = W (raw - offset). Exit 0 when the fit converged.
#include <iostream>
#include <string>

#include "magbench/magbench.hpp"

int main(int argc, char** argv) {
  const std::string method = argc > 1 ? argv[1] : "als";
  magbench::Samples<3> raw;
  if (argc > 2) {
    raw = magbench::read_samples(argv[2], magbench::ReadOptions{.columns = {"x", "y", "z"}}).values;
  } else {
    const nlohmann::json scenario = {
        {"sensor",
         {{"hard_iron", {12.0, -7.0, 4.0}}, {"soft_iron", {{0.1, 0.05, 0.0}, {0.05, -0.1, 0.0}, {0.0, 0.0, 0.0}}}}},
        {"noise", {{"sigma", 0.05}}},
        {"sampling", {{"samples", 500}}}};
    raw = magbench::simulate(magbench::scenario_from_json(scenario, "example")).raw;
  }
  magbench::SolverOptions options;  // W in the symmetric canonical form, scaled to unit determinant
  const magbench::SolverSummary<3> summary = magbench::find_solver(method).solve(raw, options);
  std::cout << summary.BriefReport() << "\n" << summary.FullReport();
  std::cout << "offset\n"
            << summary.calibration.offset.transpose() << "\nW\n"
            << summary.calibration.compensation_matrix << "\n";
  return summary.converged() ? 0 : 1;
}
