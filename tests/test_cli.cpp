#include <fmt/format.h>
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "test_support.hpp"

namespace magbench {
namespace {

using nlohmann::json;
using testing::any_finding;
using testing::kQmc;
using testing::kScenarios;
using testing::kSource;
using testing::read_text;
using testing::run_magbench;
using testing::RunResult;
using testing::ScratchDir;
using testing::write_text;

using testing::shell_quoted;

TEST(Cli, SimulateGivesTheSameBytesTwice) {
  ScratchDir dir;
  for (const char* name : {"default", "planar_bench", "tumble"}) {
    const std::string scenario = kScenarios + name + ".json";
    ASSERT_EQ(run_magbench(dir, "simulate " + scenario + " --seed 9 -o " + shell_quoted(dir / "a.csv") + " --truth " +
                                    shell_quoted(dir / "a.json"))
                  .exit_code,
              0);
    ASSERT_EQ(run_magbench(dir, "simulate " + scenario + " --seed 9 -o " + shell_quoted(dir / "b.csv") + " --truth " +
                                    shell_quoted(dir / "b.json"))
                  .exit_code,
              0);
    EXPECT_EQ(read_text(dir / "a.csv"), read_text(dir / "b.csv")) << name;
    EXPECT_EQ(read_text(dir / "a.json"), read_text(dir / "b.json")) << name;
    const RunResult other = run_magbench(dir, "simulate " + scenario + " --seed 10");
    EXPECT_NE(other.out, read_text(dir / "a.csv")) << name;
  }
  EXPECT_EQ(read_text(dir / "a.csv").substr(0, 8), "t,x,y,z\n");  // the tumble is a time series
}

TEST(Cli, SimulateCalibrateEvaluateRecoversTheHardIronWithinTheNoise) {
  ScratchDir dir;
  ASSERT_EQ(run_magbench(dir, "simulate " + kScenarios + "hard_iron_only.json -o " + shell_quoted(dir / "raw.csv") +
                                  " --truth " + shell_quoted(dir / "truth.json"))
                .exit_code,
            0);
  const RunResult cal = run_magbench(dir, "calibrate --method sphere --field 50 " + shell_quoted(dir / "raw.csv"));
  ASSERT_EQ(cal.exit_code, 0) << cal.err;
  const json c = json::parse(cal.out);
  for (const char* key :
       {"method", "samples", "offset", "matrix", "field", "converged", "iterations", "residual_rms"}) {
    EXPECT_TRUE(c.contains(key)) << key;
  }
  EXPECT_EQ(c["method"], "sphere");
  EXPECT_EQ(c["samples"], 1000);
  EXPECT_EQ(c["field"], 50.0);
  EXPECT_EQ(c["converged"], true);
  const json truth = json::parse(read_text(dir / "truth.json"));
  const double sigma = truth["scenario"]["noise"]["sigma"];
  write_text(dir / "cal.json", cal.out);
  const RunResult eval =
      run_magbench(dir, "evaluate " + shell_quoted(dir / "cal.json") + " " + shell_quoted(dir / "truth.json"));
  ASSERT_EQ(eval.exit_code, 0) << eval.err;
  const json m = json::parse(eval.out);
  // The expected offset error is 3 sigma / sqrt(N) = 0.0047; one draw stays well within 3x of it.
  EXPECT_LT(m["offset_error"].get<double>(), 3.0 * 3.0 * sigma / std::sqrt(1000.0));
  EXPECT_LT(m["shape_error"].get<double>(), 1e-12);  // a sphere fit of a sphere
  EXPECT_LT(std::abs(m["gain_error"].get<double>()), 1e-3);
  EXPECT_LT(m["heading_max_error_deg"].get<double>(), 0.05);
  // The truth file is itself a calibration: it scores zero.
  const json self = json::parse(
      run_magbench(dir, "evaluate " + shell_quoted(dir / "truth.json") + " " + shell_quoted(dir / "truth.json")).out);
  EXPECT_LT(self["offset_error"].get<double>(), 1e-12);
  EXPECT_LT(self["heading_max_error_deg"].get<double>(), 1e-9);
}

TEST(Cli, CalibrateWritesAtomicallyAndCanonicalFormsAgree) {
  ScratchDir dir;
  ASSERT_EQ(
      run_magbench(dir, "simulate " + kScenarios + "hard_iron_only.json -o " + shell_quoted(dir / "raw.csv")).exit_code,
      0);
  ASSERT_EQ(run_magbench(dir, "calibrate " + shell_quoted(dir / "raw.csv") + " -o " + shell_quoted(dir / "cal.json"))
                .exit_code,
            0);
  const RunResult upper = run_magbench(dir, "calibrate --canonical upper " + shell_quoted(dir / "raw.csv"));
  ASSERT_EQ(upper.exit_code, 0);
  const json a = json::parse(read_text(dir / "cal.json"));
  const json b = json::parse(upper.out);
  EXPECT_EQ(a["canonical"], "symmetric");
  EXPECT_EQ(b["canonical"], "upper");
  EXPECT_EQ(a["offset"], b["offset"]);
  std::size_t files = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir.path())) {
    EXPECT_EQ(entry.path().filename().string().find("magbench-tmp"), std::string::npos)
        << "a temporary file was left behind";
    ++files;
  }
  EXPECT_EQ(files, 2u);
}

TEST(Cli, PlanarCalibrationOfALevelTurn) {
  ScratchDir dir;
  ASSERT_EQ(run_magbench(dir, "simulate " + kScenarios +
                                  "planar_bench.json --set disturbance.object=none --set noise.sigma=0 "
                                  "--set noise.quantisation_step=0 -o " +
                                  shell_quoted(dir / "raw.csv") + " --truth " + shell_quoted(dir / "t.json"))
                .exit_code,
            0);
  // A 3-D fit refuses the plane and says what to do.
  const RunResult spatial = run_magbench(dir, "calibrate " + shell_quoted(dir / "raw.csv"));
  EXPECT_EQ(spatial.exit_code, 2);
  EXPECT_TRUE(spatial.out.empty());
  EXPECT_NE(spatial.err.find("samples span a plane"), std::string::npos) << spatial.err;
  EXPECT_NE(spatial.err.find("--planar"), std::string::npos);
  const RunResult planar =
      run_magbench(dir, "calibrate --method sphere --planar --field 276.67 " + shell_quoted(dir / "raw.csv"));
  ASSERT_EQ(planar.exit_code, 0) << planar.err;
  const json c = json::parse(planar.out);
  EXPECT_EQ(c["offset"].size(), 2u);
  EXPECT_EQ(c["matrix"].size(), 2u);
  EXPECT_EQ(c["planar"], true);
  write_text(dir / "c.json", planar.out);
  const json m = json::parse(
      run_magbench(dir, "evaluate " + shell_quoted(dir / "c.json") + " " + shell_quoted(dir / "t.json")).out);
  EXPECT_EQ(m["planar"], true);
  // Scale and non-orthogonality are outside the sphere model: the heading error shows them.
  EXPECT_LT(m["offset_error"].get<double>(), 3.0);
  EXPECT_GT(m["heading_max_error_deg"].get<double>(), 0.1);
}

TEST(Cli, CollinearInputIsRefused) {
  ScratchDir dir;
  std::string csv = "x,y,z\n";
  for (int i = 0; i < 100; ++i)
    csv += std::to_string(i) + "," + std::to_string(2 * i) + "," + std::to_string(-i) + "\n";
  write_text(dir / "line.csv", csv);
  const RunResult r = run_magbench(dir, "calibrate " + shell_quoted(dir / "line.csv"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(r.out.empty());
  EXPECT_NE(r.err.find("line.csv: samples lie along a line"), std::string::npos) << r.err;
}

struct BadCsv {
  std::string name;
  std::string content;
  std::string message;
};

class CliMalformedCsv : public ::testing::TestWithParam<BadCsv> {};

TEST_P(CliMalformedCsv, ExitsTwoWithTheLineAndNothingOnStdout) {
  ScratchDir dir;
  write_text(dir / "bad.csv", GetParam().content);
  const RunResult r = run_magbench(dir, "calibrate " + shell_quoted(dir / "bad.csv"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(r.out.empty()) << r.out;
  EXPECT_NE(r.err.find("bad.csv" + GetParam().message), std::string::npos) << r.err;
}

INSTANTIATE_TEST_SUITE_P(
    Files, CliMalformedCsv,
    ::testing::Values(BadCsv{"Empty", "", ": the file is empty"},
                      BadCsv{"HeaderOnly", "x,y,z\n", ":1: the header is not followed by any data rows"},
                      BadCsv{"TextInNumber", "x,y,z\n1,2,3\n1,two,3\n", ":3:3: expected a number in column 'y'"},
                      BadCsv{"NaN", "x,y,z\n1,2,NaN\n", ":2:5: column 'z' holds 'NaN'"},
                      BadCsv{"Inf", "x,y,z\ninf,2,3\n", ":2:1: column 'x' holds 'inf'"},
                      BadCsv{"MissingColumn", "x,y\n1,2\n", ":1: no header line names the columns x, y, z"},
                      BadCsv{"RaggedRow", "x,y,z\n1,2,3\n1,2\n", ":3: 2 fields, but the header on line 1 has 3"}),
    [](const ::testing::TestParamInfo<BadCsv>& info) { return info.param.name; });

TEST(Cli, BadFlagsAndFilesExitTwo) {
  ScratchDir dir;
  ASSERT_EQ(run_magbench(dir, "simulate " + kScenarios + "default.json -o " + shell_quoted(dir / "raw.csv")).exit_code,
            0);
  const std::string raw = shell_quoted(dir / "raw.csv");
  const struct {
    std::string args, message;
  } cases[] = {
      {"calibrate --method nope " + raw, "no method named 'nope'; registered methods: sphere"},
      {"calibrate --method sphere --opt window=3 " + raw, "method 'sphere' has no option 'window'"},
      {"calibrate --fit banana " + raw, "--fit 'banana': expected one of eye, diag, full"},
      {"calibrate --method sphere --fit full " + raw, "does not fit 'full'"},
      {"calibrate --field -3 " + raw, "--field: -3 is outside [1e-30 .. 1e+30]"},
      {"calibrate --columns x,y " + raw, "--columns names 2 columns; a 3-D calibration needs 3"},
      {"calibrate " + shell_quoted(dir / "missing.csv"), "missing.csv: cannot open the file"},
      {"simulate " + shell_quoted(dir / "missing.json"), "missing.json: cannot open the file"},
      {"simulate " + kScenarios + "default.json --set sensor.hardiron=[1,2,3]", "sensor.hardiron: unknown field"},
      {"evaluate " + raw + " " + raw, "raw.csv:1:1: not valid JSON"},
      {"frobnicate",
       "unknown command 'frobnicate'; commands: simulate, calibrate, evaluate, compare, merge, check, methods, apply, "
       "inspect, recommend"},
  };
  for (const auto& c : cases) {
    const RunResult r = run_magbench(dir, c.args);
    EXPECT_EQ(r.exit_code, 2) << c.args;
    EXPECT_TRUE(r.out.empty()) << c.args;
    EXPECT_NE(r.err.find(c.message), std::string::npos) << c.args << "\n" << r.err;
  }
}

// The refinements on Ceres report uncertainties and Ceres' summary; evaluate puts each error next to its
// Cramer-Rao bound when given the noise.
TEST(Cli, RefinementReportsUncertaintyAndEvaluateTheBoundRatios) {
  ScratchDir dir;
  const std::string raw = shell_quoted(dir / "raw.csv"), truth = shell_quoted(dir / "truth.json");
  ASSERT_EQ(run_magbench(dir, "simulate " + kScenarios + "default.json -o " + raw + " --truth " + truth).exit_code, 0);
  for (const char* method : {"ceres", "ml"}) {
    const RunResult cal =
        run_magbench(dir, std::string("calibrate --method ") + method + " --field 50 --opt loss=huber " + raw + " -o " +
                              shell_quoted(dir / "cal.json"));
    ASSERT_EQ(cal.exit_code, 0) << cal.err;
    const json out = json::parse(read_text(dir / "cal.json"));
    for (const char* key : {"offset", "scale_factors", "nonorthogonality_deg"}) {
      ASSERT_EQ(out["uncertainty"][key].size(), 3u) << method << " " << key;
      for (const auto& sd : out["uncertainty"][key]) EXPECT_GT(sd.get<double>(), 0.0) << method << " " << key;
    }
    EXPECT_EQ(out["refinement"]["termination"], "CONVERGENCE");
    EXPECT_EQ(out["refinement"]["loss"], "huber");
    EXPECT_GT(out["refinement"]["loss_scale"].get<double>(), 0.0);
    const RunResult eval =
        run_magbench(dir, "evaluate " + shell_quoted(dir / "cal.json") + " " + truth + " --noise 0.05");
    ASSERT_EQ(eval.exit_code, 0) << eval.err;
    const json e = json::parse(eval.out);
    // One recording's error over the RMS bound: of order one for an efficient solver.
    for (const char* key : {"offset", "shape", "magnitude"}) {
      EXPECT_GT(e["over_bound"][key].get<double>(), 0.05) << method << " " << key;
      EXPECT_LT(e["over_bound"][key].get<double>(), 4.0) << method << " " << key;
    }
    EXPECT_DOUBLE_EQ(e["over_bound"]["offset"].get<double>(),
                     e["offset_error"].get<double>() / e["cramer_rao"]["offset_rms"].get<double>());
  }
  const RunResult bad_init = run_magbench(dir, "calibrate --method ceres --opt init=nothing " + raw);
  EXPECT_EQ(bad_init.exit_code, 2);
  EXPECT_NE(bad_init.err.find("init"), std::string::npos) << bad_init.err;
  write_text(
      dir / "bare.json",
      R"({"offset": [0, 0, 0], "field_vector": [20, 0, 40], "distortion_matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]})");
  const RunResult no_scenario = run_magbench(
      dir, "evaluate " + shell_quoted(dir / "cal.json") + " " + shell_quoted(dir / "bare.json") + " --noise 0.05");
  EXPECT_EQ(no_scenario.exit_code, 2);
  EXPECT_NE(no_scenario.err.find("scenario"), std::string::npos) << no_scenario.err;
}

TEST(Cli, MethodsListsTheRegistry) {
  ScratchDir dir;
  const RunResult r = run_magbench(dir, "methods --verbose");
  ASSERT_EQ(r.exit_code, 0);
  EXPECT_NE(r.out.find("sphere"), std::string::npos);
  EXPECT_NE(r.out.find("fits: eye"), std::string::npos);
  // ml's line describes the formulation that runs by default.
  const std::size_t ml = r.out.find("\nml ");
  ASSERT_NE(ml, std::string::npos) << r.out;
  const std::string ml_line = r.out.substr(ml + 1, r.out.find('\n', ml + 1) - ml - 1);
  EXPECT_NE(ml_line.find("variable projection"), std::string::npos) << ml_line;
}

TEST(Cli, CalibrateSummarisesOnStderrAndKeepsStdoutForTheJson) {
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

TEST(Cli, InspectSuggestsPlanarForARecordingTurnedAboutOneAxis) {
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

TEST(Cli, ComparePrintsProgressLinesToANonTerminal) {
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

TEST(Cli, CompareWritesItsFilesOrExitsTwo) {
  testing::ScratchDir dir;
  const std::string experiment = std::string(MAGBENCH_SOURCE_DIR) + "/bench/experiments/bound_ratios.json";
  const auto run = testing::run_magbench(
      dir, fmt::format("compare '{}' --trials 2 --threads 2 -o '{}'", experiment, (dir / "out").string()));
  ASSERT_EQ(run.exit_code, 0) << run.err;
  for (const char* file : {"results.csv", "results.json", "SUMMARY.md", "time.csv"}) {
    EXPECT_FALSE(testing::read_text(dir / "out" / file).empty()) << file;
  }
  const json results = json::parse(testing::read_text(dir / "out" / "results.json"));
  EXPECT_EQ(results["experiment"], "bound_ratios");
  EXPECT_FALSE(results["rows"].empty());
  EXPECT_TRUE(results["rows"][0].contains("offset_over_bound"));
  testing::write_text(dir / "bad.json", "{\"solvers\": \"all\",\n \"scenario\": 3}");
  const auto bad = testing::run_magbench(dir, fmt::format("compare '{}'", (dir / "bad.json").string()));
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.err.find("scenario"), std::string::npos) << bad.err;
  EXPECT_TRUE(bad.out.empty());
}

}  // namespace
}  // namespace magbench
