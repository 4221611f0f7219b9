// magbench recommend: which solver to ship for this recording, why, and the command that calibrates with it.
#include <fmt/format.h>
#include <fmt/ranges.h>

#include <nlohmann/json.hpp>

#include <iostream>

#include "cli/commands.hpp"
#include "magbench/io/atomic_file.hpp"
#include "magbench/models/units.hpp"
#include "magbench/quality/recommend.hpp"
#include "magbench/solvers/buffer.hpp"
#include "magbench/solvers/external.hpp"
#include "magbench/solvers/registry.hpp"

namespace magbench::cli {
namespace {

// One word for a POSIX shell: as it is when it holds only safe characters, else in single quotes.
std::string shell_word(const std::string& word) {
  const bool safe = !word.empty() && word.find_first_not_of(
                                         "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz"
                                         "0123456789_./=,:+-@%") == std::string::npos;
  if (safe) return word;
  std::string quoted = "'";
  for (const char c : word) quoted += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return quoted + "'";
}

// The date of --site's field (today when --date is not given).
CalendarDate site_date(const RecommendArgs& args) {
  return args.site.date.empty() ? today_utc() : parse_iso_date(args.site.date, "--date");
}

// The calibrate command for the recommended solver, with the recording read the same way.
std::string calibrate_command(const Recommendation& rec, const RecommendArgs& args) {
  std::string command = "magbench calibrate";
  if (args.planar) command += " --planar";
  command += " --method " + shell_word(rec.recommended);
  for (const auto& o : rec.recommended_options) command += " --opt " + shell_word(o);
  if (args.mcu) {
    for (const auto& o : mcu_constraint_options()) command += " --opt " + shell_word(o);
  }
  if (args.field) command += fmt::format(" --field {}", *args.field);
  if (!args.site.site.empty()) {  // the resolved date, so that the command gives the same field tomorrow
    command += " --site=" + shell_word(args.site.site) + " --date " + iso_date(site_date(args));
    if (!args.site.model.empty()) command += " --model " + shell_word(args.site.model);
  }
  if (!args.units.empty()) command += " --units " + shell_word(args.units);
  if (!args.recording.columns.empty())
    command += " --columns " + shell_word(fmt::format("{}", fmt::join(args.recording.columns, ",")));
  if (args.recording.scale != 1.0) command += fmt::format(" --scale {}", args.recording.scale);
  if (args.recording.keep_repeats) command += " --keep-repeats";
  const std::string& path = args.recording.input_path;
  // A file whose name starts with '-' (other than "-", standard input) after "--", so that it is not a flag.
  return command + " " + (path.size() > 1 && path[0] == '-' ? "-- " : "") + shell_word(path);
}

const SolverScore* score_of(const Recommendation& rec, const std::string& method) {
  for (const auto& s : rec.ranked) {
    if (s.method == method && s.options.empty()) return &s;
  }
  return nullptr;
}

// What the firmware named by --firmware gets on this recording, against the recommended solver.
nlohmann::json firmware_json(const Recommendation& rec, const RecommendArgs& args) {
  const SolverScore* fw = score_of(rec, args.firmware);
  const SolverScore* best = nullptr;
  for (const auto& s : rec.ranked) {
    if (!rec.recommended.empty() && s.method == rec.recommended && s.options == rec.recommended_options) best = &s;
  }
  nlohmann::json out = {{"method", args.firmware}, {"converged", fw != nullptr && fw->converged}};
  if (fw == nullptr || !fw->converged) {
    out["failure"] = fw == nullptr ? std::string("not ranked") : fw->failure;
    return out;
  }
  out.update({{"held_out_spread", fw->held_out_spread},
              {"heading_rms_deg", fw->heading_rms_deg},
              {"offset_rms", fw->offset_rms},
              {"simulated_failures", fw->simulated_failures}});
  if (best != nullptr && best->converged) {
    out["held_out_ratio"] = best->held_out_spread > 0.0 ? nlohmann::json(fw->held_out_spread / best->held_out_spread)
                                                        : nlohmann::json(nullptr);
    out["heading_ratio"] = best->heading_rms_deg > 0.0 ? nlohmann::json(fw->heading_rms_deg / best->heading_rms_deg)
                                                       : nlohmann::json(nullptr);
  }
  return out;
}

std::string firmware_text(const Recommendation& rec, const RecommendArgs& args) {
  const nlohmann::json f = firmware_json(rec, args);
  if (!f["converged"].get<bool>()) {
    return fmt::format("firmware: {} fails on this recording: {}\n", args.firmware, f["failure"].get<std::string>());
  }
  std::string t =
      fmt::format("firmware: {} gets a held-out spread of {:.4f} % and a simulated heading error of {:.3f}° RMS",
                  args.firmware, 100.0 * f["held_out_spread"].get<double>(), f["heading_rms_deg"].get<double>());
  if (f.contains("heading_ratio") && !f["heading_ratio"].is_null() && !f["held_out_ratio"].is_null()) {
    t += fmt::format(": {:.3g}x the held-out spread and {:.3g}x the heading error of the recommended {}",
                     f["held_out_ratio"].get<double>(), f["heading_ratio"].get<double>(), rec.recommended);
  }
  return t + "\n";
}

nlohmann::json to_json(const Recommendation& rec, const RecommendArgs& args) {
  nlohmann::json ranked = nlohmann::json::array();
  for (const auto& s : rec.ranked) {
    nlohmann::json row = {
        {"method", s.method}, {"options", s.options}, {"label", s.label()}, {"converged", s.converged}};
    // An external program's time_us is its process's wall time, start-up included (docs/external.md).
    row["timing"] = runs_external_process(find_solver(s.method)) ? "external_process" : "in_process";
    if (!s.converged) {
      row["failure"] = s.failure;
    } else {
      // The flat simulated keys stay for existing scripts; "simulated" groups them under their name.
      row.update({{"fit_spread", s.fit_spread},
                  {"held_out_spread", s.held_out_spread},
                  {"fits_recording", s.fits_recording},
                  {"time_us", s.time_us},
                  {"within_budget", s.within_budget},
                  {"simulated_failures", s.simulated_failures},
                  {"offset_rms", s.offset_rms},
                  {"shape_rms", s.shape_rms},
                  {"heading_rms_deg", s.heading_rms_deg},
                  {"simulated",
                   {{"trials", args.trials},
                    {"failures", s.simulated_failures},
                    {"offset_rms", s.offset_rms},
                    {"shape_rms", s.shape_rms},
                    {"heading_rms_deg", s.heading_rms_deg}}}});
    }
    if (args.mcu) {
      const auto memory = find_solver(s.method).working_memory(kMcuBufferSamples, Precision::kFloat);
      row["ram_bytes"] = memory ? nlohmann::json(memory->total()) : nlohmann::json(nullptr);
    }
    ranked.push_back(row);
  }
  nlohmann::json findings = nlohmann::json::array();
  for (const auto& f : rec.quality.findings) findings.push_back({{"problem", f.problem}, {"advice", f.advice}});
  const bool none = rec.recommended.empty();
  nlohmann::json out = {{"recommended", none ? nlohmann::json(nullptr) : nlohmann::json(rec.recommended)},
                        {"recommended_options", rec.recommended_options},
                        {"command", none ? nlohmann::json(nullptr) : nlohmann::json(calibrate_command(rec, args))},
                        {"reason", rec.reason},
                        {"rule", kRankingRule},
                        {"planar", rec.planar},
                        {"motion", motion_name(rec.quality.motion)},
                        {"noise_sigma", rec.quality.noise_sigma},
                        {"noise_relative", rec.quality.noise_relative},
                        {"outliers", rec.quality.outliers},
                        {"held_out_excludes_outliers", rec.held_out_excludes_outliers},
                        {"findings", findings},
                        {"trials", args.trials},
                        {"ranked", ranked}};
  // JSON has no infinity (planar recordings have no 3-D conditioning).
  if (!args.firmware.empty()) out["firmware"] = firmware_json(rec, args);
  if (!args.units.empty()) out["units"] = args.units;
  if (args.mcu) {
    out["mcu"] = {{"precision", "float"},
                  {"buffer", kMcuBufferSamples},
                  {"buffer_policy", kMcuBufferPolicy},
                  {"options", mcu_constraint_options()},
                  {"description", mcu_constraint_description()}};
  }
  const double condition = rec.quality.condition_number;
  out["condition_number"] = std::isfinite(condition) ? nlohmann::json(condition) : nlohmann::json(nullptr);
  return out;
}

std::string to_text(const Recommendation& rec, const RecommendArgs& args) {
  const InspectReport& q = rec.quality;
  std::string t = fmt::format("recording: {} ({} samples, {}{}; noise about {:.3g} per axis, {:.2g} % of the field",
                              args.recording.input_path, q.samples, rec.planar ? "2-D, " : "", motion_name(q.motion),
                              q.noise_sigma, 100.0 * q.noise_relative);
  t += rec.planar ? ")\n" : fmt::format("; condition number {:.3g})\n", q.condition_number);
  for (const auto& f : q.findings) t += fmt::format("data: {} -> {}\n", f.problem, f.advice);
  t += fmt::format(
      "recording columns: {}-fold cross-validated spread of |corrected| over the field{}; time per calibration\n",
      RecommendOptions{}.folds, rec.held_out_excludes_outliers ? " (held-out: the outliers left out)" : "");
  t += fmt::format(
      "simulated columns (sim): {} recordings per solver with these directions, noise{}; truth = the robust fit\n",
      args.trials, q.outliers > 0 ? " and outliers" : "");
  if (args.mcu) {
    t += fmt::format("constraints (--mcu): every solver, fold and simulated recording under {}\n",
                     mcu_constraint_description());
  }
  t += fmt::format("rule: {}\n\n", kRankingRule);
  t += fmt::format("{:<4} {:<18} {:>12} {:>12} {:>10} {:>14} {:>13} {:>12} {:>10}\n", "rank", "method", "fit spread %",
                   "held-out %", "time us", "sim offset rms", "sim shape rms", "sim heading", "sim fails");
  int rank = 0;
  for (const auto& s : rec.ranked) {
    if (!s.converged) {
      t += fmt::format("{:<4} {:<18} did not converge: {}\n", "-", s.label(), s.failure);
      continue;
    }
    t +=
        fmt::format("{:<4} {:<18} {:>12.4f} {:>11.4f}{} {:>10.0f}{} {:>14.4g} {:>13.3g} {:>11.3f}° {:>10}\n", ++rank,
                    s.label(), 100.0 * s.fit_spread, 100.0 * s.held_out_spread, s.fits_recording ? " " : "*", s.time_us,
                    s.within_budget ? " " : "!", s.offset_rms, s.shape_rms, s.heading_rms_deg, s.simulated_failures);
  }
  t += "(* held-out spread more than 5 % above the best: fits the recording worse)\n";
  for (const auto& s : rec.ranked) {
    if (s.options.empty() && runs_external_process(find_solver(s.method))) {
      t += fmt::format(
          "({}: its time is the wall time of an external process, start-up included; not comparable with "
          "the in-process solvers' times)\n",
          s.method);
    }
  }
  if (args.mcu) {
    std::string ram;
    for (const auto& s : rec.ranked) {
      if (!s.options.empty()) continue;  // a variant's RAM is its method's
      const auto memory = find_solver(s.method).working_memory(kMcuBufferSamples, Precision::kFloat);
      ram += fmt::format("{}{} {}", ram.empty() ? "" : ", ", s.method,
                         memory ? fmt::format("{} B", memory->total()) : "?");
    }
    t += fmt::format("RAM at buffer {} (float; `magbench methods --verbose`): {}\n", kMcuBufferSamples, ram);
  }
  if (args.budget_us) t += fmt::format("(! over the budget of {} us)\n", *args.budget_us);
  if (rec.recommended.empty()) return t + fmt::format("\nno recommendation: {}\n", rec.reason);
  t += fmt::format("\nrecommended: {}\nnext: {}\n", rec.reason, calibrate_command(rec, args));
  return args.firmware.empty() ? t : t + firmware_text(rec, args);
}

}  // namespace

int run_recommend(const RecommendArgs& args) {
  check_output_paths({args.output_path}, {args.recording.input_path});
  if (!args.units.empty()) nanotesla_per_unit(args.units);
  for (const std::string& method : args.also) find_solver(method);  // before reading the recording
  if (!args.firmware.empty()) {
    if (find_solver(args.firmware).working_units() == nullptr) {
      throw InputError(
          fmt::format("--firmware '{}': expected a firmware emulation (a method that works in a firmware's "
                      "units, `magbench methods --verbose`)",
                      args.firmware));
    }
    if (args.units.empty())
      throw InputError(fmt::format("--firmware {} needs the data's units (--units nT, uT, mG or G)", args.firmware));
    if (args.planar)
      throw InputError("--firmware compares 3-D calibrations: the firmware calibrators have no 2-D form");
  }
  const ReferenceField reference = reference_field(args.field, args.site, args.units, args.planar);
  const SampleTable table = read_recording(args.recording, args.planar ? 2 : 3);
  RecommendOptions options;
  options.field_norm = reference.magnitude;
  options.budget_us = args.budget_us;
  options.trials = args.trials;
  options.data_units = args.units;
  if (args.mcu) options.constraint_options = mcu_constraint_options();
  for (const std::string& method : args.also) {
    const Solver& solver = find_solver(method);  // refused here (exit 2) when it names nothing runnable
    if (args.planar ? !solver.supports_planar() : !solver.supports_spatial()) {
      throw InputError(
          fmt::format("--also {}: the method has no {} version", method, args.planar ? "planar (2-D)" : "3-D"));
    }
    options.also_methods.push_back(method);
  }
  InspectOptions inspect;
  inspect.field_norm = reference.magnitude;
  inspect.field_source = reference.source();
  inspect.repeated_rows = args.recording.keep_repeats ? 0 : table.repeated_rows;
  Recommendation rec;
  try {
    rec = args.planar ? recommend_planar_solver(table.values, options, inspect)
                      : recommend_solver(table.values, options, inspect);
  } catch (const InputError& e) {
    throw InputError(fmt::format("{}: {}", args.recording.input_path, e.what()));
  }
  if (rec.recommended.empty()) {
    // Nothing on stdout when the exit code is not 0: the ranking goes to stderr with the reason.
    std::fputs(to_text(rec, args).c_str(), stderr);
    return kExitSolverFailed;
  }
  emit(args.output_path, args.json ? to_json(rec, args).dump(2) + "\n" : to_text(rec, args));
  return 0;
}

}  // namespace magbench::cli
