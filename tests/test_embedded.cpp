// The embedded constraints every solver accepts (solvers/buffer.hpp, docs/embedded.md): precision=float,
// buffer=K with buffer_policy=first|reservoir, the RAM each solver reports, and the CLI's --mcu.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <set>
#include <tuple>

#include <fmt/format.h>

#include "solver_support.hpp"
#include "magbench/solvers/ardupilot.hpp"
#include "magbench/solvers/buffer.hpp"
#include "magbench/solvers/motioncal.hpp"
#include "magbench/solvers/registry.hpp"
#include "test_support.hpp"

namespace magbench {
namespace {

using namespace magbench::testing;

constexpr int kSamples = 2000;
constexpr double kFloatEpsilon = std::numeric_limits<float>::epsilon();

Recording noisy_recording() {
  json doc = scenario_doc(FitKind::kFull, kField, {{"samples", kSamples}});
  doc["noise"] = {{"sigma", 0.05}};
  return record(doc);
}

SolverOptions field_options(std::vector<std::string> opts = {}) {
  SolverOptions o;
  o.field_norm = kField;
  o.method_options = std::move(opts);
  return o;
}

bool same_calibration(const Calibration<3>& a, const Calibration<3>& b) {
  return a.offset == b.offset && a.compensation_matrix == b.compensation_matrix && a.field_norm == b.field_norm;
}

// The solvers the registry-wide tests cover (firmware emulations have tests of their own).
std::vector<const Solver*> portable_solvers() {
  std::vector<const Solver*> out;
  for (const auto& s : registered_solvers()) {
    if (s->working_units() == nullptr && s->supports_spatial()) out.push_back(s.get());
  }
  return out;
}

// The error bound of a float moment sum: each normalised term x^a y^b z^c carries a relative error of a few
// float roundings (the sample, the subtraction, the scale, the products: at most 8 eps), a naive float sum of
// N terms adds at most N eps of the sum of |terms|, and the recentring about the mean multiplies that by at
// most (1 + |beta|)^4, beta the first sample's distance from the mean in units of the scale.
double float_moment_bound(const Samples<3>& y, const Moments<3>& m) {
  const double beta = ((y.col(0) - m.centre) / m.scale).cwiseAbs().maxCoeff();
  return (static_cast<double>(y.cols()) + 8.0) * kFloatEpsilon * std::pow(1.0 + beta, 4);
}

TEST(EmbeddedPrecision, FloatMomentsDifferFromDoubleWithinTheFloatBound) {
  const Samples<3> y = noisy_recording().raw.cast<float>().cast<double>();
  Moments<3> in_double, in_float;
  ASSERT_TRUE(normalised_moments<3>(y, in_double, Precision::kDouble));
  ASSERT_TRUE(normalised_moments<3>(y, in_float, Precision::kFloat));
  const double bound = float_moment_bound(y, in_double);
  int differing = 0;
  // The even moments (every exponent even) are sums of non-negative terms: the bound applies to the sum itself.
  for (int a = 0; a <= 4; a += 2) {
    for (int b = 0; a + b <= 4; b += 2) {
      for (int c = 0; a + b + c <= 4; c += 2) {
        const double d = in_double(a, b, c), f = in_float(a, b, c);
        if (d != f) ++differing;
        EXPECT_LE(std::abs(f - d), bound * d) << a << b << c;
      }
    }
  }
  EXPECT_GT(differing, 3) << "the float pass should round differently from the double one";
  EXPECT_NE(in_float.centre, in_double.centre);
  // Each float sum is a float: widening kept it exactly.
  for (const double s : in_float.sums) EXPECT_EQ(static_cast<double>(static_cast<float>(s)), s);
}

TEST(EmbeddedPrecision, DefaultDoubleIsBitIdenticalToNotGivingIt) {
  const Samples<3> y = noisy_recording().raw;
  Moments<3> plain, explicit_double;
  ASSERT_TRUE(normalised_moments<3>(y, plain));
  ASSERT_TRUE(normalised_moments<3>(y, explicit_double, Precision::kDouble));
  EXPECT_EQ(plain.sums, explicit_double.sums);
  for (const Solver* solver : portable_solvers()) {
    const SolverSummary<3> without = solver->solve(y, field_options());
    const SolverSummary<3> with = solver->solve(y, field_options({"precision=double"}));
    ASSERT_EQ(without.status, with.status) << solver->name();
    EXPECT_TRUE(same_calibration(without.calibration, with.calibration)) << solver->name();
    EXPECT_EQ(without.diagnostics.size(), with.diagnostics.size()) << solver->name();
  }
}

// The float solve perturbs the quadric scatter S by at most delta |S|_F (delta the moment bound above, for
// every entry), which turns the fit's null vector by at most delta |S|_F / (lambda_2 - lambda_1) (Davis-Kahan);
// the offset and W^T W follow the coefficient vector through the extraction, whose gain is bounded here by
// |A^-1| (1 + |b|) in normalised units. The float fit is then as accurate as the double one to that bound.
TEST(EmbeddedPrecision, FloatSolveMovesTheFitByLessThanTheFloatBound) {
  const Recording rec = noisy_recording();
  const Samples<3> rounded = rec.raw.cast<float>().cast<double>();
  Moments<3> m;
  ASSERT_TRUE(normalised_moments<3>(rounded, m));
  const QuadricMatrix<3> scatter = quadric_scatter<3>(m);
  const Eigen::SelfAdjointEigenSolver<QuadricMatrix<3>> eig(scatter);
  const double gap = eig.eigenvalues()(1) - eig.eigenvalues()(0);
  Matrix3 a;
  Vector3 p;
  double d = 0.0;
  split_quadric<3>(eig.eigenvectors().col(0), a, p, d);
  const Vector3 centre = -0.5 * a.inverse() * p;
  const double extraction_gain = a.inverse().norm() * (1.0 + centre.norm());
  const double bound = float_moment_bound(rounded, m) * scatter.norm() / gap * extraction_gain;
  // A worst-case bound (N eps for N-term sums; measured changes are 1e-5 of it): it must still say something.
  ASSERT_LT(bound, 0.5) << "the recording is too ill-conditioned for the argument";
  for (const char* name : {"ellipsoid", "als", "merayo", "twostep", "ceres"}) {
    const Solver& solver = find_solver(name);
    const SolverSummary<3> dbl = solver.solve(rec.raw, field_options());
    const SolverSummary<3> flt = solver.solve(rec.raw, field_options({"precision=float"}));
    ASSERT_TRUE(dbl.converged()) << name;
    ASSERT_TRUE(flt.converged()) << name << ": " << flt.BriefReport();
    EXPECT_FALSE(same_calibration(dbl.calibration, flt.calibration)) << name << ": float changed nothing";
    const double offset_change = (flt.calibration.offset - dbl.calibration.offset).norm() / m.scale;
    const double metric_change = relative_metric_error(flt.calibration.metric(), dbl.calibration.metric());
    EXPECT_LE(offset_change, bound) << name;
    EXPECT_LE(metric_change, bound) << name;
    // Against the truth: no worse than the double fit by more than the bound.
    EXPECT_LE(relative_offset_error(flt.calibration, rec.truth),
              relative_offset_error(dbl.calibration, rec.truth) + bound)
        << name;
    if (std::string(name) == "ceres") {
      // Ceres runs in double on the rounded samples (each moved by at most eps/2 of its magnitude) and converges
      // to the same optimum from the float start: the fit moves by the samples' rounding, in units of the scale.
      const double rounding = 0.5 * kFloatEpsilon * rec.raw.cwiseAbs().maxCoeff() / m.scale;
      EXPECT_LE(offset_change, extraction_gain * rounding) << name;
      EXPECT_LE(metric_change, extraction_gain * rounding) << name;
    }
  }
}

TEST(EmbeddedBuffer, FirstFitsExactlyTheFirstKSamples) {
  const Samples<3> y = noisy_recording().raw;
  constexpr int k = 650;
  const Samples<3> head = y.leftCols(k);
  for (const Solver* solver : portable_solvers()) {
    const SolverSummary<3> buffered = solver->solve(y, field_options({"buffer=650", "buffer_policy=first"}));
    const SolverSummary<3> direct = solver->solve(head, field_options());
    ASSERT_EQ(buffered.status, direct.status) << solver->name();
    EXPECT_TRUE(same_calibration(buffered.calibration, direct.calibration)) << solver->name();
    EXPECT_EQ(buffered.samples, kSamples) << solver->name() << ": samples is the input's count";
    const auto fitted = std::find_if(buffered.diagnostics.begin(), buffered.diagnostics.end(),
                                     [](const auto& d) { return d.first == "buffer_samples_fitted"; });
    ASSERT_NE(fitted, buffered.diagnostics.end()) << solver->name();
    EXPECT_EQ(fitted->second, k);
  }
  // first is the default policy.
  EXPECT_TRUE(same_calibration(find_solver("als").solve(y, field_options({"buffer=650"})).calibration,
                               find_solver("als").solve(head, field_options()).calibration));
}

TEST(EmbeddedBuffer, ReservoirIsDeterministicUniformAndOfSizeK) {
  const std::vector<Eigen::Index> a = reservoir_buffer(10000, 650), b = reservoir_buffer(10000, 650);
  EXPECT_EQ(a, b);
  ASSERT_EQ(a.size(), 650u);
  EXPECT_TRUE(std::is_sorted(a.begin(), a.end()));
  EXPECT_EQ(std::set<Eigen::Index>(a.begin(), a.end()).size(), 650u) << "a sample kept twice";
  EXPECT_GE(a.front(), 0);
  EXPECT_LT(a.back(), 10000);
  // Not the first samples: with probability 650/10000 per sample, the mean index is near 5000 (its standard
  // error is 10000 / sqrt(12 * 650) = 113; 6 of them allowed).
  double mean = 0.0;
  for (const Eigen::Index i : a) mean += static_cast<double>(i) / 650.0;
  EXPECT_NEAR(mean, 4999.5, 6 * 113.0);
  EXPECT_NE(reservoir_buffer(10000, 650, kReservoirSeed + 1), a) << "the seed decides the selection";

  const Samples<3> y = noisy_recording().raw;
  const Solver& als = find_solver("als");
  const SolverSummary<3> first = als.solve(y, field_options({"buffer=650", "buffer_policy=reservoir"}));
  const SolverSummary<3> again = als.solve(y, field_options({"buffer=650", "buffer_policy=reservoir"}));
  ASSERT_TRUE(first.converged());
  EXPECT_TRUE(same_calibration(first.calibration, again.calibration));
  const std::vector<Eigen::Index> kept = reservoir_buffer(y.cols(), 650);
  Samples<3> chosen(3, 650);
  for (int i = 0; i < 650; ++i) chosen.col(i) = y.col(kept[static_cast<std::size_t>(i)]);
  EXPECT_TRUE(same_calibration(first.calibration, als.solve(chosen, field_options()).calibration));
}

TEST(EmbeddedBuffer, BufferHoldingEverySampleFitsThemAll) {
  const Samples<3> y = noisy_recording().raw;
  const Solver& ellipsoid = find_solver("ellipsoid");
  const Calibration<3> all = ellipsoid.solve(y, field_options()).calibration;
  for (const char* policy : {"buffer_policy=first", "buffer_policy=reservoir"}) {
    EXPECT_TRUE(same_calibration(ellipsoid.solve(y, field_options({"buffer=2000", policy})).calibration, all))
        << policy;
    EXPECT_TRUE(same_calibration(ellipsoid.solve(y, field_options({"buffer=99999", policy})).calibration, all))
        << policy;
  }
}

TEST(EmbeddedBuffer, InvalidBuffersAndPoliciesAreRefusedWithAMessage) {
  const Samples<3> y = noisy_recording().raw;
  const Solver& als = find_solver("als");
  const auto refused = [&](std::vector<std::string> opts, const std::string& part) {
    const SolverSummary<3> s = als.solve(y, field_options(std::move(opts)));
    EXPECT_EQ(s.status, SolverStatus::kInvalidInput);
    EXPECT_TRUE(contains(s.message, part)) << s.message;
  };
  refused({"buffer=0"}, "buffer");
  refused({"buffer=-5"}, "buffer");
  refused({"buffer=6.5"}, "whole number");
  refused({"buffer=5"}, "the buffer keeps 5 of the 2000 samples");
  refused({"buffer_policy=reservoir"}, "give --opt buffer=K too");
  refused({"precision=half"}, "one of double, float");
  // The firmware selections run in the firmware's units, and ArduPilot's buffer has one size.
  refused({"buffer=650", "buffer_policy=motioncal"}, "give the data's units");
  refused({"buffer=650", "buffer_policy=ardupilot"}, "holds 300 samples");
}

// A firmware policy fits exactly the samples that firmware's buffer holds at the end of the stream.
TEST(EmbeddedBuffer, FirmwarePoliciesFitWhatTheFirmwaresBufferHolds) {
  const Recording rec = simulate(scenario_from_json({{"field", {{"magnitude", 50.0}}},
                                                     {"sensor", {{"hard_iron", {12.0, -8.0, 20.0}}}},
                                                     {"noise", {{"sigma", 0.05}}},
                                                     {"sampling", {{"samples", 2000}}}},
                                                    "firmware buffers"));
  const auto fitted_alone = [&](std::vector<Eigen::Index> kept) {
    std::sort(kept.begin(), kept.end());
    Samples<3> subset(3, static_cast<Eigen::Index>(kept.size()));
    for (std::size_t k = 0; k < kept.size(); ++k) subset.col(static_cast<Eigen::Index>(k)) = rec.raw.col(kept[k]);
    return find_solver("als").solve(subset, SolverOptions{});
  };
  for (const auto& [policy, kept, capacity] :
       {std::tuple{"motioncal", motioncal_buffer(rec.raw, 650), 650},
        std::tuple{"ardupilot", ardupilot_buffer(Samples<3>(rec.raw * 10.0)), 300}}) {  // uT -> mG
    ASSERT_FALSE(kept.empty()) << policy;
    ASSERT_LE(kept.size(), static_cast<std::size_t>(capacity)) << policy;
    SolverOptions options;
    options.data_units = "uT";
    options.method_options = {fmt::format("buffer={}", capacity), fmt::format("buffer_policy={}", policy)};
    const SolverSummary<3> buffered = find_solver("als").solve(rec.raw, options);
    const SolverSummary<3> alone = fitted_alone(kept);
    ASSERT_TRUE(buffered.converged() && alone.converged()) << policy << ": " << buffered.BriefReport();
    EXPECT_EQ(buffered.calibration.offset, alone.calibration.offset) << policy;
    EXPECT_EQ(buffered.calibration.compensation_matrix, alone.calibration.compensation_matrix) << policy;
  }
}

TEST(EmbeddedMemory, EveryPortableSolverReportsItsRam) {
  for (const Solver* solver : portable_solvers()) {
    const auto in_float = solver->working_memory(650, Precision::kFloat);
    const auto in_double = solver->working_memory(650, Precision::kDouble);
    ASSERT_TRUE(in_float && in_double) << solver->name();
    EXPECT_GT(in_float->total(), 0u);
    EXPECT_LT(in_float->total(), in_double->total()) << solver->name() << ": float stores less";
    if (solver->reads_samples_once()) {
      // A streaming solver keeps no buffer: its RAM does not depend on it.
      EXPECT_EQ(in_float->sample_bytes, 0u) << solver->name();
      EXPECT_EQ(solver->working_memory_bytes(100000, Precision::kFloat), in_float->total()) << solver->name();
    } else {
      EXPECT_EQ(in_float->sample_bytes, 650u * 3 * sizeof(float)) << solver->name();
      const std::size_t growth = solver->working_memory_bytes(1300, Precision::kFloat) - in_float->total();
      if (contains(in_float->basis, "bytes per sample")) {
        // State kept per buffered sample besides it (robust's residuals and kept copy): linear in the buffer.
        EXPECT_GT(growth, 650u * 3 * sizeof(float)) << solver->name();
        EXPECT_EQ(solver->working_memory_bytes(1950, Precision::kFloat) -
                      solver->working_memory_bytes(1300, Precision::kFloat),
                  growth)
            << solver->name();
      } else {
        EXPECT_EQ(growth, 650u * 3 * sizeof(float)) << solver->name();
      }
    }
  }
}

// The firmware emulations count what the firmware declares: MotionCal an int16 triple and a valid flag per
// slot of its buffer, ArduPilot its fixed 300 int16 triples whatever the buffer, PX4 three float arrays.
TEST(EmbeddedMemory, FirmwareEmulationsCountTheirFirmwaresBuffers) {
  const auto bytes = [](const char* name, int buffer) {
    const auto memory = find_solver(name).working_memory(buffer, Precision::kFloat);
    EXPECT_TRUE(memory.has_value()) << name;
    return memory ? memory->sample_bytes : 0u;
  };
  EXPECT_EQ(bytes("motioncal", 650), 650u * (3 * sizeof(std::int16_t) + sizeof(std::int8_t)));
  EXPECT_EQ(bytes("ardupilot", 650), bytes("ardupilot", 100));
  EXPECT_EQ(bytes("ardupilot", 650), 300u * 3 * sizeof(std::int16_t));
  EXPECT_EQ(bytes("px4", 240), 240u * 3 * sizeof(float));
}

// The CLI: calibrate with a buffer, methods --verbose, recommend --mcu and inspect --mcu.
class EmbeddedCli : public ::testing::Test {
 protected:
  void SetUp() override {
    const std::string scenario = testing::kScenarios + "default.json";
    ASSERT_EQ(run_magbench(dir_, "simulate " + shell_quoted(scenario) + " --set sampling.samples=1500 -o " +
                                     shell_quoted(dir_ / "raw.csv"))
                  .exit_code,
              0);
  }
  ScratchDir dir_;
  std::string raw() const { return shell_quoted(dir_ / "raw.csv"); }
};

TEST_F(EmbeddedCli, CalibrateFitsTheBufferAndSaysHowManySamples) {
  const RunResult r =
      run_magbench(dir_, "calibrate " + raw() + " --method als --opt buffer=650 --opt buffer_policy=first");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json out = json::parse(r.out);
  EXPECT_EQ(out.dump().find("buffer_samples_fitted") != std::string::npos, true) << r.out;
  const RunResult no_units =
      run_magbench(dir_, "calibrate " + raw() + " --method als --opt buffer=650 --opt buffer_policy=motioncal");
  EXPECT_EQ(no_units.exit_code, 2);
  EXPECT_TRUE(no_units.out.empty());
  EXPECT_TRUE(contains(no_units.err, "give the data's units")) << no_units.err;
  const RunResult motioncal = run_magbench(
      dir_, "calibrate " + raw() + " --units uT --method als --opt buffer=650 --opt buffer_policy=motioncal");
  ASSERT_EQ(motioncal.exit_code, 0) << motioncal.err;
  EXPECT_LE(json::parse(motioncal.out)["diagnostics"]["buffer_samples_fitted"].get<double>(), 650.0) << motioncal.out;
  const RunResult zero = run_magbench(dir_, "calibrate " + raw() + " --method als --opt buffer=0");
  EXPECT_EQ(zero.exit_code, 2);
  EXPECT_TRUE(zero.out.empty());
}

TEST_F(EmbeddedCli, MethodsVerbosePrintsRamAndWhatStaysDouble) {
  const RunResult r = run_magbench(dir_, "methods --verbose");
  ASSERT_EQ(r.exit_code, 0);
  for (const Solver* solver : portable_solvers()) {
    const std::string expected =
        fmt::format("RAM at buffer 650: {} bytes (float)", solver->working_memory_bytes(650, Precision::kFloat));
    EXPECT_TRUE(contains(r.out, expected)) << solver->name() << ": " << expected;
  }
  EXPECT_TRUE(contains(r.out, "Ceres' iterations (residuals, Jacobians, the Levenberg-Marquardt steps) run in double"));
  EXPECT_TRUE(contains(r.out, "--opt buffer_policy=first"));
}

TEST_F(EmbeddedCli, RecommendMcuRanksUnderTheNamedConstraints) {
  const RunResult r = run_magbench(dir_, "recommend " + raw() + " --mcu --trials 2 --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json out = json::parse(r.out);
  EXPECT_EQ(out["mcu"]["precision"], "float");
  EXPECT_EQ(out["mcu"]["buffer"], kMcuBufferSamples);
  EXPECT_EQ(out["mcu"]["buffer_policy"], kMcuBufferPolicy);
  EXPECT_TRUE(contains(out["command"].get<std::string>(), "--opt precision=float --opt buffer=650"));
  EXPECT_TRUE(contains(out["command"].get<std::string>(), std::string("--opt buffer_policy=") + kMcuBufferPolicy));
  for (const auto& row : out["ranked"]) EXPECT_TRUE(row.contains("ram_bytes")) << row.dump();
  const RunResult text = run_magbench(dir_, "recommend " + raw() + " --mcu --trials 2");
  ASSERT_EQ(text.exit_code, 0) << text.err;
  EXPECT_TRUE(contains(text.out, std::string("constraints (--mcu): every solver, fold and simulated recording under "
                                             "precision=float, buffer=650 samples, buffer_policy=") +
                                     kMcuBufferPolicy));
}

TEST_F(EmbeddedCli, InspectMcuReportsTheBuffer) {
  const RunResult r = run_magbench(dir_, "inspect " + raw() + " --mcu --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json out = json::parse(r.out);
  EXPECT_EQ(out["mcu"]["samples_kept"], kMcuBufferSamples);
  EXPECT_EQ(out["mcu"]["samples"], out["samples"]);
  EXPECT_TRUE(out["mcu"].contains("coverage"));
  const RunResult plain = run_magbench(dir_, "inspect " + raw() + " --json");
  EXPECT_FALSE(json::parse(plain.out).contains("mcu"));
}

}  // namespace
}  // namespace magbench
