// The regression gate (compare/check.cpp): a fresh baseline passes, a figure made worse, a solver made slower or
// a single-pass solver that lost its thread speed-up fails naming what moved, and the committed baseline holds.
#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <gtest/gtest.h>
#include <thread>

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
  // thread_samples: 3 chunks of the moment pass, enough for two threads to share, cheap to time.
  const json settings = {{"experiment", "gate.json"},
                         {"trials", 2},
                         {"time_samples", 2000},
                         {"time_repetitions", 3},
                         {"thread_samples", 20000}};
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
  // The thread speed-up of every single-pass solver (and of no refinement), measured where two cores exist: a
  // baseline speed-up far above what two threads can give (10x today's) fails, naming the solver.
  const bool two_cores = std::thread::hardware_concurrency() >= 2;
  if (two_cores) {
    ASSERT_TRUE(baseline.contains("thread_speedups"));
    EXPECT_EQ(baseline.value("thread_samples", 0), 20000);
    for (const char* solver : {"sphere", "merayo", "ellipsoid", "als", "iterative", "twostep"}) {
      EXPECT_GT(baseline["thread_speedups"].value(solver, 0.0), 0.0) << solver;
    }
    EXPECT_FALSE(baseline["thread_speedups"].contains("ceres"));
    slower_small["thread_speedups"]["als"] = 10.0 * slower_small["thread_speedups"]["als"].get<double>();
  }
  const CheckReport small = check_baseline(slower_small, "baseline.json", dir.path().string(), true);
  // Other ratios of these few repetitions may move too (noise): the doctored one must be among the slowdowns.
  const bool named = std::any_of(small.slowdowns.begin(), small.slowdowns.end(), [](const std::string& line) {
    return line.rfind("als: ", 0) == 0 && line.find("at N = 100,") != std::string::npos;
  });
  EXPECT_TRUE(named) << fmt::format("{}", fmt::join(small.slowdowns, "\n"));
  if (two_cores) {
    const bool named_threads = std::any_of(small.slowdowns.begin(), small.slowdowns.end(), [](const std::string& line) {
      return line.rfind("als: ", 0) == 0 && line.find("on 2 threads than on one at N = 20000") != std::string::npos;
    });
    EXPECT_TRUE(named_threads) << fmt::format("{}", fmt::join(small.slowdowns, "\n"));
    EXPECT_TRUE(std::any_of(small.notes.begin(), small.notes.end(), [](const std::string& line) {
      return line.find("6 thread speed-ups (2 threads over one, N = 20000)") != std::string::npos;
    })) << fmt::format("{}", fmt::join(small.notes, "\n"));
  }
}

// Measured on a machine of one core (timings without "thread_speedups"), the baseline's speed-ups are not gated,
// and the report says so; with them, a speed-up within max_slowdown of the baseline passes and one below fails.
TEST(Check, ThreadSpeedupsAreGatedOnlyWhereTwoCoresMeasuredThem) {
  const json baseline = {{"experiment", "gate.json"},
                         {"max_slowdown", 1.5},
                         {"figures", json::array()},
                         {"time_ratios", json::object()},
                         {"thread_speedups", {{"als", 1.8}, {"sphere", 1.9}}}};
  const json rows = json::array();
  const json one_core = {{"time_ratios", json::object()}, {"cores", 1}};
  const CheckReport skipped = compare_with_baseline(baseline, "baseline.json", rows, &one_core);
  EXPECT_TRUE(skipped.passed());
  EXPECT_TRUE(std::any_of(skipped.notes.begin(), skipped.notes.end(), [](const std::string& line) {
    return line.find("thread speed-ups not gated: this machine has 1 core") != std::string::npos;
  })) << fmt::format("{}", fmt::join(skipped.notes, "\n"));

  // 1.8 / 1.5 = 1.2 is als' limit, 1.9 / 1.5 sphere's.
  json timings = {{"time_ratios", json::object()}, {"cores", 2}, {"thread_speedups", {{"als", 1.25}, {"sphere", 1.9}}}};
  EXPECT_TRUE(compare_with_baseline(baseline, "baseline.json", rows, &timings).passed());
  timings["thread_speedups"]["als"] = 1.15;
  const CheckReport failed = compare_with_baseline(baseline, "baseline.json", rows, &timings);
  ASSERT_EQ(failed.slowdowns.size(), 1u);
  EXPECT_EQ(failed.slowdowns[0].rfind("als: 1.15x faster on 2 threads", 0), 0u) << failed.slowdowns[0];
  // A solver of the baseline that is no longer timed with threads fails too.
  timings["thread_speedups"].erase("sphere");
  timings["thread_speedups"]["als"] = 1.8;
  const CheckReport gone = compare_with_baseline(baseline, "baseline.json", rows, &timings);
  ASSERT_EQ(gone.slowdowns.size(), 1u);
  EXPECT_EQ(gone.slowdowns[0].rfind("sphere: ", 0), 0u) << gone.slowdowns[0];
}

// The baseline's thread keys are checked on reading, with the place and the key named.
TEST(Check, ThreadKeysOfTheWrongTypeAreRefusedWithTheirPlace) {
  const auto refusal = [](const std::string& text) {
    try {
      validate_baseline(parse_json_document(text, "baseline.json"), false);
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_EQ(refusal(R"({"experiment": "e.json", "thread_speedups": {"als": 1.8}, "thread_samples": 1000000})"), "");
  const std::string not_object = refusal(R"({"experiment": "e.json", "thread_speedups": [1.8]})");
  EXPECT_TRUE(testing::contains(not_object, "baseline.json:1:"));
  EXPECT_TRUE(testing::contains(not_object, "\"thread_speedups\": expected an object of solver: speed-up"))
      << not_object;
  const std::string negative = refusal(R"({"experiment": "e.json", "thread_speedups": {"als": -1}})");
  EXPECT_TRUE(testing::contains(negative, "\"thread_speedups/als\": expected a number > 0")) << negative;
  const std::string text = refusal(R"({"experiment": "e.json", "thread_speedups": {"als": "fast"}})");
  EXPECT_TRUE(testing::contains(text, "\"thread_speedups/als\"")) << text;
  const std::string few = refusal(R"({"experiment": "e.json", "thread_samples": 9999})");
  EXPECT_TRUE(testing::contains(few, "\"thread_samples\": expected a whole number in 10000 .. 100000000")) << few;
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
