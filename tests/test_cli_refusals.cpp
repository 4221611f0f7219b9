// The command line's refusals and exit codes (issue 12): values the program cannot represent, malformed JSON and mixed
// inputs are refused (exit 2, one message naming the problem and its place, nothing on stdout, no file
// written); a failed solver exits 1, a failed regression gate 3 and an internal error 4.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "sanitizer.hpp"
#include "test_support.hpp"

namespace magbench {
namespace {

using nlohmann::json;
using testing::contains;
using testing::expect_refused;
using testing::read_text;
using testing::run_magbench;
using testing::RunResult;
using testing::ScratchDir;
using testing::shell_quoted;
using testing::write_text;

const char* const kSmallScenario =
    R"({"sensor": {"scale_factors": [1.1, 0.95, 1.02], "hard_iron": [12, -8, 20]}, "noise": {"sigma": 0.2},
        "sampling": {"samples": 300}})";

// A 3-D recording (uniform directions), raw.csv.
std::string simulated_recording(const ScratchDir& dir) {
  write_text(dir / "scenario.json", kSmallScenario);
  const std::string raw = shell_quoted(dir / "raw.csv");
  EXPECT_EQ(run_magbench(dir, "simulate " + shell_quoted(dir / "scenario.json") + " -o " + raw + " --truth " +
                                  shell_quoted(dir / "truth.json"))
                .exit_code,
            0);
  return raw;
}

// A small experiment (one cell, sphere, 2 trials of 200 samples), experiment.json.
std::string small_experiment(const ScratchDir& dir, const std::string& name, const std::string& extra = "") {
  write_text(dir / name, R"({"scenario": {"sampling": {"samples": 200}, "noise": {"sigma": 0.1}},
                             "solvers": [{"method": "sphere"}], "trials": 2)" +
                             extra + "}");
  return shell_quoted(dir / name);
}

TEST(CliExitCodes, ASolverThatDoesNotConvergeIs1) {
  ScratchDir dir;
  const std::string raw = simulated_recording(dir);
  const RunResult r = run_magbench(dir, "calibrate --method iterative --opt max_iterations=1 " + raw);
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_TRUE(contains(r.err, "failed")) << r.err;
  EXPECT_EQ(r.out, "");
}

TEST(CliExitCodes, AFailedRegressionGateIs3) {
  ScratchDir dir;
  small_experiment(dir, "experiment.json");
  write_text(dir / "baseline.json",
             R"({"experiment": "experiment.json", "trials": 1, "time_samples": 100, "time_repetitions": 1,
                 "thread_samples": 10000})");
  const std::string baseline = shell_quoted(dir / "baseline.json");
  ASSERT_EQ(run_magbench(dir, "check --update " + baseline).exit_code, 0);
  json doctored = json::parse(read_text(dir / "baseline.json"));
  // Times of one repetition are noise: the figures alone decide.
  doctored["time_ratios"] = json::object();
  doctored.erase("small_time_ratios");
  doctored.erase("thread_speedups");
  write_text(dir / "baseline.json", doctored.dump(2));
  ASSERT_EQ(run_magbench(dir, "check " + baseline).exit_code, 0);
  doctored["figures"][0]["offset_rms"] = doctored["figures"][0]["offset_rms"].get<double>() * 1.5;
  write_text(dir / "baseline.json", doctored.dump(2));
  const RunResult r = run_magbench(dir, "check " + baseline);
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_TRUE(contains(r.out, "check FAILED")) << r.out;
}

TEST(CliExitCodes, AnInternalErrorIs4) {
#if defined(MAGBENCH_UNDER_ASAN)
  GTEST_SKIP() << "a sanitizer's shadow memory does not fit under the address-space limit";
#endif
  // An honest internal failure: 10^8 samples (2.4 GB) under a 400 MB address-space limit (std::bad_alloc).
  ScratchDir dir;
  write_text(dir / "scenario.json", "{}");
  const std::string command = std::string("ulimit -v 400000; '") + MAGBENCH_EXE + "' simulate " +
                              shell_quoted(dir / "scenario.json") + " --samples 100000000 >" +
                              shell_quoted(dir / "out.txt") + " 2>" + shell_quoted(dir / "err.txt");
  const int status = std::system(("sh -c " + shell_quoted(command)).c_str());
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 4) << read_text(dir / "err.txt");
  EXPECT_TRUE(contains(read_text(dir / "err.txt"), "internal error")) << read_text(dir / "err.txt");
}

TEST(CliFieldRange, AFieldTheSolversCannotRepresentIsRefusedWithTheRange) {
  ScratchDir dir;
  const std::string raw = simulated_recording(dir);
  for (const std::string field : {"1e158", "1e300", "1e-100", "1e-300", "0", "-50", "nan", "inf"}) {
    for (const std::string method : {"iterative", "sphere", "twostep"}) {
      expect_refused(run_magbench(dir, "calibrate --method " + method + " --field " + field + " " + raw),
                     "1e-30 .. 1e+30", method + " at " + field);
    }
  }
  expect_refused(run_magbench(dir, "inspect --field 0 " + raw), "1e-30 .. 1e+30", "inspect --field 0");
  expect_refused(run_magbench(dir, "recommend --field 1e31 " + raw), "1e-30 .. 1e+30", "recommend --field 1e31");
}

TEST(CliFieldRange, WithinTheRangeTheFieldOnlyScalesTheCalibration) {
  ScratchDir dir;
  const std::string raw = simulated_recording(dir);
  for (const std::string method : {"iterative", "twostep", "sphere", "ml"}) {
    const RunResult at_50 = run_magbench(dir, "calibrate --method " + method + " --field 50 " + raw);
    ASSERT_EQ(at_50.exit_code, 0) << method << at_50.err;
    for (const double field : {1e-30, 1e30}) {
      const RunResult r = run_magbench(dir, fmt::format("calibrate --method {} --field {:g} {}", method, field, raw));
      ASSERT_EQ(r.exit_code, 0) << method << " " << field << r.err;
      const json a = json::parse(at_50.out), b = json::parse(r.out);
      EXPECT_TRUE(b["converged"].get<bool>()) << method;
      EXPECT_NEAR(b["field"].get<double>() / field, 1.0, 1e-12) << method;
      for (int i = 0; i < 3; ++i) {
        EXPECT_NEAR(b["offset"][i].get<double>(), a["offset"][i].get<double>(), 1e-9 * 50) << method;
        for (int j = 0; j < 3; ++j) {
          EXPECT_NEAR(b["matrix"][i][j].get<double>() / field, a["matrix"][i][j].get<double>() / 50.0, 1e-9) << method;
        }
      }
    }
  }
}

TEST(CliScenarioRange, ValuesTheSimulatorCannotRepresentAreRefusedWithTheirPath) {
  ScratchDir dir;
  write_text(dir / "scenario.json", kSmallScenario);
  const std::string scenario = shell_quoted(dir / "scenario.json");
  const std::string out = " -o " + shell_quoted(dir / "raw.csv");
  expect_refused(run_magbench(dir, "simulate " + scenario + " --set field.magnitude=1e155" + out), "field.magnitude",
                 "magnitude 1e155");
  expect_refused(run_magbench(dir, "simulate " + scenario + " --set field.vector=[1e200,0,0]" + out), "field.vector",
                 "vector 1e200");
  expect_refused(run_magbench(dir, "simulate " + scenario + " --set noise.sigma=1e300" + out), "noise.sigma",
                 "sigma 1e300");
  EXPECT_FALSE(std::filesystem::exists(dir / "raw.csv"));
}

TEST(CliJson, ANumberBeyondDoubleIsRefusedWithItsPlace) {
  ScratchDir dir;
  write_text(dir / "scenario.json", "{\n  \"noise\": {\"sigma\": 1e400}\n}\n");
  expect_refused(run_magbench(dir, "simulate " + shell_quoted(dir / "scenario.json")),
                 "scenario.json:2:22: the number 1e400", "scenario");
  write_text(dir / "experiment.json", "{\"scenario\": {}, \"solvers\": \"all\", \"trials\": 1e400}");
  expect_refused(run_magbench(dir, "compare " + shell_quoted(dir / "experiment.json")), "experiment.json:1:46",
                 "experiment");
  write_text(dir / "cal.json",
             "{\"offset\": [0, 0, 0], \"matrix\": [[1, 0, 0], [0, 1, 0], [0, 0, -1e999]], \"field\": 1}");
  const std::string raw = simulated_recording(dir);
  expect_refused(
      run_magbench(dir, "evaluate " + shell_quoted(dir / "cal.json") + " " + shell_quoted(dir / "truth.json")),
      "cal.json:1:63", "calibration");
  write_text(dir / "baseline.json", "{\"experiment\": \"e.json\",\n\"tolerance\": -1e400}");
  expect_refused(run_magbench(dir, "check " + shell_quoted(dir / "baseline.json")), "baseline.json:2:14", "baseline");
  std::filesystem::create_directories(dir / "shard");
  write_text(dir / "shard" / "trials.json", "{\"items\": [1e309]}");
  expect_refused(run_magbench(dir, "merge " + shell_quoted(dir / "shard") + " -o " + shell_quoted(dir / "out")),
                 "trials.json:1:12", "shard");
  EXPECT_FALSE(std::filesystem::exists(dir / "out"));
}

TEST(CliJson, ADuplicateKeyIsRefusedWithItsPlace) {
  ScratchDir dir;
  write_text(dir / "scenario.json", "{\"seed\": 1,\n \"noise\": {\"sigma\": 0.1, \"sigma\": 5}}");
  expect_refused(run_magbench(dir, "simulate " + shell_quoted(dir / "scenario.json")),
                 "scenario.json:2:26: the key \"sigma\" appears twice", "scenario");
  const std::string raw = simulated_recording(dir);
  write_text(dir / "cal.json",
             "{\"offset\": [0, 0, 0], \"matrix\": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], \"field\": 1, \"field\": 2}");
  expect_refused(run_magbench(dir, "apply " + shell_quoted(dir / "cal.json") + " " + raw), "cal.json:1:80",
                 "calibration");
}

TEST(CliBaseline, WrongTypesAreRefusedWithTheirPlace) {
  ScratchDir dir;
  small_experiment(dir, "experiment.json");
  write_text(dir / "baseline.json", "{\"experiment\": \"experiment.json\",\n  \"trials\": \"five\"}");
  expect_refused(run_magbench(dir, "check " + shell_quoted(dir / "baseline.json")),
                 "baseline.json:2:13: \"trials\": expected a whole number", "trials five");
  write_text(dir / "baseline.json", "{\"experiment\": \"experiment.json\", \"trials\": 4294967297}");
  expect_refused(run_magbench(dir, "check --update " + shell_quoted(dir / "baseline.json")), "baseline.json:1:45",
                 "trials 2^32 + 1");
  write_text(dir / "baseline.json", "{\"experiment\": \"experiment.json\", \"figures\": [],\n \"time_ratios\": 5}");
  expect_refused(run_magbench(dir, "check " + shell_quoted(dir / "baseline.json")),
                 "baseline.json:2:17: \"time_ratios\"", "time_ratios 5");
  EXPECT_TRUE(contains(read_text(dir / "baseline.json"), "\"time_ratios\": 5"));  // not rewritten
}

TEST(CliTrials, CountsBeyondTheirTypeOrTheMemoryAreRefusedBeforeAnyWork) {
  ScratchDir dir;
  write_text(dir / "beyond.json", R"({"scenario": {}, "solvers": [{"method": "sphere"}], "trials": 4294967297})");
  expect_refused(run_magbench(dir, "compare " + shell_quoted(dir / "beyond.json")), "1 .. 2147483647",
                 "trials 2^32 + 1");
  // 2^31 - 1 trials of every solver: terabytes.
  write_text(dir / "huge.json", R"({"scenario": {}, "solvers": "all", "trials": 2147483647})");
  expect_refused(run_magbench(dir, "compare " + shell_quoted(dir / "huge.json") + " -o " + shell_quoted(dir / "out")),
                 "GB for their results", "trials 2^31 - 1");
  EXPECT_FALSE(std::filesystem::exists(dir / "out"));
}

TEST(CliMerge, RefusesShardsOfAnotherRunAShardTwiceAndAnIncompleteSet) {
  ScratchDir dir;
  const std::string a = small_experiment(dir, "a.json");
  const std::string b = small_experiment(dir, "b.json", ", \"seed\": 77");
  const auto shard = [&](const std::string& experiment, const std::string& slice, const std::string& name) {
    ASSERT_EQ(
        run_magbench(dir, "compare " + experiment + " --shard " + slice + " -o " + shell_quoted(dir / name)).exit_code,
        0);
  };
  shard(a, "1/2", "a1");
  shard(a, "2/2", "a2");
  shard(b, "2/2", "b2");
  shard(a, "1/1", "whole");
  const auto merge = [&](const std::string& dirs) {
    return run_magbench(dir, "merge " + dirs + " -o " + shell_quoted(dir / "out"));
  };
  const std::string a1 = shell_quoted(dir / "a1"), a2 = shell_quoted(dir / "a2"), b2 = shell_quoted(dir / "b2");
  expect_refused(merge(a1 + " " + b2), "a shard of another run", "a 1/2 with b 2/2");
  expect_refused(merge(a1 + " " + a1 + " " + a2), "is given twice", "a 1/2 twice");
  expect_refused(merge(a1), "shard 2/2 missing", "a 1/2 alone");
  EXPECT_FALSE(std::filesystem::exists(dir / "out"));
  // --shard 1/1 writes what merge needs, and merging gives the unsharded outputs.
  ASSERT_TRUE(std::filesystem::exists(dir / "whole" / "trials.json"));
  ASSERT_EQ(merge(shell_quoted(dir / "whole")).exit_code, 0);
  ASSERT_EQ(run_magbench(dir, "compare " + a + " -o " + shell_quoted(dir / "direct")).exit_code, 0);
  EXPECT_EQ(read_text(dir / "out" / "results.csv"), read_text(dir / "direct" / "results.csv"));
  ASSERT_EQ(merge(a2 + " " + a1).exit_code, 0);
  EXPECT_EQ(read_text(dir / "out" / "results.csv"), read_text(dir / "direct" / "results.csv"));
}

// A shard whose trial records are not what compare writes is the file's fault (exit 2), not an internal
// error when merge reduces them (found by fuzz_shard).
TEST(CliMerge, RefusesMalformedTrialRecords) {
  ScratchDir dir;
  const std::string a = small_experiment(dir, "a.json");
  ASSERT_EQ(run_magbench(dir, "compare " + a + " --shard 1/1 -o " + shell_quoted(dir / "whole")).exit_code, 0);
  const std::string good = read_text(dir / "whole" / "trials.json");
  const json shard = json::parse(good);
  ASSERT_FALSE(shard["items"].empty());
  const auto refused_with = [&](const std::string& name, json doctored) {
    std::filesystem::create_directories(dir / name);
    write_text(dir / name / "trials.json", doctored.dump());
    expect_refused(
        run_magbench(dir, "merge " + shell_quoted(dir / name) + " -o " + shell_quoted(dir / (name + "_out"))),
        "not a trials file", name);
    EXPECT_FALSE(std::filesystem::exists(dir / (name + "_out"))) << name;
  };
  json number_item = shard;
  number_item["items"][0] = 5;
  refused_with("number_item", number_item);
  json string_figure = shard;
  string_figure["items"][0]["solvers"][0][2] = "x";
  refused_with("string_figure", string_figure);
  json short_records = shard;
  short_records["items"][0]["solvers"] = json::array();
  refused_with("short_records", short_records);
  json bad_bound = shard;
  bad_bound["items"][0]["bound"] = "none";
  refused_with("bad_bound", bad_bound);
  ASSERT_EQ(run_magbench(dir, "merge " + shell_quoted(dir / "whole") + " -o " + shell_quoted(dir / "out")).exit_code,
            0);
}

// A --set value goes into the scenario, the truth file and messages as JSON text: bytes that are not UTF-8
// are refused (found by fuzz_scenario; the JSON library threw on them).
TEST(CliScenarioRange, ASetAssignmentThatIsNotUtf8IsRefused) {
  ScratchDir dir;
  write_text(dir / "empty.json", "{}");
  expect_refused(run_magbench(dir, "simulate " + shell_quoted(dir / "empty.json") +
                                       " --set \"$(printf 'sampling.samples=4\\377\\376')\""),
                 "not valid UTF-8", "--set with 0xff");
}

// A JSON input that is not an object at all (a number) is refused as such: `--set` on it crashed, and the
// baseline's check threw (found by fuzz_scenario and fuzz_baseline).
TEST(CliJson, ADocumentThatIsNotAnObjectIsRefused) {
  ScratchDir dir;
  write_text(dir / "number.json", "230\n");
  const std::string number = shell_quoted(dir / "number.json");
  expect_refused(run_magbench(dir, "simulate " + number + " --set sampling.samples=50"), "not a JSON object",
                 "--set on 230");
  expect_refused(run_magbench(dir, "check " + number), "expected a baseline object", "check 230");
}

TEST(CliNumericFlags, NanAndInfinityAreRefusedEverywhere) {
  ScratchDir dir;
  const std::string raw = simulated_recording(dir);
  const std::string truth = shell_quoted(dir / "truth.json");
  write_text(dir / "cal.json", read_text(dir / "truth.json"));
  expect_refused(run_magbench(dir, "recommend --budget-us nan " + raw), "--budget-us", "budget nan");
  expect_refused(run_magbench(dir, "recommend --budget-us inf " + raw), "--budget-us", "budget inf");
  expect_refused(run_magbench(dir, "evaluate --noise nan " + shell_quoted(dir / "cal.json") + " " + truth), "--noise",
                 "noise nan");
  expect_refused(run_magbench(dir, "calibrate --scale inf " + raw), "--scale", "scale inf");
  expect_refused(run_magbench(dir, "calibrate --scale nan " + raw), "--scale", "scale nan");
  expect_refused(run_magbench(dir, "inspect --field -inf " + raw), "--field", "field -inf");
  expect_refused(run_magbench(dir, "calibrate --scale 1e400 " + raw), "beyond double's range", "scale 1e400");
  // Ranges are printed readably, not as a 309-digit number.
  const RunResult zero = run_magbench(dir, "simulate " + shell_quoted(dir / "scenario.json") + " --samples 0");
  expect_refused(zero, "expected a whole number in 1 .. 2147483647", "samples 0");
  EXPECT_LT(zero.err.size(), 200u) << zero.err;
  expect_refused(run_magbench(dir, "recommend --budget-us 0 " + raw), "--budget-us: 0 is not > 0", "budget 0");
}

TEST(Recommend, NothingOnStdoutWithoutARecommendation) {
  ScratchDir dir;
  const std::string raw = simulated_recording(dir);
  const RunResult r = run_magbench(dir, "recommend --trials 2 --budget-us 1e-9 " + raw);
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_EQ(r.out, "");
  EXPECT_TRUE(contains(r.err, "no recommendation")) << r.err;
  EXPECT_EQ(run_magbench(dir, "recommend --json --trials 2 --budget-us 1e-9 " + raw).out, "");
}

TEST(CliSeeds, WholeNumbersInTheStatedRangeParsedExactly) {
  ScratchDir dir;
  write_text(dir / "scenario.json", kSmallScenario);
  const std::string scenario = shell_quoted(dir / "scenario.json");
  expect_refused(run_magbench(dir, "simulate " + scenario + " --seed -1"), "0 .. 9007199254740991", "seed -1");
  expect_refused(run_magbench(dir, "simulate " + scenario + " --seed 9007199254740993"), "0 .. 9007199254740991",
                 "seed 2^53 + 1");
  expect_refused(run_magbench(dir, "simulate " + scenario + " --seed 1.5"), "0 .. 9007199254740991", "seed 1.5");
  EXPECT_EQ(run_magbench(dir, "simulate " + scenario + " --seed 9007199254740991").exit_code, 0);
  write_text(dir / "fractional.json", R"({"seed": 1.5})");
  expect_refused(run_magbench(dir, "simulate " + shell_quoted(dir / "fractional.json")),
                 "fractional.json:1:10: seed: expected a whole number", "JSON seed 1.5");
  // Trial seeds first + t must stay seeds: 2^53 - 1 with 2 trials would pass the largest.
  const std::string last = small_experiment(dir, "last.json", ", \"seed\": 9007199254740991");
  expect_refused(run_magbench(dir, "compare " + last), "passes the largest seed", "experiment seed 2^53 - 1");
  const std::string beyond = small_experiment(dir, "beyond.json", ", \"seed\": 9007199254740992");
  expect_refused(run_magbench(dir, "compare " + beyond), "\"seed\": expected a whole number in 0 .. 9007199254740991",
                 "experiment seed 2^53");
}

TEST(CliPlanar, NonPlanarDataAreNamedAndAPlanarFitOfThemIsWarnedAbout) {
  ScratchDir dir;
  const std::string raw = simulated_recording(dir);  // uniform 3-D directions
  const RunResult calibrated = run_magbench(dir, "calibrate --planar --method ellipsoid " + raw);
  ASSERT_EQ(calibrated.exit_code, 0) << calibrated.err;
  EXPECT_TRUE(contains(calibrated.err, "not planar")) << calibrated.err;
  const RunResult inspected = run_magbench(dir, "inspect --planar " + raw);
  EXPECT_TRUE(contains(inspected.out, "not planar")) << inspected.out;
  EXPECT_FALSE(contains(inspected.out, "no problems found")) << inspected.out;
  // A level turn is not warned about.
  write_text(dir / "level.json", R"({"noise": {"sigma": 0.2}, "sampling": {"pattern": "planar", "samples": 300}})");
  ASSERT_EQ(run_magbench(dir, "simulate " + shell_quoted(dir / "level.json") + " -o " + shell_quoted(dir / "level.csv"))
                .exit_code,
            0);
  const RunResult level = run_magbench(dir, "calibrate --planar --method ellipsoid " + shell_quoted(dir / "level.csv"));
  ASSERT_EQ(level.exit_code, 0) << level.err;
  EXPECT_FALSE(contains(level.err, "not planar")) << level.err;
}

TEST(CliPlanar, APlanarCalibrationIsNotScoredAgainstA3DTruth) {
  ScratchDir dir;
  const std::string raw = simulated_recording(dir);
  const RunResult calibrated =
      run_magbench(dir, "calibrate --planar --method ellipsoid " + raw + " -o " + shell_quoted(dir / "cal.json"));
  ASSERT_EQ(calibrated.exit_code, 0) << calibrated.err;
  expect_refused(
      run_magbench(dir, "evaluate " + shell_quoted(dir / "cal.json") + " " + shell_quoted(dir / "truth.json")),
      "truth of a 3-D recording", "planar against 3-D");
}

TEST(CliDuplicates, RepeatedOptionKeysAndSolverLabelsAreRefused) {
  ScratchDir dir;
  const std::string raw = simulated_recording(dir);
  expect_refused(run_magbench(dir, "calibrate --method iterative --opt strict=on --opt strict=off " + raw),
                 "given twice", "--opt twice");
  write_text(dir / "labels.json", R"({"scenario": {}, "solvers": [{"method": "sphere", "label": "x"},
                                                                   {"method": "ellipsoid", "label": "x"}]})");
  expect_refused(run_magbench(dir, "compare " + shell_quoted(dir / "labels.json")), "the label 'x' is given twice",
                 "labels");
  write_text(dir / "options.json",
             R"({"scenario": {}, "solvers": [{"method": "iterative", "options": ["strict=on", "strict=off"]}]})");
  expect_refused(run_magbench(dir, "compare " + shell_quoted(dir / "options.json")), "given twice", "options twice");
}

}  // namespace
}  // namespace magbench
