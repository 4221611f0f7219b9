// The online-calibration experiment (bench/experiments/online.json, docs/online.md): streaming estimators
// (`magbench track`'s, solvers/streaming.hpp) and batch solvers on recordings whose offset ramps, steps or
// stays, each error measured against the offset at that sample. `magbench compare` runs it when the
// experiment has a "track" list:
//
//   {"description": "...", "scenario": "../../simulate/scenarios/tumble.json", "samples": 8000, "every": 100,
//    "drifts": [{"name": "ramp", "kind": "ramp", "size": 0.4}, {"name": "step", "kind": "step", "size": 0.3,
//               "at": 0.5}, {"name": "steady", "kind": "none"}],          (size: a share of the field)
//    "track": [{"label": "als h=250", "method": "als", "half_life": 250, "drift": "none"|"ramp"}, ...],
//    "solvers": [{"method": "als"}, ...], "trials": 10, "seed": 7000}
//
// A ramp is the simulator's drift (simulate/simulator.cpp: from -size/2 to +size/2 of the field along the
// direction, default x); a step adds size times the field along the direction (default (1,1,0)/sqrt 2) to
// every sample from `at` of the recording on. Trials run in order, one seed each, the same seeds for every
// drift and estimator: the outputs are the same bytes on every run, except time.csv.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace magbench {

bool is_online_experiment(const nlohmann::json& document);

struct OnlineOutputs {
  std::string results_csv;   // drift, estimator, kind, trials, failures, final and tail offset errors
  std::string results_json;  // the same rows and the error against time
  std::string timeline_csv;  // drift, estimator, sample, offset_rms (share of the field, RMS over the trials)
  std::string summary_md;
  std::string time_csv;  // measured: ns per sample update, us per solve
};

// Throws InputError naming `source` and the problem. trials_override 0: the experiment's own.
OnlineOutputs run_online_experiment(const nlohmann::json& document, const std::string& source,
                                    const std::string& base_dir, int trials_override);

}  // namespace magbench
