// Issue 12, items 1-3, 14, 15, 20 (exports and gates), 21: firmware units, apply's scale/rows/columns, the one
// calibration check, the reader's edge cases and standard input, planar exports.
#include <gtest/gtest.h>

#include <fmt/format.h>

#include <cstdint>
#include <limits>
#include <nlohmann/json.hpp>
#include <type_traits>

#include "magbench/firmware/exports.hpp"
#include "magbench/io/csv.hpp"
#include "magbench/models/calibration.hpp"
#include "test_support.hpp"

namespace magbench {
namespace {

using nlohmann::json;
using testing::expect_refused;
using testing::kScenarios;
using testing::number_after;
using testing::read_text;
using testing::run_magbench;
using testing::RunResult;
using testing::ScratchDir;
using testing::shell_quoted;
using testing::write_text;

// A simulated recording in microtesla (hard_iron_only.json records "units": "uT") and its calibration JSON.
struct Recorded {
  ScratchDir dir;
  std::string raw, cal;
  json calibration;
  Recorded() : raw(shell_quoted(dir / "raw.csv")), cal(shell_quoted(dir / "cal.json")) {
    EXPECT_EQ(run_magbench(dir, "simulate " + kScenarios + "hard_iron_only.json -o " + raw).exit_code, 0);
    const RunResult r = run_magbench(dir, "calibrate --method ellipsoid --field 50 --units uT " + raw + " -o " + cal);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    calibration = json::parse(read_text(dir / "cal.json"));
  }
  RunResult run(const std::string& args) const { return run_magbench(dir, args); }
};

TEST(CliFirmwareUnits, CalibrateRecordsTheUnitsAndExportsConvertThemToTheFirmwareUnits) {
  const Recorded rec;
  EXPECT_EQ(rec.calibration["units"], "uT");
  const json& offset = rec.calibration["offset"];
  const double field = rec.calibration["field"];
  // ArduPilot: milligauss, 1 uT = 10 mG, and it adds COMPASS_OFS (minus the offset).
  const RunResult ardupilot = rec.run("calibrate --method ellipsoid --field 50 --units uT --emit ardupilot " + rec.raw);
  ASSERT_EQ(ardupilot.exit_code, 0) << ardupilot.err;
  const char* axes = "XYZ";
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(number_after(ardupilot.out, fmt::format("COMPASS_OFS_{},", axes[i])), -offset[i].get<double>() * 10.0);
    EXPECT_EQ(number_after(ardupilot.out, fmt::format("COMPASS_DIA_{},", axes[i])),
              rec.calibration["matrix"][i][i].get<double>());
  }
  EXPECT_EQ(number_after(ardupilot.out, "; field "), field * 10.0);
  EXPECT_NE(ardupilot.out.find("milligauss"), std::string::npos) << ardupilot.out;
  EXPECT_NE(ardupilot.out.find("COMPASS_ORIENT"), std::string::npos) << ardupilot.out;  // the frame
  // PX4: gauss, 1 uT = 0.01 G, subtracted.
  const RunResult px4 = rec.run("calibrate --method ellipsoid --field 50 --units uT --emit px4 " + rec.raw);
  ASSERT_EQ(px4.exit_code, 0) << px4.err;
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(number_after(px4.out, fmt::format("CAL_MAG0_{}OFF ", axes[i])), offset[i].get<double>() / 100.0);
  }
  EXPECT_NE(px4.out.find("sensor frame, applied before the board-orientation rotation"), std::string::npos) << px4.out;
  // MotionCal: microtesla; from milligauss data it divides by 10.
  const RunResult motioncal = rec.run("calibrate --method ellipsoid --field 50 --units uT --emit motioncal " + rec.raw);
  ASSERT_EQ(motioncal.exit_code, 0) << motioncal.err;
  EXPECT_EQ(number_after(motioncal.out, "Magnetic Offset\n"), offset[0].get<double>());
  EXPECT_NE(motioncal.out.find("microtesla"), std::string::npos);
  // The formats in the data's units say which.
  for (const char* format : {"c", "matlab", "magneto"}) {
    const RunResult r =
        rec.run(fmt::format("calibrate --method ellipsoid --field 50 --units uT --emit {} {}", format, rec.raw));
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_NE(r.out.find("data units: uT"), std::string::npos) << format << "\n" << r.out;
  }
}

TEST(CliFirmwareUnits, FirmwareExportsWithoutUnitsAreRefusedNamingUnits) {
  const Recorded rec;
  for (const char* format : {"ardupilot", "px4", "motioncal"}) {
    const std::string args = fmt::format("calibrate --method ellipsoid --emit {} {} -o {}", format, rec.raw,
                                         shell_quoted(rec.dir / "out.param"));
    expect_refused(rec.run(args), "--units", args);
    EXPECT_FALSE(std::filesystem::exists(rec.dir / "out.param")) << format;
  }
  // A hand-written parameter file says nothing of the recording's units: apply needs --units.
  write_text(rec.dir / "hand.param",
             "COMPASS_OFS_X,-150\nCOMPASS_OFS_Y,100\nCOMPASS_OFS_Z,-250\nCOMPASS_DIA_X,1\nCOMPASS_DIA_Y,1\n"
             "COMPASS_DIA_Z,1\nCOMPASS_ODI_X,0\nCOMPASS_ODI_Y,0\nCOMPASS_ODI_Z,0\n");
  const std::string args = "apply " + shell_quoted(rec.dir / "hand.param") + " " + rec.raw;
  expect_refused(rec.run(args), "--units", args);
  // With --units the milligauss offsets are converted to the recording's microtesla: 150 mG = 15 uT.
  const RunResult applied = rec.run(args + " --units uT");
  ASSERT_EQ(applied.exit_code, 0) << applied.err;
  const SampleTable corrected = parse_samples(applied.out, {{"x", "y", "z"}}, "applied");
  const SampleTable raw = read_samples((rec.dir / "raw.csv").string(), {{"x", "y", "z"}, 1.0, false});
  ASSERT_EQ(corrected.values.cols(), raw.values.cols());
  EXPECT_NEAR(corrected.values(0, 0), raw.values(0, 0) - 15.0, 1e-12);
  EXPECT_NEAR(corrected.values(2, 0), raw.values(2, 0) - 25.0, 1e-12);
}

TEST(CliFirmwareUnits, ApplyConvertsEveryExportBackToTheRecordingsUnits) {
  const Recorded rec;
  const RunResult reference = rec.run("apply " + rec.cal + " " + rec.raw);
  ASSERT_EQ(reference.exit_code, 0) << reference.err;
  const SampleTable expected = parse_samples(reference.out, {{"x", "y", "z"}}, "reference");
  // The same recording in milligauss (x 10), for applying the exports in the firmware's own units.
  const SampleTable raw = read_samples((rec.dir / "raw.csv").string(), {{"x", "y", "z"}, 1.0, false});
  write_text(rec.dir / "raw_mG.csv", format_csv({"x", "y", "z"}, 10.0 * raw.values));
  for (const char* format : {"c", "ardupilot", "px4", "matlab", "magneto", "motioncal"}) {
    const auto file = shell_quoted(rec.dir / (std::string("cal.") + format));
    ASSERT_EQ(rec.run(fmt::format("calibrate --method ellipsoid --field 50 --units uT --emit {} {} -o {}", format,
                                  rec.raw, file))
                  .exit_code,
              0);
    const RunResult applied = rec.run("apply " + file + " " + rec.raw);
    ASSERT_EQ(applied.exit_code, 0) << format << applied.err;
    const SampleTable got = parse_samples(applied.out, {{"x", "y", "z"}}, format);
    EXPECT_LT((got.values - expected.values).cwiseAbs().maxCoeff(), 1e-9 * 50.0) << format;
    // In milligauss: the corrected field is ten times the microtesla one.
    const RunResult in_mg = rec.run("apply " + file + " --units mG " + shell_quoted(rec.dir / "raw_mG.csv"));
    ASSERT_EQ(in_mg.exit_code, 0) << format << in_mg.err;
    const SampleTable got_mg = parse_samples(in_mg.out, {{"x", "y", "z"}}, format);
    EXPECT_LT((got_mg.values - 10.0 * expected.values).cwiseAbs().maxCoeff(), 1e-9 * 500.0) << format;
  }
}

TEST(CliApply, AppliesTheRecordedScaleAndSaysSo) {
  const Recorded rec;
  // The recording as counts of 0.15 uT, with a time and an accelerometer column around it.
  const SampleTable raw = read_samples((rec.dir / "raw.csv").string(), {{"x", "y", "z"}, 1.0, false});
  std::string counts = "t,ax,x,y,z\n";
  for (Eigen::Index i = 0; i < raw.values.cols(); ++i) {
    counts += fmt::format("{}.5,0.0{},{},{},{}\n", i, i % 7, raw.values(0, i) / 0.15, raw.values(1, i) / 0.15,
                          raw.values(2, i) / 0.15);
  }
  write_text(rec.dir / "counts.csv", counts);
  const std::string counts_path = shell_quoted(rec.dir / "counts.csv");
  ASSERT_EQ(rec.run("calibrate --method ellipsoid --field 50 --scale 0.15 " + counts_path + " -o " + rec.cal).exit_code,
            0);
  const RunResult applied = rec.run("apply " + rec.cal + " " + counts_path);
  ASSERT_EQ(applied.exit_code, 0) << applied.err;
  EXPECT_EQ(applied.out.rfind("# ", 0), 0u) << applied.out.substr(0, 200);
  EXPECT_NE(applied.out.substr(0, applied.out.find('\n')).find("scale 0.15 (recorded in the calibration)"),
            std::string::npos)
      << applied.out.substr(0, 200);
  const SampleTable got = parse_samples(applied.out, {{"x", "y", "z"}}, "applied");
  // corrected = W (0.15 counts - offset): |corrected| is near the 50 uT field, not 50 / 0.15.
  const Eigen::ArrayXd magnitude = got.values.colwise().norm().transpose().array();
  EXPECT_LT((magnitude - 50.0).abs().maxCoeff(), 1.0);
  const std::string mismatch = "apply " + rec.cal + " --scale 0.2 " + counts_path;
  expect_refused(rec.run(mismatch), "--scale 0.2", mismatch);
  const RunResult same = rec.run("apply " + rec.cal + " --scale 0.15 " + counts_path);
  EXPECT_EQ(same.exit_code, 0) << same.err;
  EXPECT_EQ(same.out.substr(same.out.find('\n')), applied.out.substr(applied.out.find('\n')));
  EXPECT_NE(same.out.substr(0, same.out.find('\n')).find("scale 0.15 (given by --scale, as recorded)"),
            std::string::npos)
      << same.out.substr(0, 200);
}

TEST(CliApply, KeepsEveryRowAndPassesThroughTheOtherColumns) {
  ScratchDir dir;
  std::string csv = "t,mx,ax,my,mz,note\n";
  for (int i = 0; i < 300; ++i) {
    const double a = 0.05 * i, b = 0.11 * i;
    const std::string row = fmt::format("{:.3f},{},{}e-1,{},{},n{}\n", 0.01 * i, 30 + 50 * std::cos(a) * std::cos(b),
                                        i % 10, -5 + 50 * std::sin(a) * std::cos(b), 12 + 50 * std::sin(b), i);
    csv += row;
    if (i % 50 == 0) csv += row;  // a repeated row (sample-and-hold)
  }
  write_text(dir / "log.csv", csv);
  write_text(dir / "cal.json", R"({"offset": [30, -5, 12], "matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "field": 50})");
  const RunResult r =
      run_magbench(dir, "apply " + shell_quoted(dir / "cal.json") + " " + shell_quoted(dir / "log.csv"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::vector<std::string> in_lines, out_lines;
  for (std::size_t s = 0, e; (e = csv.find('\n', s)) != std::string::npos; s = e + 1)
    in_lines.push_back(csv.substr(s, e - s));
  for (std::size_t s = 0, e; (e = r.out.find('\n', s)) != std::string::npos; s = e + 1) {
    if (r.out[s] != '#') out_lines.push_back(r.out.substr(s, e - s));
  }
  ASSERT_EQ(out_lines.size(), in_lines.size());  // every row, repeats included
  EXPECT_EQ(out_lines[0], "t,x,ax,y,z,note");    // the corrected columns where the raw ones were
  for (std::size_t i = 1; i < in_lines.size(); ++i) {
    std::vector<std::string> in, out;
    for (auto* fields : {&in, &out}) {
      const std::string& line = fields == &in ? in_lines[i] : out_lines[i];
      for (std::size_t s = 0;;) {
        const std::size_t c = line.find(',', s);
        fields->push_back(line.substr(s, c == std::string::npos ? std::string::npos : c - s));
        if (c == std::string::npos) break;
        s = c + 1;
      }
    }
    ASSERT_EQ(out.size(), 6u) << out_lines[i];
    EXPECT_EQ(out[0], in[0]);  // passed through byte for byte
    EXPECT_EQ(out[2], in[2]);
    EXPECT_EQ(out[5], in[5]);
    EXPECT_NEAR(std::stod(out[1]), std::stod(in[1]) - 30.0, 1e-12);
    EXPECT_NEAR(std::stod(out[4]), std::stod(in[4]) - 12.0, 1e-12);
  }
}

TEST(CliApply, RefusesAFieldItCannotPassThrough) {
  ScratchDir dir;
  write_text(dir / "log.txt", "t x y z\n0 1 2 3\n1,5 2 3 4\n");
  write_text(dir / "cal.json", R"({"offset": [0, 0, 0], "matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "field": 50})");
  const std::string args = "apply " + shell_quoted(dir / "cal.json") + " " + shell_quoted(dir / "log.txt");
  expect_refused(run_magbench(dir, args),
                 "log.txt: data row 2, column t holds '1,5': a comma cannot pass into the CSV output", args);
}

TEST(CliCalibrationCheck, SingularAbsurdAndIllConditionedCalibrationsAreRefusedByApplyEvaluateAndImports) {
  ScratchDir dir;
  ASSERT_EQ(run_magbench(dir, "simulate " + kScenarios + "hard_iron_only.json -o " + shell_quoted(dir / "raw.csv") +
                                  " --truth " + shell_quoted(dir / "truth.json"))
                .exit_code,
            0);
  const struct {
    std::string name, matrix, message;
  } cases[] = {
      {"zero", "[[0,0,0],[0,0,0],[0,0,0]]", "singular"},
      {"rank2", "[[1,0,0],[0,1,0],[0,0,0]]", "singular"},
      {"huge", "[[1e308,0,0],[0,1e308,0],[0,0,1e308]]", "outside 1e-60 .. 1e+60"},
      {"illconditioned", "[[1,0,0],[0,1,0],[0,0,1e-7]]", "condition number"},
  };
  for (const auto& c : cases) {
    write_text(dir / (c.name + ".json"), R"({"offset":[0,0,0],"field":50,"matrix":)" + c.matrix + "}");
    const std::string cal = shell_quoted(dir / (c.name + ".json"));
    const std::string apply =
        "apply " + cal + " " + shell_quoted(dir / "raw.csv") + " -o " + shell_quoted(dir / "out.csv");
    expect_refused(run_magbench(dir, apply), c.message, apply);
    EXPECT_FALSE(std::filesystem::exists(dir / "out.csv"));
    const std::string evaluate = "evaluate " + cal + " " + shell_quoted(dir / "truth.json");
    expect_refused(run_magbench(dir, evaluate), c.message, evaluate);
  }
  // Every export format refuses to write such a calibration.
  Calibration<3> singular;
  singular.compensation_matrix(2, 2) = 0.0;
  for (const auto& name : export_format_names()) {
    if (name == "json") continue;
    EXPECT_THROW(export_calibration(singular, parse_export_format(name), "test", "uT"), InputError) << name;
  }
}

// The stated limit is the one applied: condition number 1e6 passes, a little more does not.
TEST(CliCalibrationCheck, TheConditionNumberLimitIsTheDocumentedOne) {
  Calibration<3> c;
  c.compensation_matrix(2, 2) = 1.0 / kMaxConditionNumber;
  EXPECT_EQ(calibration_problem(c), "");
  c.compensation_matrix(2, 2) = 0.99 / kMaxConditionNumber;
  EXPECT_NE(calibration_problem(c).find("condition number 1.01e+06"), std::string::npos) << calibration_problem(c);
  Calibration<2> planar;
  planar.offset(0) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(calibration_problem(planar).find("non-finite"), std::string::npos);
}

TEST(CliCalibrationCheck, MalformedNumbersAndRepeatedKeysInAnExportAreRefusedWithTheirPlace) {
  ScratchDir dir;
  ASSERT_EQ(
      run_magbench(dir, "simulate " + kScenarios + "hard_iron_only.json -o " + shell_quoted(dir / "raw.csv")).exit_code,
      0);
  const std::string good =
      "COMPASS_OFS_X,-150\nCOMPASS_OFS_Y,100\nCOMPASS_OFS_Z,-250\nCOMPASS_DIA_X,1\nCOMPASS_DIA_Y,1\n"
      "COMPASS_DIA_Z,1\nCOMPASS_ODI_X,0\nCOMPASS_ODI_Y,0\nCOMPASS_ODI_Z,0\n";
  const struct {
    std::string name, text, message;
  } cases[] = {
      {"malformed",
       "COMPASS_DIA_X,1.2.3\n" + good.substr(good.find("COMPASS_DIA_Y")) + good.substr(0, good.find("COMPASS_DIA_X")),
       "malformed.param:1:15: expected a finite number after 'COMPASS_DIA_X,', found '1.2.3'"},
      {"repeated", good + "COMPASS_OFS_Y,7\n", "repeated.param:10:1: 'COMPASS_OFS_Y' appears again (first on line 2)"},
  };
  for (const auto& c : cases) {
    write_text(dir / (c.name + ".param"), c.text);
    const std::string args =
        "apply --units mG " + shell_quoted(dir / (c.name + ".param")) + " " + shell_quoted(dir / "raw.csv");
    expect_refused(run_magbench(dir, args), c.message, args);
  }
}

TEST(CliReader, ByteOrderMarkDoubleSignsRepeatedColumnsAndUnderflow) {
  ScratchDir dir;
  ASSERT_EQ(
      run_magbench(dir, "simulate " + kScenarios + "hard_iron_only.json -o " + shell_quoted(dir / "raw.csv")).exit_code,
      0);
  const std::string raw = read_text(dir / "raw.csv");
  write_text(dir / "bom.csv", "\xEF\xBB\xBF" + raw);
  const RunResult with_bom = run_magbench(dir, "calibrate " + shell_quoted(dir / "bom.csv"));
  ASSERT_EQ(with_bom.exit_code, 0) << with_bom.err;
  EXPECT_EQ(with_bom.out, run_magbench(dir, "calibrate " + shell_quoted(dir / "raw.csv")).out);
  write_text(dir / "signs.csv", "x,y,z\n1,2,3\n+-1,2,3\n");
  const std::string signs = "calibrate " + shell_quoted(dir / "signs.csv");
  expect_refused(run_magbench(dir, signs), "signs.csv:3:1: expected a number in column 'x', found '+-1'", signs);
  const std::string repeated = "calibrate --columns x,x,y " + shell_quoted(dir / "raw.csv");
  expect_refused(run_magbench(dir, repeated), "--columns x,x,y: column 'x' is requested twice", repeated);
  const std::string numbered = "calibrate --columns 1,2,1 " + shell_quoted(dir / "raw.csv");
  expect_refused(run_magbench(dir, numbered), "column '1' is requested twice", numbered);
  const std::string tiny = "calibrate --scale 1e-200 " + shell_quoted(dir / "raw.csv");
  expect_refused(run_magbench(dir, tiny), "below 1e-30 the calibration's arithmetic underflows", tiny);
}

// Line numbers are 64-bit: a count past 2^31 is formatted as it is (a file of 2^31 lines is not written here).
TEST(CliReader, LineNumbersAreSixtyFourBit) {
  static_assert(std::is_same_v<decltype(SampleTable::header_line), std::int64_t>);
  static_assert(std::is_same_v<decltype(SampleTable::first_data_line), std::int64_t>);
  EXPECT_EQ(line_location("big.csv", std::int64_t{3000000005}), "big.csv:3000000005");
  EXPECT_EQ(line_location("big.csv", std::int64_t{1} << 40, 7), "big.csv:1099511627776:7");
}

TEST(CliStdin, ADashReadsTheRecordingOrTheCalibrationFromStandardInput) {
  const Recorded rec;
  const RunResult from_file = rec.run("calibrate --method ellipsoid --field 50 " + rec.raw);
  const RunResult from_stdin = rec.run("calibrate --method ellipsoid --field 50 - < " + rec.raw);
  ASSERT_EQ(from_stdin.exit_code, 0) << from_stdin.err;
  EXPECT_EQ(from_stdin.out, from_file.out);
  const RunResult applied = rec.run("apply " + rec.cal + " " + rec.raw);
  const RunResult applied_stdin = rec.run("apply " + rec.cal + " - < " + rec.raw);
  ASSERT_EQ(applied_stdin.exit_code, 0) << applied_stdin.err;
  const auto body = [](const std::string& s) {
    return s.substr(s.find("\nx,y,z"));
  };  // past the comment naming the input
  EXPECT_EQ(body(applied_stdin.out), body(applied.out));
  const RunResult cal_stdin = rec.run("apply - " + rec.raw + " < " + rec.cal);
  ASSERT_EQ(cal_stdin.exit_code, 0) << cal_stdin.err;
  EXPECT_EQ(body(cal_stdin.out), body(applied.out));
  expect_refused(rec.run("apply - - < " + rec.raw), "standard input", "apply - -");
  const RunResult inspected = rec.run("inspect --json - < " + rec.raw);
  ASSERT_EQ(inspected.exit_code, 0) << inspected.err;
  EXPECT_EQ(json::parse(inspected.out)["samples"], 1000);
  const RunResult recommended = rec.run("recommend --trials 1 --json - < " + rec.raw);
  EXPECT_EQ(recommended.exit_code, 0) << recommended.err;
  write_text(rec.dir / "bad.csv", "x,y,z\n1,2,oops\n");
  expect_refused(rec.run("calibrate - < " + shell_quoted(rec.dir / "bad.csv")), "<stdin>:2:5: expected a number",
                 "stdin error");
}

TEST(CliPlanarExports, TwoDimensionalFormsAreWrittenAndAppliedAndTheFirmwareFormatsRefusedWithTheReason) {
  ScratchDir dir;
  const std::string raw = shell_quoted(dir / "raw.csv");
  ASSERT_EQ(run_magbench(dir, "simulate " + kScenarios + "planar_bench.json -o " + raw).exit_code, 0);
  const std::string cal = shell_quoted(dir / "cal.json");
  ASSERT_EQ(run_magbench(dir, "calibrate --planar --method ellipsoid --units mG " + raw + " -o " + cal).exit_code, 0);
  const RunResult reference = run_magbench(dir, "apply " + cal + " " + raw);
  ASSERT_EQ(reference.exit_code, 0) << reference.err;
  const SampleTable expected = parse_samples(reference.out, {{"x", "y"}}, "reference");
  for (const char* format : {"c", "matlab"}) {
    const auto file = shell_quoted(dir / (std::string("planar.") + format));
    const RunResult written = run_magbench(
        dir, fmt::format("calibrate --planar --method ellipsoid --units mG --emit {} {} -o {}", format, raw, file));
    ASSERT_EQ(written.exit_code, 0) << format << written.err;
    const RunResult applied = run_magbench(dir, "apply " + file + " " + raw);
    ASSERT_EQ(applied.exit_code, 0) << format << applied.err;
    const SampleTable got = parse_samples(applied.out, {{"x", "y"}}, format);
    ASSERT_EQ(got.values.rows(), 2);
    EXPECT_LT((got.values - expected.values).cwiseAbs().maxCoeff(), 1e-9 * 300.0) << format;
  }
  for (const char* format : {"ardupilot", "px4", "motioncal", "magneto"}) {
    const std::string args = fmt::format("calibrate --planar --units mG --emit {} {}", format, raw);
    expect_refused(run_magbench(dir, args), "has no 2-D form", args);
  }
  const std::string gates = "calibrate --planar --units mG --gates " + raw;
  expect_refused(run_magbench(dir, gates), "--gates judges a 3-D calibration", gates);
}

}  // namespace
}  // namespace magbench
