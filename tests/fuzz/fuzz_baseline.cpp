// libFuzzer target of `magbench check BASELINE`'s reading of the baseline: its settings, figures and time
// ratios compared with a fixed rerun (two rows of results/baseline.json's form, two time ratios and a thread
// speed-up), so that no experiment runs.
#include <cstddef>
#include <cstdint>

#include "magbench/compare/check.hpp"
#include "magbench/io/json_io.hpp"
#include "tests/fuzz/fuzz_support.hpp"

namespace {

const nlohmann::json& rerun_rows() {
  static const nlohmann::json rows = nlohmann::json::parse(R"([
    {"cell": {"noise.sigma": 0.25}, "solver": "sphere", "failures": 0.0, "heading_p95_deg": 3.7, "heading_rms_deg": 3.7,
     "magnitude_over_bound": 55.1, "magnitude_p95": 2.38, "magnitude_rms": 2.36, "median_iterations": 1.0,
     "offset_over_bound": 8.4, "offset_p95": 0.53, "offset_rms": 0.37, "residual_rms": 2.32, "shape_over_bound": 76.2,
     "shape_p95": 0.15, "shape_rms": 0.15, "trials": 5.0},
    {"cell": {"noise.sigma": 0.25}, "solver": "ml", "failures": 0.0, "heading_p95_deg": 0.02, "heading_rms_deg": 0.01,
     "magnitude_over_bound": 0.72, "magnitude_p95": 0.03, "magnitude_rms": 0.02, "median_iterations": 6.0,
     "offset_over_bound": null, "offset_p95": 0.05, "offset_rms": 0.04, "residual_rms": 0.25, "shape_over_bound": 1.01,
     "shape_p95": 0.001, "shape_rms": 0.001, "trials": 5.0}])");
  return rows;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(magbench::fuzz::text_of(data, size));
  static const nlohmann::json timings = {
      {"time_ratios", {{"sphere", 1.5}, {"ml", 40.0}}},
      {"small_time_ratios", {{"100", {{"sphere", 5.0}}}, {"1000", {{"sphere", 1.4}}}}},
      {"cores", 2},
      {"thread_speedups", {{"sphere", 1.8}}}};
  magbench::fuzz::accept_or_refuse([&] {
    // As `check` reads it: the document's types first (with their places), then the comparison.
    const magbench::JsonDocument document = magbench::parse_json_document(text, "fuzz.json");
    magbench::validate_baseline(document, true);
    magbench::compare_with_baseline(document.value, "fuzz.json", rerun_rows(), &timings);
  });
  return 0;
}
