#include <gtest/gtest.h>

#include "magbench/firmware/exports.hpp"
#include "magbench/firmware/gates.hpp"
#include "magbench/io/json_io.hpp"
#include "magbench/models/sphere_regions.hpp"
#include "magbench/simulate/simulator.hpp"
#include "magbench/solvers/registry.hpp"

namespace magbench {
namespace {

// A calibrated simulated recording in microtesla (a 48 uT field, moderate soft and hard iron).
struct Calibrated {
  Samples<3> raw;
  SolverSummary<3> summary;
};

Calibrated calibrated(double offset_x = 20.0) {
  nlohmann::json doc = {{"field", {{"magnitude", 48.0}, {"inclination_deg", 60.0}, {"declination_deg", 2.0}}},
                        {"sensor", {{"scale_factors", {1.1, 0.9, 1.05}}, {"hard_iron", {offset_x, -12.0, 7.0}}}},
                        {"noise", {{"sigma", 0.05}}},
                        {"sampling", {{"pattern", "uniform"}, {"samples", 2000}}},
                        {"seed", 3}};
  Calibrated c;
  c.raw = simulate(scenario_from_json(doc, "test")).raw;
  SolverOptions options;
  options.field_norm = 48.0;
  c.summary = find_solver("ellipsoid").solve(c.raw, options);
  return c;
}

// Every export read back gives the same corrected samples (to 1e-9 of the field).
TEST(Exports, EveryFormatRoundTripsToTheSameCorrectedSamples) {
  const Calibrated c = calibrated();
  ASSERT_TRUE(c.summary.converged());
  const Calibration<3>& cal = c.summary.calibration;  // symmetric, SolverOptions' default
  const Samples<3> expected = cal.apply(c.raw);
  for (const auto& name : export_format_names()) {
    const ExportFormat format = parse_export_format(name);
    const std::string text =
        format == ExportFormat::kJson
            ? summary_to_json<3>(c.summary, c.summary.calibration.residual_rms(c.raw), "ellipsoid").dump(2)
            : export_calibration(cal, format, "test", "uT");
    EXPECT_EQ(detect_export_format(text, name), format) << name;
    const ImportedCalibration imported = import_calibration(text, format, name);
    Calibration<3> back = std::get<Calibration<3>>(imported.calibration);
    if (!imported.units.empty()) back = convert_units(back, imported.units, "uT");  // firmware units back to the data's
    EXPECT_LT((back.apply(c.raw) - expected).cwiseAbs().maxCoeff(), 1e-9 * cal.field_norm) << name;
    EXPECT_LT((back.offset - cal.offset).norm(), 1e-12 * cal.offset.norm()) << name;
    if (format != ExportFormat::kArduPilot && format != ExportFormat::kPx4) {
      EXPECT_EQ(back.field_norm, cal.field_norm) << name;
    }
  }
}

TEST(Exports, ConventionsOfTheFirmware) {
  Calibration<3> cal;
  cal.compensation_matrix << 1.0, 0.1, 0.2, 0.1, 2.0, 0.3, 0.2, 0.3, 3.0;
  cal.offset = Vector3(10, 20, 30);
  cal.field_norm = 500;
  // ArduPilot adds COMPASS_OFS; PX4 subtracts CAL_MAG0_*OFF; MATLAB's A is W transposed.
  const std::string ardupilot = export_calibration(cal, ExportFormat::kArduPilot, "t", "mG");
  EXPECT_NE(ardupilot.find("COMPASS_OFS_X,-10\n"), std::string::npos) << ardupilot;
  EXPECT_NE(ardupilot.find("COMPASS_ODI_Z,0.3\n"), std::string::npos) << ardupilot;
  const std::string px4 = export_calibration(cal, ExportFormat::kPx4, "t", "G");
  EXPECT_NE(px4.find("param set CAL_MAG0_ZOFF 30\n"), std::string::npos) << px4;
  EXPECT_NE(px4.find("param set CAL_MAG0_YODIAG 0.2\n"), std::string::npos) << px4;
  cal.compensation_matrix(0, 1) = 0.5;  // no longer symmetric
  EXPECT_THROW(export_calibration(cal, ExportFormat::kPx4, "t", "G"), InputError);
  const std::string matlab = export_calibration(cal, ExportFormat::kMatlab, "t", "");
  EXPECT_NE(matlab.find("A = [1 0.1 0.2; 0.5 2 0.3; 0.2 0.3 3];"), std::string::npos) << matlab;
}

TEST(Exports, MalformedImportsNameTheProblem) {
  try {
    import_calibration("COMPASS_OFS_X,1\nCOMPASS_OFS_Y,oops\n", ExportFormat::kArduPilot, "cal.param");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("cal.param:2:15: expected a finite number after 'COMPASS_OFS_Y,'"),
              std::string::npos)
        << e.what();
  }
  EXPECT_THROW(detect_export_format("hello", "x.txt"), InputError);
}

TEST(Gates, AGoodCalibrationPassesEveryFirmwareAndUnitsDecideTheAbsoluteLimits) {
  const Calibrated c = calibrated();
  const GateReport in_ut = evaluate_gates(c.summary.calibration, c.raw, gauss_per_unit("uT"));
  for (const char* firmware : {"ardupilot", "px4", "motioncal"}) {
    EXPECT_EQ(in_ut.verdict(firmware), GateVerdict::kPass) << firmware;
  }
  // The same numbers read as milligauss are a 48 mG field: outside both radius windows.
  const GateReport in_mg = evaluate_gates(c.summary.calibration, c.raw, gauss_per_unit("mG"));
  EXPECT_EQ(in_mg.verdict("ardupilot"), GateVerdict::kFail);
  EXPECT_EQ(in_mg.verdict("px4"), GateVerdict::kFail);
  const GateReport no_units = evaluate_gates(c.summary.calibration, c.raw, std::nullopt);
  EXPECT_EQ(no_units.verdict("ardupilot"), GateVerdict::kUnknown);
  EXPECT_EQ(no_units.verdict("motioncal"), GateVerdict::kPass);  // relative figures need no units
}

TEST(Gates, FailuresAreTheOnesTheFirmwareWouldReport) {
  const Calibrated c = calibrated(1500.0);  // 15 G of hard iron in uT units: ArduPilot's offset limit
  const GateReport report = evaluate_gates(c.summary.calibration, c.raw, gauss_per_unit("uT"));
  int offset_checks = 0;
  for (const auto& check : report.checks) {
    const bool should_fail = check.firmware == "ardupilot" && check.check == "offset";
    if (check.check == "offset" && (check.firmware == "ardupilot" || check.firmware == "px4")) ++offset_checks;
    EXPECT_EQ(check.verdict == GateVerdict::kFail, should_fail)
        << check.firmware << " " << check.check << " " << check.value;
    if (check.firmware == "px4" && check.check == "offset") {
      EXPECT_EQ(check.verdict, GateVerdict::kWarning);
    }
  }
  EXPECT_EQ(offset_checks, 2) << "ArduPilot's and PX4's offset checks were not among the checks";
  // Only the hard-iron part of the calibration (the sphere): MotionCal's variance and fit error fail.
  Calibration<3> sphere = c.summary.calibration;
  sphere.compensation_matrix = Matrix3::Identity();
  sphere.compensation_matrix(0, 0) = 1.3;
  const GateReport bad = evaluate_gates(sphere, c.raw, gauss_per_unit("uT"));
  EXPECT_EQ(bad.verdict("motioncal"), GateVerdict::kFail);
  EXPECT_EQ(bad.verdict("ardupilot"), GateVerdict::kFail);  // fitness far above 16 mG
}

TEST(Gates, TheHundredRegionsHaveEqualAreaAndTheirCentresLieInThem) {
  // Uniform directions fill the 100 regions equally: each holds 1 % of them.
  std::vector<int> count(100, 0);
  const int n = 200000;
  for (int i = 0; i < n; ++i) {  // a Fibonacci lattice: equal-area points
    const double z = 1.0 - (2.0 * i + 1.0) / n;
    const double phi = i * kPi * (3.0 - std::sqrt(5.0));
    const double r = std::sqrt(1.0 - z * z);
    ++count[static_cast<std::size_t>(sphere_region(Vector3(r * std::cos(phi), r * std::sin(phi), z)))];
  }
  for (int r = 0; r < 100; ++r) {
    EXPECT_NEAR(count[static_cast<std::size_t>(r)], n / 100, n / 100 * 0.02) << r;
    EXPECT_EQ(sphere_region(sphere_region_centre(r)), r);
  }
}

}  // namespace
}  // namespace magbench
