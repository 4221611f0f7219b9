// recommend through the program (issue 12, items 18-20 and 22): it agrees with inspect, its ranking uses the
// recording, and it says what to run next, in 3-D and planar.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "test_support.hpp"

namespace magbench {
namespace {

using nlohmann::json;
using testing::any_finding;
using testing::kAccMag;
using testing::kQmc;
using testing::kScenarios;
using testing::kSource;
using testing::read_text;
using testing::run_magbench;
using testing::RunResult;
using testing::ScratchDir;
using testing::shell_quoted;

// Runs a command line that starts with "magbench " (as recommend prints it) with the built program.
RunResult run_printed_command(const ScratchDir& dir, const std::string& command) {
  const std::string prefix = "magbench ";
  EXPECT_EQ(command.rfind(prefix, 0), 0u) << command;
  return run_magbench(dir, command.substr(prefix.size()));
}

TEST(CliRecommend, TriesTheRobustLossThatInspectAdvisesForOutliers) {
  ScratchDir dir;
  const std::string raw = shell_quoted(dir / "raw.csv");
  ASSERT_EQ(run_magbench(dir, "simulate " + kScenarios +
                                  "default.json --set noise.outlier_fraction=0.05 "
                                  "--set noise.outlier_min=5 -o " +
                                  raw)
                .exit_code,
            0);
  const json inspect = json::parse(run_magbench(dir, "inspect --json " + raw).out);
  ASSERT_TRUE(any_finding(inspect["findings"], "advice", "--method robust"));
  ASSERT_TRUE(any_finding(inspect["findings"], "advice", "--opt loss=huber"));
  const RunResult r = run_magbench(dir, "recommend --json --trials 3 " + raw);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json rec = json::parse(r.out);
  bool huber = false, cauchy = false;
  for (const auto& row : rec["ranked"]) {
    huber |= row["method"] == "ceres" && row["options"] == json::array({"loss=huber"});
    cauchy |= row["method"] == "ceres" && row["options"] == json::array({"loss=cauchy"});
  }
  EXPECT_TRUE(huber && cauchy) << rec["ranked"].dump();
  EXPECT_TRUE(rec["held_out_excludes_outliers"].get<bool>());
  // 5 % gross errors: the fit that leaves the outliers out is what to ship, and the command says so.
  EXPECT_EQ(rec["recommended"], "robust") << rec["reason"];
  EXPECT_TRUE(rec["recommended_options"].empty());
  EXPECT_NE(rec["command"].get<std::string>().find("--method robust"), std::string::npos) << rec["command"];
}

TEST(CliRecommend, PrintsTheCalibrateCommandAndItRuns) {
  ScratchDir dir;
  const RunResult r =
      run_magbench(dir, "recommend --json --trials 3 --columns mx,my,mz --scale 100 " + shell_quoted(kAccMag));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json rec = json::parse(r.out);
  const std::string command = rec["command"].get<std::string>();
  EXPECT_NE(command.find("--method " + rec["recommended"].get<std::string>()), std::string::npos) << command;
  EXPECT_NE(command.find("--columns mx,my,mz --scale 100 "), std::string::npos) << command;
  EXPECT_NE(command.find(kAccMag), std::string::npos) << command;
  const RunResult cal = run_printed_command(dir, command);
  ASSERT_EQ(cal.exit_code, 0) << cal.err;
  EXPECT_EQ(json::parse(cal.out)["method"], rec["recommended"]);
  // The text form ends with the same command.
  const RunResult text =
      run_magbench(dir, "recommend --trials 3 --columns mx,my,mz --scale 100 " + shell_quoted(kAccMag));
  EXPECT_NE(text.out.find("\nnext: " + command + "\n"), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("sim heading"), std::string::npos) << text.out;  // simulated columns say so
}

TEST(CliRecommend, RanksWithTheRecordingsHeldOutSpread) {
  ScratchDir dir;
  const RunResult r = run_magbench(dir, "recommend --json --trials 3 --columns mx,my,mz " + shell_quoted(kQmc));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json rec = json::parse(r.out);
  EXPECT_NE(rec["rule"].get<std::string>().find("within 5 % of the smallest"), std::string::npos);
  double best = 1e9;
  for (const auto& row : rec["ranked"]) best = std::min(best, row["held_out_spread"].get<double>());
  for (const auto& row : rec["ranked"]) {
    EXPECT_EQ(row["fits_recording"].get<bool>(), row["held_out_spread"].get<double>() <= 1.05 * best) << row.dump();
    EXPECT_EQ(row["simulated"]["heading_rms_deg"], row["heading_rms_deg"]);
    if (row["method"] == rec["recommended"]) {
      EXPECT_TRUE(row["fits_recording"].get<bool>());
    }
  }
  // Hard iron alone leaves 16 % on this strongly anisotropic sensor: last, and marked.
  EXPECT_EQ(rec["ranked"].back()["method"], "sphere");
  EXPECT_FALSE(rec["ranked"].back()["fits_recording"].get<bool>());
}

TEST(CliRecommend, FlagsANoisyRecordingAsInspectDoes) {
  ScratchDir dir;
  const std::string raw = shell_quoted(dir / "raw.csv");
  // 2 uT per axis of a 50 uT field: 4 %, an in-flight log's figure.
  ASSERT_EQ(run_magbench(dir, "simulate " + kScenarios + "default.json --set noise.sigma=2 -o " + raw).exit_code, 0);
  const json inspect = json::parse(run_magbench(dir, "inspect --json " + raw).out);
  EXPECT_NEAR(inspect["noise_relative"].get<double>(), 0.04, 0.004);
  EXPECT_TRUE(any_finding(inspect["findings"], "problem", "more than a sensor held still shows")) << inspect.dump();
  const json rec = json::parse(run_magbench(dir, "recommend --json --trials 2 " + raw).out);
  EXPECT_TRUE(any_finding(rec["findings"], "problem", "more than a sensor held still shows")) << rec.dump();
  // The shared real recordings are not flagged (the QMC5883L's 2.6 % is its noise when still).
  for (const auto& path : {kQmc, kAccMag}) {
    const json real = json::parse(run_magbench(dir, "inspect --json --columns mx,my,mz " + shell_quoted(path)).out);
    EXPECT_FALSE(any_finding(real["findings"], "problem", "held still")) << path;
  }
}

TEST(CliRecommend, PlanarRanksThePlanarSolversAndItsCommandRuns) {
  ScratchDir dir;
  const std::string raw = shell_quoted(dir / "raw.csv");
  ASSERT_EQ(run_magbench(dir, "simulate " + kScenarios + "planar_bench.json -o " + raw).exit_code, 0);
  const RunResult r = run_magbench(dir, "recommend --planar --json --trials 3 " + raw);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json rec = json::parse(r.out);
  EXPECT_TRUE(rec["planar"].get<bool>());
  EXPECT_GE(rec["ranked"].size(), 2u);
  for (const auto& row : rec["ranked"]) EXPECT_TRUE(row["converged"].get<bool>()) << row.dump();
  const std::string command = rec["command"].get<std::string>();
  EXPECT_EQ(command.rfind("magbench calibrate --planar --method ", 0), 0u) << command;
  const RunResult cal = run_printed_command(dir, command);
  ASSERT_EQ(cal.exit_code, 0) << cal.err;
  EXPECT_TRUE(json::parse(cal.out)["planar"].get<bool>());
}

}  // namespace
}  // namespace magbench
