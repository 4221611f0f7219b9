// The product path (issue 12, items 18-20 and 22): recommend and inspect agree, recommend's ranking uses the
// recording and says what to run next, calibrate summarises on stderr, the planar path, compare's progress.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "magbench/quality/recommend.hpp"
#include "test_support.hpp"

namespace magbench {
namespace {

using nlohmann::json;
using testing::read_text;
using testing::run_magbench;
using testing::RunResult;
using testing::ScratchDir;
using testing::shell_quoted;

const std::string kSource = MAGBENCH_SOURCE_DIR;
const std::string kScenarios = kSource + "/simulate/scenarios/";
const std::string kQmc = kSource + "/tests/data/qmc5883l-tumble/filtered_raw_data.csv";
const std::string kAccMag = kSource + "/tests/data/accmag-tumble/acc_mag_log.csv";

// Runs a command line that starts with "magbench " (as recommend prints it) with the built program.
RunResult run_printed_command(const ScratchDir& dir, const std::string& command) {
  const std::string prefix = "magbench ";
  EXPECT_EQ(command.rfind(prefix, 0), 0u) << command;
  return run_magbench(dir, command.substr(prefix.size()));
}

bool any_finding(const json& findings, const std::string& key, const std::string& text) {
  for (const auto& f : findings) {
    if (f[key].get<std::string>().find(text) != std::string::npos) return true;
  }
  return false;
}

TEST(CliProduct, RecommendTriesTheRobustLossThatInspectAdvisesForOutliers) {
  ScratchDir dir;
  const std::string raw = shell_quoted(dir / "raw.csv");
  ASSERT_EQ(run_magbench(dir, "simulate " + kScenarios +
                                  "default.json --set noise.outlier_fraction=0.05 "
                                  "--set noise.outlier_min=5 -o " +
                                  raw)
                .exit_code,
            0);
  const json inspect = json::parse(run_magbench(dir, "inspect --json " + raw).out);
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
  // 5 % gross errors: a robust loss fits the samples it did not see best, and is what to ship.
  EXPECT_EQ(rec["recommended"], "ceres");
  ASSERT_EQ(rec["recommended_options"].size(), 1u);
  EXPECT_NE(rec["command"].get<std::string>().find("--method ceres --opt " +
                                                   rec["recommended_options"][0].get<std::string>()),
            std::string::npos);
}

TEST(CliProduct, RecommendPrintsTheCalibrateCommandAndItRuns) {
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

TEST(CliProduct, RecommendRanksWithTheRecordingsHeldOutSpread) {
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

// The MPU9250 recording: the sphere had the smallest simulated heading error but the worst held-out
// spread (1.99 % against 1.64 %); ranked by simulated heading alone it was recommended.
TEST(Recommend, TheRecordingsHeldOutSpreadComesBeforeTheSimulatedHeading) {
  Recommendation rec;
  const auto score = [](const char* method, double held_out, double heading, double offset) {
    SolverScore s;
    s.method = method;
    s.converged = true;
    s.held_out_spread = held_out;
    s.heading_rms_deg = heading;
    s.offset_rms = offset;
    return s;
  };
  rec.ranked = {score("sphere", 0.0199, 0.50, 1.0), score("ellipsoid", 0.0166, 0.80, 2.0),
                score("als", 0.0164, 0.75, 1.5), score("ceres", 0.0164, 0.70, 1.4)};
  rank_scores(rec, {});
  EXPECT_EQ(rec.recommended, "als");  // within 10 % of ceres' heading, a single pass
  EXPECT_EQ(rec.ranked.back().method, "sphere");
  EXPECT_FALSE(rec.ranked.back().fits_recording);
  EXPECT_TRUE(rec.ranked.front().fits_recording);
  // Where the sphere fits the recording as well (hard iron only), its heading decides for it.
  rec.ranked = {score("sphere", 0.0165, 0.50, 1.0), score("als", 0.0164, 0.75, 1.5)};
  rank_scores(rec, {});
  EXPECT_EQ(rec.recommended, "sphere");
}

TEST(CliProduct, InspectAndRecommendFlagANoisyRecording) {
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

TEST(CliProduct, CalibrateSummarisesOnStderrAndKeepsStdoutForTheJson) {
  ScratchDir dir;
  const RunResult sphere = run_magbench(dir, "calibrate --method sphere --columns mx,my,mz " + shell_quoted(kQmc));
  ASSERT_EQ(sphere.exit_code, 0) << sphere.err;
  EXPECT_TRUE(json::accept(sphere.out)) << sphere.out;  // stdout: the JSON and nothing else
  EXPECT_NE(sphere.err.find("magbench calibrate: sphere (eye fit), 22742 samples"), std::string::npos) << sphere.err;
  EXPECT_NE(sphere.err.find("residual spread 16"), std::string::npos) << sphere.err;
  EXPECT_NE(sphere.err.find("advice: the eye fit leaves"), std::string::npos) << sphere.err;
  EXPECT_NE(sphere.err.find("--method als"), std::string::npos) << sphere.err;
  // The default method fits the soft iron too: no advice on the same recording.
  const RunResult standard = run_magbench(dir, "calibrate --columns mx,my,mz " + shell_quoted(kQmc));
  ASSERT_EQ(standard.exit_code, 0) << standard.err;
  EXPECT_EQ(json::parse(standard.out)["method"], "als");
  EXPECT_NE(standard.err.find("converged"), std::string::npos) << standard.err;
  EXPECT_EQ(standard.err.find("advice"), std::string::npos) << standard.err;
  EXPECT_LT(json::parse(standard.out)["residual_rms"].get<double>() / json::parse(standard.out)["field"].get<double>(),
            0.03);
  const RunResult quiet = run_magbench(dir, "calibrate --quiet --columns mx,my,mz " + shell_quoted(kQmc));
  EXPECT_EQ(quiet.out, standard.out);
  EXPECT_TRUE(quiet.err.empty()) << quiet.err;
}

TEST(CliProduct, InspectSuggestsPlanarForARecordingTurnedAboutOneAxis) {
  ScratchDir dir;
  const std::string raw = shell_quoted(dir / "raw.csv");
  // A level turn with 5 degrees of wobble: not flat enough to be refused as a plane.
  ASSERT_EQ(run_magbench(dir, "simulate " + kScenarios + "planar_bench.json --set sampling.tilt_wobble_deg=5 -o " + raw)
                .exit_code,
            0);
  const RunResult r = run_magbench(dir, "inspect --json " + raw);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json report = json::parse(r.out);
  EXPECT_EQ(report["motion"], "planar");
  ASSERT_TRUE(report["one_axis"].is_object()) << report.dump();
  EXPECT_GT(report["one_axis"]["axis"][2].get<double>(), 0.99);
  EXPECT_TRUE(any_finding(report["findings"], "advice", "--planar (the X and Y columns)")) << report.dump();
  // A full tumble and a cap are not turns about one axis.
  for (const std::string scenario : {"default.json", "cap60.json"}) {
    ASSERT_EQ(run_magbench(dir, "simulate " + kScenarios + scenario + " -o " + raw).exit_code, 0);
    const json other = json::parse(run_magbench(dir, "inspect --json " + raw).out);
    EXPECT_TRUE(other["one_axis"].is_null()) << scenario;
  }
}

TEST(CliProduct, RecommendPlanarRanksThePlanarSolversAndItsCommandRuns) {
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

TEST(CliProduct, ComparePrintsProgressLinesToANonTerminal) {
  ScratchDir dir;
  const RunResult r =
      run_magbench(dir, "compare " + kSource + "/bench/experiments/regression.json --trials 2 --threads 2 -o " +
                            shell_quoted(dir / "out"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(r.out.empty()) << r.out;
  EXPECT_NE(r.err.find("regression: 4/4 trials done in "), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find('\r'), std::string::npos);  // lines, not a terminal's rewritten line
  EXPECT_EQ(r.err.back(), '\n');
}

}  // namespace
}  // namespace magbench
