// Links the installed library through the umbrella header alone (the internals are not installed) and
// calibrates: exit 0 when the sphere fit recovers the hard iron.
#include <cstdio>

#include "magbench/magbench.hpp"

int main() {
  const nlohmann::json scenario = {{"sensor", {{"hard_iron", {10.0, -5.0, 3.0}}}}, {"sampling", {{"samples", 200}}}};
  const magbench::Recording recording = magbench::simulate(magbench::scenario_from_json(scenario, "consumer"));
  const auto summary = magbench::find_solver("sphere").solve(recording.raw, magbench::SolverOptions{});
  const double error = (summary.calibration.offset - recording.truth.offset).norm();
  std::printf("offset error %g\n", error);
  return summary.converged() && error < 1e-9 ? 0 : 1;
}
