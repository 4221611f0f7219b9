// The regression gate (compare/check.cpp): a fresh baseline passes, a figure made worse or a solver made
// slower fails naming what moved, and the committed baseline holds.
#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <gtest/gtest.h>

#include "magbench/compare/check.hpp"
#include "test_support.hpp"

namespace magbench {
namespace {

using nlohmann::json;
using testing::experiment_doc;

json read_json_file_for_test(const std::string& path) { return json::parse(testing::read_text(path)); }

// The gate: a fresh baseline passes; a solver made worse (its baseline figure better than what the code now
// gives) or slower (its baseline time ratio a tenth of today's) fails, naming what moved.
TEST(Check, PassesOnItsOwnBaselineAndNamesWhatGotWorse) {
  testing::ScratchDir dir;
  json experiment = experiment_doc(0.25, 2);
  experiment["solvers"] = {{{"method", "als"}}, {{"method", "ceres"}}};
  testing::write_text(dir / "gate.json", experiment.dump());
  const json settings = {{"experiment", "gate.json"}, {"trials", 2}, {"time_samples", 2000}, {"time_repetitions", 3}};
  const json baseline = make_baseline(settings, "baseline.json", dir.path().string());
  ASSERT_EQ(baseline["figures"].size(), 4u);
  const CheckReport same = check_baseline(baseline, "baseline.json", dir.path().string(), false);
  EXPECT_TRUE(same.passed());
  // The note counts the figures the rows carry (everything but the cell and the solver's label), not a literal.
  std::size_t figures = 0;
  for (const json& row : baseline["figures"]) figures += row.size() - 2;
  EXPECT_EQ(figures, 4u * 15u);
  ASSERT_FALSE(same.notes.empty());
  EXPECT_EQ(same.notes[0].rfind(fmt::format("{} figures of 4 rows", figures), 0), 0u) << same.notes[0];

  // A figure the code no longer gives as a number (null: e.g. a bound that became infinite) is a change.
  json gone = baseline;
  gone["figures"][2]["residual_rms"] = nullptr;
  const CheckReport vanished = check_baseline(gone, "baseline.json", dir.path().string(), false);
  ASSERT_EQ(vanished.accuracy_changes.size(), 1u);
  EXPECT_NE(vanished.accuracy_changes[0].find("residual_rms"), std::string::npos) << vanished.accuracy_changes[0];

  json worse = baseline;
  worse["figures"][1]["offset_rms"] = 0.9 * worse["figures"][1]["offset_rms"].get<double>();
  const CheckReport accuracy = check_baseline(worse, "baseline.json", dir.path().string(), false);
  ASSERT_EQ(accuracy.accuracy_changes.size(), 1u);
  EXPECT_NE(accuracy.accuracy_changes[0].find("ceres offset_rms"), std::string::npos) << accuracy.accuracy_changes[0];

  json slower = baseline;
  slower["time_ratios"]["als"] = 0.1 * slower["time_ratios"]["als"].get<double>();
  const CheckReport timing = check_baseline(slower, "baseline.json", dir.path().string(), true);
  EXPECT_TRUE(timing.accuracy_changes.empty());
  ASSERT_FALSE(timing.slowdowns.empty());
  EXPECT_NE(timing.slowdowns[0].find("als"), std::string::npos) << timing.slowdowns[0];

  // The fixed cost is gated apart at N = 100 and 1000: a solver made slower there alone fails, naming the size.
  ASSERT_TRUE(baseline.contains("small_time_ratios"));
  for (const char* samples : {"100", "1000"}) {
    ASSERT_TRUE(baseline["small_time_ratios"].contains(samples)) << samples;
    EXPECT_GT(baseline["small_time_ratios"][samples].value("als", 0.0), 0.0) << samples;
  }
  json slower_small = baseline;
  slower_small["small_time_ratios"]["100"]["als"] = 0.1 * slower_small["small_time_ratios"]["100"]["als"].get<double>();
  const CheckReport small = check_baseline(slower_small, "baseline.json", dir.path().string(), true);
  // Other ratios of these few repetitions may move too (noise): the doctored one must be among the slowdowns.
  const bool named = std::any_of(small.slowdowns.begin(), small.slowdowns.end(), [](const std::string& line) {
    return line.rfind("als: ", 0) == 0 && line.find("at N = 100,") != std::string::npos;
  });
  EXPECT_TRUE(named) << fmt::format("{}", fmt::join(small.slowdowns, "\n"));
}

// The committed baseline's figures hold for this build (its time ratios are checked by .ci/run on the
// Release build, for which they were measured).
TEST(Check, TheCommittedBaselineHolds) {
  const std::string path = std::string(MAGBENCH_SOURCE_DIR) + "/results/baseline.json";
  const CheckReport report =
      check_baseline(read_json_file_for_test(path), path, std::string(MAGBENCH_SOURCE_DIR) + "/results", false);
  for (const auto& line : report.accuracy_changes) ADD_FAILURE() << line;
}

}  // namespace
}  // namespace magbench
