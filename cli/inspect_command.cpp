// magbench inspect: the data-quality report of a recording, before any fit.
#include <fmt/format.h>
#include <fmt/ranges.h>

#include "cli/commands.hpp"
#include "cli/plot.hpp"
#include "magbench/io/atomic_file.hpp"
#include "magbench/io/json_io.hpp"
#include "magbench/models/units.hpp"
#include "magbench/quality/inspect.hpp"
#include "magbench/solvers/buffer.hpp"

namespace magbench::cli {
namespace {

nlohmann::json report_to_json(const InspectReport& r, const SampleTable& table, bool planar,
                              const ReferenceField& reference) {
  nlohmann::json findings = nlohmann::json::array();
  for (const auto& f : r.findings) findings.push_back({{"problem", f.problem}, {"advice", f.advice}});
  nlohmann::json out = {
      {"samples", r.samples},
      {"rows", table.data_rows},
      {"repeated_rows", r.repeated_rows},
      {"motion", motion_name(r.motion)},
      {"planar", planar},
      {"coverage", r.coverage},
      {"largest_gap_deg", r.largest_gap_deg},
      {"thinness", r.thinness},
      {"saturated", r.saturated},
      {"outliers", r.outliers},
      {"noise_sigma", r.noise_sigma},
      {"noise_relative", r.noise_relative},
      {"preliminary_fit", r.preliminary_method},
      {"undetermined", r.undetermined},
      {"findings", findings},
  };
  if (!r.preliminary_method.empty()) out["raw_radius"] = r.raw_radius;
  if (reference.magnitude) {
    nlohmann::json ref = {{"field", *reference.magnitude}, {"source", reference.source()}};
    if (!r.preliminary_method.empty()) ref["radius_over_field"] = r.raw_radius / *reference.magnitude;
    if (reference.site) ref["site_field"] = site_field_to_json(*reference.site);
    out["reference_field"] = ref;
  }
  // JSON has no infinity: an undetermined problem has a null condition number.
  out["condition_number"] =
      std::isfinite(r.condition_number) ? nlohmann::json(r.condition_number) : nlohmann::json(nullptr);
  if (!planar && !r.preliminary_method.empty()) {  // 3-D, with sample directions
    out["cap_half_angle_deg"] = r.cap_half_angle_deg;
    const auto& lo = r.elevation_min_deg;
    const auto& hi = r.elevation_max_deg;
    out["elevation_deg"] = {{"min", {lo(0), lo(1), lo(2)}}, {"max", {hi(0), hi(1), hi(2)}}};
    // Turned about one axis only: that axis (sensor frame) and the range of the field's angle to its plane.
    const Vector3& axis = r.rotation_axis;
    out["one_axis"] = axis.isZero()
                          ? nlohmann::json(nullptr)
                          : nlohmann::json{{"axis", {axis(0), axis(1), axis(2)}}, {"tilt_range_deg", r.tilt_range_deg}};
  }
  return out;
}

std::string report_text(const InspectReport& r, const SampleTable& table, const std::string& path, bool planar,
                        const ReferenceField& reference) {
  std::string t = fmt::format("recording: {} ({} rows, {} samples", path, table.data_rows, r.samples);
  t += r.repeated_rows > 0 ? fmt::format(" after collapsing {} repeated rows)\n", r.repeated_rows) : ")\n";
  t += fmt::format("motion: {}\n", motion_name(r.motion));
  if (!r.preliminary_method.empty()) {
    t += planar
             ? fmt::format("coverage: {:.0f} % of 36 ten-degree sectors; largest gap between headings {:.0f} degrees\n",
                           100.0 * r.coverage, r.largest_gap_deg)
             : fmt::format(
                   "coverage: {:.0f} % of 100 equal-area regions; largest empty cap {:.0f} degrees (half-angle); "
                   "every direction within {:.0f} degrees of the mean\n",
                   100.0 * r.coverage, r.largest_gap_deg, r.cap_half_angle_deg);
    t += fmt::format("preliminary fit: {}; noise about {:.3g} per axis (raw units; {:.2g} % of the field)\n",
                     r.preliminary_method, r.noise_sigma, 100.0 * r.noise_relative);
    if (reference.magnitude) {
      t += fmt::format("radius {:.4g} (raw units) over the reference field {:.4g} ({}): {:.3g}\n", r.raw_radius,
                       *reference.magnitude, reference.source(), r.raw_radius / *reference.magnitude);
    }
  }
  if (!planar) {
    t += std::isfinite(r.condition_number) ? fmt::format("condition number: {:.3g}", r.condition_number)
                                           : std::string("condition number: infinite");
    t += r.undetermined.empty() ? "\n" : fmt::format(" (undetermined: {})\n", fmt::join(r.undetermined, ", "));
  }
  t += fmt::format("outliers: {}; saturated axes: {}\n", r.outliers,
                   r.saturated.empty() ? "none" : fmt::format("{}", fmt::join(r.saturated, "; ")));
  if (r.findings.empty()) return t + "no problems found\n";
  t += fmt::format("{} problem{}:\n", r.findings.size(), r.findings.size() == 1 ? "" : "s");
  for (const auto& f : r.findings) t += fmt::format("- {}\n  -> {}\n", f.problem, f.advice);
  return t;
}

// The preliminary fit's correction of the samples (a planar report's fit is 3-D with a unit third axis).
template <int Dim>
Eigen::MatrixXd corrected_by(const Samples<Dim>& raw, const Calibration<3>& cal) {
  return cal.compensation_matrix.topLeftCorner<Dim, Dim>() * (raw.colwise() - cal.offset.head<Dim>());
}

// inspect --mcu: the same report on what a microcontroller keeps (the buffer, rounded to float).
struct McuInspection {
  Eigen::Index kept = 0;
  std::optional<InspectReport> report;
  std::string refusal;  // why the buffer cannot be inspected (e.g. it lies in a plane)
};

template <int Dim>
McuInspection inspect_mcu_buffer(const Samples<Dim>& raw, const InspectOptions& options) {
  EmbeddedSettings settings;
  settings.precision = Precision::kFloat;
  settings.buffer_samples = kMcuBufferSamples;
  settings.buffer_policy = kMcuBufferPolicy;
  McuInspection out;
  const Samples<Dim> kept = buffered_samples<Dim>(raw, settings, "").template cast<float>().template cast<double>();
  out.kept = kept.cols();
  InspectOptions buffer_options = options;
  buffer_options.repeated_rows = 0;
  try {
    if constexpr (Dim == 2) {
      out.report = inspect_planar_recording(kept, buffer_options);
    } else {
      out.report = inspect_recording(kept, buffer_options);
    }
  } catch (const InputError& e) {
    out.refusal = e.what();
  }
  return out;
}

nlohmann::json mcu_to_json(const McuInspection& mcu, Eigen::Index samples) {
  nlohmann::json out = {{"description", mcu_constraint_description()},
                        {"options", mcu_constraint_options()},
                        {"samples_kept", mcu.kept},
                        {"samples", samples}};
  if (!mcu.report) {
    out["refusal"] = mcu.refusal;
    return out;
  }
  const InspectReport& r = *mcu.report;
  nlohmann::json findings = nlohmann::json::array();
  for (const auto& f : r.findings) findings.push_back({{"problem", f.problem}, {"advice", f.advice}});
  out.update({{"coverage", r.coverage},
              {"largest_gap_deg", r.largest_gap_deg},
              {"noise_sigma", r.noise_sigma},
              {"findings", findings}});
  out["condition_number"] =
      std::isfinite(r.condition_number) ? nlohmann::json(r.condition_number) : nlohmann::json(nullptr);
  return out;
}

std::string mcu_text(const McuInspection& mcu, Eigen::Index samples, bool planar) {
  std::string t =
      fmt::format("mcu: {}\nmcu: the buffer keeps {} of {} samples", mcu_constraint_description(), mcu.kept, samples);
  if (!mcu.report) return t + fmt::format("; they cannot be calibrated: {}\n", mcu.refusal);
  const InspectReport& r = *mcu.report;
  t += fmt::format("; coverage {:.0f} %, largest {} {:.0f} degrees", 100.0 * r.coverage, planar ? "gap" : "empty cap",
                   r.largest_gap_deg);
  t += planar                              ? std::string("\n")
       : std::isfinite(r.condition_number) ? fmt::format(", condition number {:.3g}\n", r.condition_number)
                                           : std::string(", condition number infinite\n");
  if (r.findings.empty()) return t + "mcu: no problems found in the buffer\n";
  for (const auto& f : r.findings) t += fmt::format("mcu: - {}\n  -> {}\n", f.problem, f.advice);
  return t;
}

}  // namespace

int run_inspect(const InspectArgs& args) {
  const int dim = args.planar ? 2 : 3;
  // Every output is checked, and the plotting script found, before any work.
  const std::string script = args.plot_prefix.empty() ? std::string() : find_plot_script();
  std::vector<std::string> outputs =
      args.plot_prefix.empty() ? std::vector<std::string>{} : plot_outputs(args.plot_prefix);
  outputs.push_back(args.output_path);
  check_output_paths(outputs, {args.recording.input_path});
  if (!args.units.empty()) nanotesla_per_unit(args.units);
  const ReferenceField reference = reference_field(args.field, args.site, args.units, args.planar);
  const SampleTable table = read_recording(args.recording, dim);
  InspectOptions options;
  options.field_norm = reference.magnitude;
  options.field_source = reference.source();
  options.repeated_rows = args.recording.keep_repeats ? 0 : table.repeated_rows;
  const std::string& path = args.recording.input_path;
  InspectReport report;
  try {
    if (args.planar) {
      report = inspect_planar_recording(table.values, options);
    } else {
      report = inspect_recording(table.values, options);
    }
  } catch (const InputError& e) {
    throw InputError(fmt::format("{}: {}", path, e.what()));
  }
  if (args.planar) {
    if (std::optional<Finding> finding = planarity_finding(args.recording))
      report.findings.push_back(std::move(*finding));
  }
  std::optional<McuInspection> mcu;
  if (args.mcu)
    mcu = args.planar ? inspect_mcu_buffer<2>(table.values, options) : inspect_mcu_buffer<3>(table.values, options);
  OutputSet files;
  if (args.json) {
    nlohmann::json json = report_to_json(report, table, args.planar, reference);
    if (mcu) json["mcu"] = mcu_to_json(*mcu, report.samples);
    files.add(args.output_path, json.dump(2) + "\n");
  } else {
    files.add(args.output_path, report_text(report, table, path, args.planar, reference) +
                                    (mcu ? mcu_text(*mcu, report.samples, args.planar) : ""));
  }
  if (!args.plot_prefix.empty()) {
    if (report.preliminary_method.empty())
      throw InputError(fmt::format("{}: --plot: no fit to plot (planar data: add --planar)", path));
    add_plot(files, args.plot_prefix, table.values,
             args.planar ? corrected_by<2>(table.values, report.preliminary)
                         : corrected_by<3>(table.values, report.preliminary));
    files.prepare();
    draw_plot(files, script, "inspect", args.plot_prefix, {fmt::format("{}", report.preliminary.field_norm)});
  }
  files.commit();
  return 0;
}

}  // namespace magbench::cli
