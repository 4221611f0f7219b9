// Real and simulated recordings through inspect, recommend, calibrate --gates/--emit and apply.
#include <gtest/gtest.h>

#include <fmt/format.h>

#include <nlohmann/json.hpp>

#include "magbench/io/csv.hpp"
#include "magbench/quality/inspect.hpp"
#include "magbench/simulate/simulator.hpp"
#include "magbench/solvers/registry.hpp"
#include "test_support.hpp"

namespace magbench {
namespace {

using nlohmann::json;
using testing::kAccMag;
using testing::kQmc;
using testing::kScenarios;
using testing::read_text;
using testing::run_magbench;
using testing::RunResult;
using testing::ScratchDir;
using testing::write_text;

const std::string kData = std::string(MAGBENCH_SOURCE_DIR) + "/tests/data/";

using testing::shell_quoted;

Samples<3> simulated(const std::string& scenario, const std::vector<std::string>& overrides = {}) {
  nlohmann::json doc = json::parse(read_text(kScenarios + scenario));
  for (const auto& o : overrides) apply_override(doc, o);
  return simulate(scenario_from_json(doc, scenario)).raw;
}

// Directions on three great circles (rotations about X, Y and Z), a 50 uT field, hard iron.
Samples<3> three_great_circles() {
  Samples<3> raw(3, 360);
  for (int i = 0; i < 360; ++i) {
    const double a = deg_to_rad(3.0 * (i % 120));
    const Vector3 d = i < 120   ? Vector3(0, std::cos(a), std::sin(a))
                      : i < 240 ? Vector3(std::cos(a), 0, std::sin(a))
                                : Vector3(std::cos(a), std::sin(a), 0);
    raw.col(i) =
        50.0 * d + Vector3(10, -5, 3) + 0.01 * Vector3(std::sin(7.0 * i), std::cos(5.0 * i), std::sin(3.0 * i));
  }
  return raw;
}

TEST(Inspect, ClassifiesTheMotionOfEachKindOfRecording) {
  EXPECT_EQ(inspect_recording(simulated("default.json"), {}).motion, Motion::kFullTumble);
  EXPECT_EQ(inspect_recording(simulated("tumble.json"), {}).motion, Motion::kFullTumble);
  const InspectReport cap = inspect_recording(simulated("cap60.json"), {});
  EXPECT_EQ(cap.motion, Motion::kCap);
  EXPECT_NEAR(cap.cap_half_angle_deg, 60.0, 3.0);
  EXPECT_EQ(inspect_recording(simulated("planar_bench.json"), {}).motion, Motion::kPlanar);
  EXPECT_EQ(inspect_recording(three_great_circles(), {}).motion, Motion::kGreatCircles);
  // Held still: one orientation, noise only.
  Samples<3> still = Samples<3>::Zero(3, 500);
  for (int i = 0; i < 500; ++i)
    still.col(i) = Vector3(20, -30, 41) + 0.05 * Vector3(std::sin(7.0 * i), std::cos(5.0 * i), std::sin(3.0 * i));
  const InspectReport held = inspect_recording(still, {});
  EXPECT_EQ(held.motion, Motion::kStill);
  ASSERT_EQ(held.findings.size(), 1u);
  EXPECT_NE(held.findings[0].problem.find("the sensor was held still"), std::string::npos);
}

TEST(Inspect, TheSharedRecordingsAreFullTumblesWithEveryParameterDetermined) {
  for (const auto& path : {kQmc, kAccMag}) {
    const SampleTable table = read_samples(path, {{"mx", "my", "mz"}});
    const InspectReport r = inspect_recording(table.values, {});
    EXPECT_EQ(r.motion, Motion::kFullTumble) << path;
    EXPECT_GT(r.coverage, 0.9) << path;
    EXPECT_LT(r.condition_number, 100.0) << path;
    EXPECT_TRUE(r.undetermined.empty()) << path;
    EXPECT_TRUE(r.saturated.empty()) << path;
  }
}

TEST(Inspect, PartialCoverageIsIllConditionedAndTheAdviceSaysWhichAxisToTurn) {
  const InspectReport full = inspect_recording(simulated("default.json"), {});
  EXPECT_LT(full.condition_number, 100.0);
  EXPECT_TRUE(full.findings.empty());
  const InspectReport cap =
      inspect_recording(simulated("default.json", {"sampling.pattern=cap", "sampling.cap_half_angle_deg=20"}), {});
  EXPECT_GT(cap.condition_number, 1e4);
  bool axis_advice = false, condition_line = false;
  for (const auto& f : cap.findings) {
    axis_advice |= f.advice.find("so that the Z axis points up and down") != std::string::npos;
    condition_line |= f.problem.find("poorly determined") != std::string::npos;
  }
  EXPECT_TRUE(axis_advice);
  EXPECT_TRUE(condition_line);
  // A plane: the offset along its normal cannot be determined at all.
  const InspectReport plane = inspect_recording(simulated("planar_bench.json"), {});
  EXPECT_FALSE(std::isfinite(plane.condition_number));
  ASSERT_EQ(plane.findings.size(), 1u);
  EXPECT_NE(plane.findings[0].advice.find("--planar"), std::string::npos);
}

TEST(Inspect, FindsSaturationOutliersAndRepeats) {
  const InspectReport r = inspect_recording(
      simulated("default.json", {"noise.saturation=60", "noise.outlier_fraction=0.03", "noise.outlier_min=10"}), {});
  ASSERT_EQ(r.saturated.size(), 2u);  // the X and Z axes reach 60 uT, Y does not
  EXPECT_NE(r.saturated[0].find("X at 60"), std::string::npos);
  EXPECT_GE(r.outliers, 30);  // the 30 gross errors at least (the clipped samples come on top)
  InspectOptions with_repeats;
  with_repeats.repeated_rows = 2000;
  const InspectReport held = inspect_recording(simulated("default.json"), with_repeats);
  ASSERT_EQ(held.findings.size(), 1u);
  EXPECT_NE(held.findings[0].problem.find("2000 rows (66.7 %) repeat the row before them"), std::string::npos)
      << held.findings[0].problem;
}

TEST(Inspect, PlanarDataGetCircleCoverage) {
  const Samples<3> ring = simulated("planar_bench.json");
  const InspectReport r = inspect_planar_recording(ring.topRows<2>(), {});
  EXPECT_EQ(r.motion, Motion::kPlanar);
  EXPECT_EQ(r.coverage, 1.0);
  EXPECT_LT(r.largest_gap_deg, 10.0);
  // Half a turn only.
  Samples<2> half(2, 100);
  for (int i = 0; i < 100; ++i) half.col(i) = Eigen::Vector2d(std::cos(0.0314 * i), std::sin(0.0314 * i)) * 30.0;
  const InspectReport h = inspect_planar_recording(half, {});
  EXPECT_NEAR(h.largest_gap_deg, 180.0, 5.0);
  ASSERT_FALSE(h.findings.empty());
  EXPECT_NE(h.findings.back().advice.find("full circle"), std::string::npos);
}

TEST(CliRecordings, InspectClassifiesTheSharedRecordingsAndPlotsThem) {
  ScratchDir dir;
  for (const auto& path : {kQmc, kAccMag}) {
    const RunResult r = run_magbench(dir, "inspect --json " + shell_quoted(path));
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const json report = json::parse(r.out);
    EXPECT_EQ(report["motion"], "full tumble") << path;
    EXPECT_EQ(report["outliers"], 0) << path;
  }
  const RunResult text =
      run_magbench(dir, "inspect " + shell_quoted(kAccMag) + " --plot " + shell_quoted(dir / "accmag"));
  ASSERT_EQ(text.exit_code, 0) << text.err;
  EXPECT_NE(text.out.find("motion: full tumble"), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("no problems found"), std::string::npos) << text.out;
  for (const char* ext : {".csv", ".png", ".svg"})
    EXPECT_TRUE(std::filesystem::exists(dir / (std::string("accmag") + ext))) << ext;
}

TEST(CliRecordings, RecommendRanksEverySolverAndPrefersAccurateOnes) {
  ScratchDir dir;
  const RunResult r = run_magbench(dir, "recommend --json --trials 5 " + shell_quoted(kAccMag));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json rec = json::parse(r.out);
  std::size_t spatial = 0;
  // recommend ranks every 3-D solver but the firmware emulations (they need the data's units).
  for (const auto& s : registered_solvers()) spatial += s->supports_spatial() && s->working_units() == nullptr ? 1 : 0;
  ASSERT_EQ(rec["ranked"].size(), spatial);
  double best = 1e9;
  for (const auto& row : rec["ranked"]) {
    ASSERT_TRUE(row["converged"].get<bool>()) << row.dump();
    best = std::min(best, row["heading_rms_deg"].get<double>());
  }
  // The sphere (hard iron only) is the least accurate; the recommendation is within 10 % of the best.
  EXPECT_EQ(rec["ranked"].back()["method"], "sphere");
  // The recommendation is as good as the best for a compass (within 10 %), and no other such one-pass
  // solver has a smaller offset error.
  json chosen;
  for (const auto& row : rec["ranked"]) {
    if (row["method"] == rec["recommended"]) chosen = row;
  }
  ASSERT_FALSE(chosen.is_null());
  EXPECT_LE(chosen["heading_rms_deg"].get<double>(), 1.1 * best);
  EXPECT_TRUE(find_solver(chosen["method"].get<std::string>()).reads_samples_once());
  for (const auto& row : rec["ranked"]) {
    if (row["heading_rms_deg"].get<double>() <= 1.1 * best &&
        find_solver(row["method"].get<std::string>()).reads_samples_once()) {
      EXPECT_GE(row["offset_rms"].get<double>(), chosen["offset_rms"].get<double>()) << row["method"];
    }
  }
  const RunResult text = run_magbench(dir, "recommend --trials 2 --budget-us 0.001 " + shell_quoted(kAccMag));
  EXPECT_EQ(text.exit_code, 1);
  EXPECT_TRUE(text.out.empty()) << text.out;  // exit 1: the ranking and the reason on stderr
  EXPECT_NE(text.err.find("no recommendation: no solver converged on every fold and trial within 0.001 us"),
            std::string::npos)
      << text.err;
}

TEST(CliRecordings, GatesAndEveryExportApplyToTheSameCorrectedSamples) {
  ScratchDir dir;
  const std::string cal = shell_quoted(dir / "cal.json");
  // --no-accel: the sensor-frame calibration every format can store (the recording has accelerometer columns,
  // which would align W to them, and ardupilot/px4/motioncal store a symmetric matrix).
  const RunResult gated = run_magbench(
      dir, "calibrate --method ellipsoid --no-accel --gates --units G " + shell_quoted(kAccMag) + " -o " + cal);
  ASSERT_EQ(gated.exit_code, 0) << gated.err;
  const json out = json::parse(read_text(dir / "cal.json"));
  for (const char* firmware : {"ardupilot", "px4", "motioncal"})
    EXPECT_EQ(out["gates"][firmware]["verdict"], "pass") << firmware;
  EXPECT_NE(gated.err.find("ardupilot  radius"), std::string::npos) << gated.err;
  const RunResult reference = run_magbench(dir, "apply " + cal + " " + shell_quoted(kAccMag));
  ASSERT_EQ(reference.exit_code, 0) << reference.err;
  const SampleTable expected = parse_samples(reference.out, {{"x", "y", "z"}}, "reference");
  for (const char* format : {"c", "ardupilot", "px4", "matlab", "magneto", "motioncal"}) {
    const auto file = dir / (std::string("cal.") + format);
    ASSERT_EQ(run_magbench(dir, fmt::format("calibrate --method ellipsoid --no-accel --units G --emit {} {} -o {}",
                                            format, shell_quoted(kAccMag), shell_quoted(file)))
                  .exit_code,
              0)
        << format;
    const RunResult applied = run_magbench(dir, "apply " + shell_quoted(file) + " " + shell_quoted(kAccMag));
    ASSERT_EQ(applied.exit_code, 0) << format << applied.err;
    const SampleTable got = parse_samples(applied.out, {{"x", "y", "z"}}, format);
    EXPECT_LT((got.values - expected.values).cwiseAbs().maxCoeff(), 1e-9) << format;
  }
}

TEST(CliRecordings, ReadsNumberedColumnsWhitespaceTextScaleAndRepeats) {
  ScratchDir dir;
  // The accmag recording as whitespace-separated text, every row written three times, in milligauss.
  const SampleTable table = read_samples(kAccMag, {{"mx", "my", "mz"}});
  std::string text = "# time mx my mz (mG)\n";
  for (Eigen::Index i = 0; i < table.values.cols(); ++i) {
    for (int k = 0; k < 3; ++k) {
      text += fmt::format("{}\t{}  {}  {}\n", i, 1000.0 * table.values(0, i), 1000.0 * table.values(1, i),
                          1000.0 * table.values(2, i));
    }
  }
  write_text(dir / "held.txt", text);
  const RunResult r = run_magbench(dir, "calibrate --columns 2,3,4 --scale 0.001 " + shell_quoted(dir / "held.txt"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json out = json::parse(r.out);
  EXPECT_EQ(out["samples"], table.values.cols());
  EXPECT_EQ(out["input"]["repeated_rows"], 2 * table.values.cols());
  EXPECT_EQ(out["input"]["separator"], "whitespace");
  const json direct = json::parse(run_magbench(dir, "calibrate " + shell_quoted(kAccMag)).out);
  EXPECT_NEAR(out["field"].get<double>(), direct["field"].get<double>(), 1e-12);
  const RunResult kept =
      run_magbench(dir, "calibrate --keep-repeats --columns 2,3,4 " + shell_quoted(dir / "held.txt"));
  EXPECT_EQ(json::parse(kept.out)["samples"], 3 * table.values.cols());
}

TEST(CliRecordings, BadFilesExitTwoWithAMessage) {
  ScratchDir dir;
  write_text(dir / "binary.csv", std::string("x,y,z\n1,2,3\n\x7f"
                                             "ELF\0\0\x01",
                                             20));
  write_text(dir / "truncated.csv", "x,y,z\n1,2,3\n4,5,6\n7,8");
  std::string same = "x,y,z\n";
  for (int i = 0; i < 500; ++i) same += "12.5,-3,40\n";
  write_text(dir / "same.csv", same);
  const auto plane = simulated("planar_bench.json");
  write_text(dir / "plane.csv", format_csv({"x", "y", "z"}, plane));
  const struct {
    std::string args, message;
  } cases[] = {
      {"calibrate " + shell_quoted(dir / "binary.csv"), "binary.csv:3: the file is binary"},
      {"inspect " + shell_quoted(dir / "binary.csv"), "binary.csv:3: the file is binary"},
      {"calibrate " + shell_quoted(dir / "truncated.csv"), "truncated.csv:4: 2 fields, but the header on line 1 has 3"},
      {"apply " + shell_quoted(dir / "truncated.csv") + " " + shell_quoted(dir / "truncated.csv"),
       "truncated.csv: not a calibration"},
      {"inspect " + shell_quoted(dir / "same.csv"), "same.csv: every one of the 500 rows is the same reading"},
      {"inspect --keep-repeats " + shell_quoted(dir / "same.csv"),
       "same.csv: every one of the 500 rows is the same reading"},
      {"calibrate " + shell_quoted(dir / "same.csv"), "same.csv: "},
      {"recommend " + shell_quoted(dir / "plane.csv"), "plane.csv: the samples lie in a plane"},
      {"calibrate --method ellipsoid " + shell_quoted(dir / "plane.csv"), "plane.csv: samples span a plane"},
      {"calibrate --emit arduino " + shell_quoted(dir / "plane.csv"),
       "--emit 'arduino': expected one of json, c, ardupilot"},
      {"calibrate --gates --units furlongs " + shell_quoted(dir / "plane.csv"),
       "--units 'furlongs': expected nT, uT, mG or G"},
  };
  for (const auto& c : cases) {
    const RunResult r = run_magbench(dir, c.args);
    EXPECT_EQ(r.exit_code, 2) << c.args << "\n" << r.err;
    EXPECT_TRUE(r.out.empty()) << c.args;
    EXPECT_NE(r.err.find(c.message), std::string::npos) << c.args << "\n" << r.err;
  }
}

// Ten million rows stream through a fixed buffer; a bad value on the last line is still found and named.
TEST(CliRecordings, TenMillionRowsStreamAndTheLastLineIsChecked) {
  ScratchDir dir;
  {
    std::string chunk;
    std::FILE* f = std::fopen((dir / "big.csv").c_str(), "wb");
    ASSERT_NE(f, nullptr);
    std::fputs("x,y,z\n", f);
    for (int i = 0; i < 10000000; ++i) {
      fmt::format_to(std::back_inserter(chunk), "{},{},{}\n", i % 1000, (i / 1000) % 1000, i % 997);
      if (chunk.size() > (1u << 20)) {
        std::fwrite(chunk.data(), 1, chunk.size(), f);
        chunk.clear();
      }
    }
    chunk += "1,2,x3\n";
    std::fwrite(chunk.data(), 1, chunk.size(), f);
    std::fclose(f);
  }
  const RunResult r = run_magbench(dir, "calibrate " + shell_quoted(dir / "big.csv"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("big.csv:10000002:5: expected a number in column 'z', found 'x3'"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace magbench
