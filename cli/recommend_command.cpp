// magbench recommend: which solver to ship for this recording, and why.
#include <fmt/format.h>

#include <nlohmann/json.hpp>

#include <iostream>

#include "cli/commands.hpp"
#include "quality/recommend.hpp"

namespace magbench::cli {

int run_recommend(const RecommendArgs& args) {
  const SampleTable table = read_recording(args.recording, 3);
  RecommendOptions options;
  options.field_norm = args.field;
  options.budget_us = args.budget_us;
  options.trials = args.trials;
  InspectOptions inspect;
  inspect.field_norm = args.field;
  inspect.repeated_rows = args.recording.keep_repeats ? 0 : table.repeated_rows;
  const std::string& path = args.recording.input_path;
  Recommendation rec;
  try {
    rec = recommend_solver(table.values, options, inspect);
  } catch (const InputError& e) {
    throw InputError(fmt::format("{}: {}", path, e.what()));
  }
  if (args.json) {
    nlohmann::json ranked = nlohmann::json::array();
    for (const auto& s : rec.ranked) {
      nlohmann::json row = {{"method", s.method}, {"converged", s.converged}};
      if (!s.converged) {
        row["failure"] = s.failure;
      } else {
        row.update({{"fit_spread", s.fit_spread},
                    {"held_out_spread", s.held_out_spread},
                    {"time_us", s.time_us},
                    {"within_budget", s.within_budget},
                    {"simulated_failures", s.simulated_failures},
                    {"offset_rms", s.offset_rms},
                    {"shape_rms", s.shape_rms},
                    {"heading_rms_deg", s.heading_rms_deg}});
      }
      ranked.push_back(row);
    }
    const nlohmann::json out = {{"recommended", rec.recommended.empty() ? nlohmann::json(nullptr) : nlohmann::json(rec.recommended)},
                                {"reason", rec.reason},
                                {"motion", motion_name(rec.quality.motion)},
                                {"noise_sigma", rec.quality.noise_sigma},
                                {"condition_number", rec.quality.condition_number},
                                {"trials", args.trials},
                                {"ranked", ranked}};
    // Nothing on stdout (or -o) without a recommendation: the failure goes to stderr with the exit code.
    if (rec.recommended.empty()) {
      std::cerr << fmt::format("magbench recommend: {}: no recommendation: {}\n", path, rec.reason);
      return kExitSolverFailed;
    }
    emit(args.output_path, out.dump(2) + "\n");
    return 0;
  }
  std::string t = fmt::format("recording: {} ({} samples, {}; noise about {:.3g} per axis; condition number {:.3g})\n", path,
                              rec.quality.samples, motion_name(rec.quality.motion), rec.quality.noise_sigma,
                              rec.quality.condition_number);
  for (const auto& f : rec.quality.findings) t += fmt::format("data: {} -> {}\n", f.problem, f.advice);
  t += fmt::format("simulated: {} recordings per solver with these directions and noise, truth = the robust fit\n\n",
                   args.trials);
  t += fmt::format("{:<4} {:<10} {:>12} {:>12} {:>10} {:>12} {:>11} {:>10} {:>9}\n", "rank", "method", "fit spread %",
                   "held-out %", "time us", "offset rms", "shape rms", "heading", "failures");
  int rank = 0;
  for (const auto& s : rec.ranked) {
    if (!s.converged) {
      t += fmt::format("{:<4} {:<10} did not converge: {}\n", "-", s.method, s.failure);
      continue;
    }
    t += fmt::format("{:<4} {:<10} {:>12.4f} {:>12.4f} {:>10.0f}{} {:>12.4g} {:>11.3g} {:>9.3f}° {:>9}\n", ++rank, s.method,
                     100.0 * s.fit_spread, 100.0 * s.held_out_spread, s.time_us, s.within_budget ? " " : "!",
                     s.offset_rms, s.shape_rms, s.heading_rms_deg, s.simulated_failures);
  }
  if (args.budget_us) t += fmt::format("(! over the budget of {} us)\n", *args.budget_us);
  t += rec.recommended.empty() ? fmt::format("\nno recommendation: {}\n", rec.reason)
                               : fmt::format("\nrecommended: {}\n", rec.reason);
  if (rec.recommended.empty()) {
    std::cerr << t;
    return kExitSolverFailed;
  }
  emit(args.output_path, t);
  return 0;
}

}  // namespace magbench::cli
