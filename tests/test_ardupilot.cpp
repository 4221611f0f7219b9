// The `ardupilot` solver: ArduPilot's CompassCalibrator (@32c5e6b) fed one sample at a time. These tests pin
// what can be checked without the firmware itself: its generator against the algorithm's definition, its
// fixed-point storage, its acceptance distance, its buffer and thinning rules, its float inverses, and the
// whole calibrator on clean simulated streams and through the command line.
#include <gtest/gtest.h>

#include <Eigen/LU>
#include <cmath>
#include <cstdint>
#include <set>

#include "magbench/models/metrics.hpp"
#include "magbench/simulate/simulator.hpp"
#include "magbench/solvers/ardupilot.hpp"
#include "magbench/solvers/registry.hpp"
#include "test_support.hpp"

namespace magbench {
namespace {

using namespace ardupilot;
using testing::contains;
using testing::read_text;
using testing::run_magbench;
using testing::ScratchDir;
using testing::shell_quoted;

// A clean full-sphere stream in milligauss: field 500 mG, offset (120, -80, 60) mG, scale and axis errors.
nlohmann::json stream_scenario(int samples, double noise_mG = 1.0, std::uint64_t seed = 5) {
  return {{"units", "mG"},
          {"seed", seed},
          {"field", {{"magnitude", 500.0}, {"inclination_deg", 60.0}}},
          {"sensor",
           {{"scale_factors", {1.08, 0.95, 1.03}},
            {"nonorthogonality_deg", {1.5, -1.0, 2.0}},
            {"hard_iron", {120.0, -80.0, 60.0}}}},
          {"noise", {{"sigma", noise_mG}}},
          {"sampling", {{"pattern", "uniform"}, {"samples", samples}}}};
}

Recording stream(int samples, double noise_mG = 1.0) {
  return simulate(scenario_from_json(stream_scenario(samples, noise_mG), "test"));
}

TEST(ArduPilotRandom, FirstValuesAreTheMultiplyWithCarryDefinition) {
  // get_random16: z = 36969 (z mod 2^16) + floor(z / 2^16), w = 18000 (w mod 2^16) + floor(w / 2^16) from
  // z = 1234, w = 76542, output (z 2^16 + w) mod 2^16, which is w mod 2^16. Worked by hand for the first:
  // w = 18000 * 11006 + 1 = 198108001 = 3022 * 65536 + 58209.
  Random16 random;
  EXPECT_EQ(random.next(), 58209);
  std::uint64_t w = 18000ull * 11006ull + 1ull;  // the state after the first draw, in 64 bits
  for (int i = 1; i < 2000; ++i) {
    w = 18000ull * (w % 65536ull) + w / 65536ull;
    ASSERT_EQ(random.next(), static_cast<std::uint16_t>(w % 65536ull)) << "draw " << i + 1;
  }
}

TEST(ArduPilotSample, StoresEighthsOfAMilligaussRoundedAndClamped) {
  CompassSample s;
  s.set({1.0625f, -0.06f, 0.0625f});  // 8.5 -> 9 (half away from zero), -0.48 -> 0, 0.5 -> 1
  EXPECT_EQ(s.x, 9);
  EXPECT_EQ(s.y, 0);
  EXPECT_EQ(s.z, 1);
  EXPECT_FLOAT_EQ(s.get().x, 1.125f);
  s.set({5000.0f, -5000.0f, std::nanf("")});  // beyond +-4096 mG the int16 range clamps; NaN stores 0
  EXPECT_EQ(s.x, INT16_MAX);
  EXPECT_EQ(s.y, INT16_MIN);
  EXPECT_EQ(s.z, 0);
  EXPECT_EQ(s.get().x, 32767.0f / 8.0f);
  EXPECT_EQ(s.get().y, -4096.0f);
  for (int k = -32768; k <= 32767; k += 37) {  // every multiple of 1/8 in range round-trips exactly
    const float v = static_cast<float>(k) / 8.0f;
    s.set({v, -v, 0.0f});
    EXPECT_EQ(s.get().x, v);
  }
}

TEST(ArduPilotAcceptance, DistanceIsHalfTheIcosahedralSpacingOfThreeHundredPoints) {
  // theta = 1/2 acos(cos a / (1 - cos a)), a = 4 pi / (3 (2 N - 4)) + pi / 3, chord 2 r sin(theta / 2).
  const double a = 4.0 * M_PI / (3.0 * (2 * kNumSamples - 4)) + M_PI / 3.0;
  const double theta = 0.5 * std::acos(std::cos(a) / (1.0 - std::cos(a)));
  // The firmware evaluates it in float (M_PI a float constant): acos near its argument 0.976 and the
  // rounding of a (slope 3.4 in cos a / (1 - cos a)) leave about 1e-5 of relative error against double.
  EXPECT_NEAR(min_sample_distance(200.0f), 200.0 * 2.0 * std::sin(theta / 2.0), 2e-5 * 22.0);
  const float af = (4.0f * 3.141592653589793f / (3.0f * 596.0f)) + 3.141592653589793f / 3.0f;
  const float thetaf = 0.5f * std::acos(std::cos(af) / (1.0f - std::cos(af)));
  EXPECT_EQ(min_sample_distance(200.0f), 200.0f * 2.0f * std::sin(thetaf / 2.0f));  // float, as on the vehicle
}

TEST(ArduPilotAcceptance, RejectsASampleCloserThanTheDistanceToAStoredOne) {
  Calibrator cal(Settings{});
  const float d = min_sample_distance(kInitialRadius_mG);  // radius 200 mG until step one's fit
  cal.feed({300.0f, 0.0f, 0.0f}, 0);
  ASSERT_EQ(cal.samples_collected(), 1);
  cal.feed({300.0f, 0.95f * d, 0.0f}, 1);
  EXPECT_EQ(cal.samples_collected(), 1);
  cal.feed({300.0f, 0.0f, -1.05f * d}, 2);
  EXPECT_EQ(cal.samples_collected(), 2);
  cal.feed({300.0f, 1.05f * d, 0.0f}, 3);  // far enough from both
  EXPECT_EQ(cal.samples_collected(), 3);
  EXPECT_EQ(cal.buffer_sources(), (std::vector<long>{0, 2, 3}));
  EXPECT_EQ(cal.samples_read(), 4);
}

TEST(ArduPilotBuffer, NeverExceedsItsSizeAndThinningKeepsHalf) {
  const Recording rec = stream(6000);
  Calibrator cal(Settings{});
  int full_at = -1, thinned_at = -1;
  for (int i = 0; i < rec.raw.cols() && cal.running(); ++i) {
    cal.feed({static_cast<float>(rec.raw(0, i)), static_cast<float>(rec.raw(1, i)), static_cast<float>(rec.raw(2, i))},
             i);
    ASSERT_LE(cal.samples_collected(), kNumSamples);
    if (full_at < 0 && cal.samples_collected() == kNumSamples) full_at = i;
    if (thinned_at < 0 && cal.status() == Status::kRunningStepTwo) {
      thinned_at = i;
      // Ten sphere steps, one per sample, then the thinning. Each sample is tested against the buffer,
      // itself included, so every visited slot goes: exactly half stays (CompassCalibrator.cpp thin_samples).
      EXPECT_EQ(i - full_at, kStepOneFitSteps);
      EXPECT_EQ(cal.samples_collected(), kNumSamples / 2);
      EXPECT_EQ(cal.samples_thinned(), kNumSamples / 2);
      EXPECT_NEAR(cal.params().radius(), 500.0, 25.0);  // step one fitted the sphere
    }
  }
  ASSERT_GT(thinned_at, 0);
  EXPECT_EQ(cal.status(), Status::kSuccess);
  const std::vector<long> sources = cal.buffer_sources();
  EXPECT_EQ(sources.size(), static_cast<std::size_t>(kNumSamples));
  EXPECT_EQ(std::set<long>(sources.begin(), sources.end()).size(), sources.size());
  // ardupilot_buffer is the same set of samples, for other solvers to fit.
  const std::vector<Eigen::Index> buffer = ardupilot_buffer(rec.raw);
  ASSERT_EQ(buffer.size(), sources.size());
  for (std::size_t k = 0; k < buffer.size(); ++k) EXPECT_EQ(buffer[k], sources[k]);
}

TEST(ArduPilotBuffer, ThinningKeepsTheShuffledLastHalfInReverse) {
  // 300 points spread evenly (all accepted), then ten more that arrive during the ten sphere steps and are
  // dropped; then the thinning: a Fisher-Yates shuffle with j = get_random16() % (i + 1), i = 299 .. 1, the
  // generator worked out here from its definition, after which slot k holds shuffled slot 299 - k.
  const Samples<3> unit = fibonacci_sphere(kNumSamples + kStepOneFitSteps);
  Calibrator cal(Settings{});
  for (int i = 0; i < unit.cols(); ++i) {
    const Vector3 v = 500.0 * unit.col(i) + Vector3(50.0, -30.0, 20.0);
    cal.feed({static_cast<float>(v(0)), static_cast<float>(v(1)), static_cast<float>(v(2))}, i);
    if (i == kNumSamples - 1) {
      ASSERT_EQ(cal.samples_collected(), kNumSamples);  // all far apart: every one accepted
    }
  }
  ASSERT_EQ(cal.status(), Status::kRunningStepTwo);
  std::vector<long> slots(kNumSamples);
  for (int i = 0; i < kNumSamples; ++i) slots[i] = i;
  std::uint64_t z = 1234, w = 76542;
  for (int i = kNumSamples - 1; i >= 1; --i) {
    z = (36969 * (z % 65536) + z / 65536) % 4294967296ull;
    w = (18000 * (w % 65536) + w / 65536) % 4294967296ull;
    const std::uint64_t draw = (z * 65536 + w) % 65536;
    std::swap(slots[i], slots[draw % static_cast<std::uint64_t>(i + 1)]);
  }
  std::vector<long> kept;
  for (int k = 0; k < kNumSamples / 2; ++k) kept.push_back(slots[kNumSamples - 1 - k]);
  EXPECT_EQ(cal.buffer_sources(), kept);
}

TEST(ArduPilotInverse, FourAndNineDimensionalInversesMatchDoublePrecision) {
  for (const int n : {4, 9}) {
    Eigen::MatrixXd a = Eigen::MatrixXd::Random(n, n);
    a = a * a.transpose() + n * Eigen::MatrixXd::Identity(n, n);
    a(0, 0) *= 300.0;  // as JTJ: the radius row sums ones over the buffer
    std::vector<float> m(n * n), inv(n * n);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) m[i * n + j] = static_cast<float>(a(i, j));
    ASSERT_TRUE(n == 4 ? inverse4x4(m.data(), inv.data()) : inverse_lu(m.data(), inv.data(), n));
    const Eigen::MatrixXd exact = a.inverse();
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) EXPECT_NEAR(inv[i * n + j], exact(i, j), 1e-5 * exact.cwiseAbs().maxCoeff()) << n;
    std::vector<float> singular(n * n, 1.0f);
    EXPECT_FALSE(n == 4 ? inverse4x4(singular.data(), inv.data()) : inverse_lu(singular.data(), inv.data(), n));
  }
}

SolverOptions mg_options(std::vector<std::string> opts = {}) {
  SolverOptions o;
  o.data_units = "mG";
  o.method_options = std::move(opts);
  return o;
}

TEST(ArduPilotSolver, CleanFullSphereStreamGivesTheTruthAndTheFirmwareParameters) {
  const Recording rec = stream(4000);
  const Solver& solver = find_solver("ardupilot");
  EXPECT_STREQ(solver.working_units(), "mG");
  EXPECT_FALSE(solver.supports_planar());
  const SolverSummary<3> s = solver.solve(rec.raw, mg_options());
  ASSERT_TRUE(s.converged()) << s.message;
  const Calibration<3> truth = rec.truth.calibration();
  EXPECT_LT((s.calibration.offset - truth.offset).norm(), 0.01 * 500.0);
  const Matrix3 m = s.calibration.metric(), mt = truth.metric();
  EXPECT_LT((m / m.trace() - mt / mt.trace()).norm(), 0.01);
  ASSERT_TRUE(s.firmware.has_value());
  const FirmwareReport& f = *s.firmware;
  EXPECT_EQ(f.firmware, "ardupilot");
  EXPECT_EQ(f.units, "mG");
  const auto value = [&](const std::string& key) -> Eigen::MatrixXd {
    for (const auto& [k, v] : f.values)
      if (k == key) return v;
    ADD_FAILURE() << "no " << key;
    return Eigen::MatrixXd::Zero(1, 1);
  };
  // o = -ofs; corrected = S (raw + ofs) has the fitted radius as magnitude on average.
  for (int j = 0; j < 3; ++j) EXPECT_NEAR(value("ofs")(j, 0), -s.calibration.offset(j), 1e-3);
  const double radius = value("radius")(0, 0);
  EXPECT_NEAR(radius, 500.0, 30.0);
  Matrix3 soft;
  const Eigen::MatrixXd d = value("diag"), od = value("offdiag");
  soft << d(0), od(0), od(1), od(0), d(1), od(2), od(1), od(2), d(2);
  const Eigen::VectorXd corrected = (soft * (rec.raw.colwise() + value("ofs").col(0))).colwise().norm();
  EXPECT_NEAR(corrected.mean(), radius, 0.005 * radius);
  EXPECT_LT(value("fitness")(0, 0), 16.0);
  const auto count = [&](const std::string& key) -> long long {
    for (const auto& [k, c] : f.counts)
      if (k == key) return c;
    ADD_FAILURE() << "no " << key;
    return -1;
  };
  EXPECT_EQ(count("accepted_samples"), kNumSamples);
  EXPECT_LE(count("samples_read"), 4000);
  EXPECT_EQ(s.iterations, kStepOneFitSteps + kStepTwoFitSteps);
  // Same input, same result to the bit.
  const SolverSummary<3> again = solver.solve(rec.raw, mg_options());
  EXPECT_EQ(again.calibration.offset, s.calibration.offset);
  EXPECT_EQ(again.calibration.compensation_matrix, s.calibration.compensation_matrix);
}

TEST(ArduPilotSolver, RejectedFitFailsAtOnceWithoutRetryAndRestartsWithIt) {
  const Recording rec = stream(6000);
  const Solver& solver = find_solver("ardupilot");
  const SolverSummary<3> once = solver.solve(rec.raw, mg_options({"offset_max_mG=100", "retry=off"}));
  EXPECT_EQ(once.status, SolverStatus::kNumericalFailure);
  EXPECT_TRUE(contains(once.message, "COMPASS_OFFS_MAX")) << once.message;
  EXPECT_TRUE(contains(once.message, "offset x")) << once.message;  // |120| mG >= 100 mG
  const SolverSummary<3> retried = solver.solve(rec.raw, mg_options({"offset_max_mG=100"}));
  EXPECT_EQ(retried.status, SolverStatus::kNumericalFailure);
  EXPECT_TRUE(contains(retried.message, "the stream ended")) << retried.message;
  EXPECT_TRUE(contains(retried.message, "attempt 2: fit not acceptable")) << retried.message;
}

TEST(ArduPilotSolver, RadiusFixNeedsTheFieldAndRefusesAFarOne) {
  const Recording rec = stream(4000);
  const Solver& solver = find_solver("ardupilot");
  EXPECT_EQ(solver.solve(rec.raw, mg_options({"fix_radius=on"})).status, SolverStatus::kInvalidInput);
  SolverOptions near = mg_options({"fix_radius=on"});
  near.field_norm = 520.0;
  const SolverSummary<3> fixed = solver.solve(rec.raw, near);
  ASSERT_TRUE(fixed.converged()) << fixed.message;
  EXPECT_NEAR(fixed.calibration.field_norm, 520.0, 1e-9);
  SolverOptions far = mg_options({"fix_radius=on", "retry=off"});
  far.field_norm = 900.0;  // 1.8x the fitted radius: beyond COMPASS_MAX_SCALE_FACTOR
  const SolverSummary<3> refused = solver.solve(rec.raw, far);
  EXPECT_EQ(refused.status, SolverStatus::kNumericalFailure);
  EXPECT_TRUE(contains(refused.message, "bad radius")) << refused.message;
}

// Bit-for-bit values from a scratch transcription of the firmware's own functions (CompassCalibrator.cpp
// @32c5e6b and matrix_alg.cpp @6c082e8 as read, with minimal Vector3f / Matrix3f stand-ins; not part of the
// project, docs/firmware-ardupilot.md) run on the same two streams: one success, and one whose four attempts
// fail on fitness (20 mG noise) and whose fifth is still in step two when the stream ends.
struct Golden {
  nlohmann::json scenario;
  Status status;
  int attempts;
  long samples_read;
  int collected;
  float p[10];
  float fitness_mG;
  long buffer_checksum;  // sum over slots k = 1.. of k * (stream index)
};

TEST(ArduPilotGolden, MatchesTheFirmwareTranscriptionToTheBit) {
  const auto sensor = [](std::vector<double> scale, std::vector<double> angles, std::vector<double> iron) {
    return nlohmann::json{{"scale_factors", scale}, {"nonorthogonality_deg", angles}, {"hard_iron", iron}};
  };
  const Golden cases[] = {
      {{{"units", "mG"},
        {"seed", 100},
        {"field", {{"magnitude", 500.0}, {"inclination_deg", 62.70115048526884}}},
        {"sensor", sensor({0.968447048926952, 0.8644859270880437, 1.0963822875973923},
                          {-2.435219748361905, 0.4967280354201309, 2.4582243788586133},
                          {-228.24145533147063, -331.2422130486627, -65.46227890339242})},
        {"noise", {{"sigma", 2.0}}},
        {"sampling", {{"pattern", "uniform"}, {"samples", 800}}}},
       Status::kSuccess,
       1,
       762,
       300,
       {0x1.e84f2cp+8f, 0x1.a34c24p+7f, 0x1.1ec534p+8f, 0x1.1f5ab4p+6f, 0x1.027996p+0f, 0x1.218134p+0f, 0x1.c8a634p-1f,
        0x1.7212cep-6f, -0x1.4b7984p-6f, -0x1.6dfd2p-8f},
       0x1.148174p+1f,
       19958072},
      {{{"units", "mG"},
        {"seed", 103},
        {"field", {{"magnitude", 500.0}, {"inclination_deg", 25.25599624545002}}},
        {"sensor", sensor({0.9782776917008208, 0.9442441511130374, 1.0256685590522916},
                          {-0.28089374177534765, -1.2013980188179059, 1.7662768891349465},
                          {159.19554698365698, -204.72279142227768, 59.53896820693683})},
        {"noise", {{"sigma", 20.0}}},
        {"sampling", {{"pattern", "uniform"}, {"samples", 3000}}}},
       Status::kRunningStepTwo,
       5,
       3000,
       267,
       {0x1.ed183cp+8f, -0x1.3ef47ap+7f, 0x1.83a08p+7f, -0x1.cb994ep+5f, 1, 1, 1, 0, 0, 0},
       0x1.81ef16p+4f,
       100715642},
  };
  for (const Golden& g : cases) {
    const Recording rec = simulate(scenario_from_json(g.scenario, "golden"));
    const ArduPilotRun run = run_ardupilot(rec.raw);
    EXPECT_EQ(run.status, g.status);
    EXPECT_EQ(run.attempts, g.attempts);
    EXPECT_EQ(run.samples_read, g.samples_read);
    EXPECT_EQ(run.samples_collected, g.collected);
    for (int i = 0; i < 10; ++i) EXPECT_EQ(run.params.p[i], g.p[i]) << "parameter " << i;
    EXPECT_EQ(run.fitness_mG, g.fitness_mG);
    long checksum = 0;
    for (std::size_t k = 0; k < run.buffer.size(); ++k) checksum += static_cast<long>(k + 1) * run.buffer[k];
    EXPECT_EQ(checksum, g.buffer_checksum);
    EXPECT_EQ(static_cast<int>(run.failures.size()), g.attempts - 1);
  }
}

class ArduPilotCli : public ::testing::Test {
 protected:
  void write_stream(int samples, const std::string& name) {
    testing::write_text(dir / "scenario.json", stream_scenario(samples).dump());
    ASSERT_EQ(run_magbench(dir, "simulate " + shell_quoted(dir / "scenario.json") + " -o " + shell_quoted(dir / name))
                  .exit_code,
              0);
  }
  ScratchDir dir;
};

TEST_F(ArduPilotCli, ShortStreamFailsWithTheFirmwaresReason) {
  write_stream(200, "short.csv");
  const testing::RunResult r =
      run_magbench(dir, "calibrate " + shell_quoted(dir / "short.csv") + " --method ardupilot --units mG");
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_TRUE(r.out.empty());
  EXPECT_TRUE(contains(r.err, "the stream ended (200 samples) before the calibrator completed")) << r.err;
  EXPECT_TRUE(contains(r.err, "step one")) << r.err;
}

TEST_F(ArduPilotCli, RefusesWithoutUnitsAndWritesTheSameBytesTwice) {
  write_stream(3000, "raw.csv");
  const testing::RunResult bare =
      run_magbench(dir, "calibrate " + shell_quoted(dir / "raw.csv") + " --method ardupilot");
  EXPECT_EQ(bare.exit_code, 2);
  EXPECT_TRUE(bare.out.empty());
  EXPECT_TRUE(contains(bare.err, "--units")) << bare.err;
  const std::string args = " --method ardupilot --units mG --quiet -o ";
  ASSERT_EQ(
      run_magbench(dir, "calibrate " + shell_quoted(dir / "raw.csv") + args + shell_quoted(dir / "a.json")).exit_code,
      0);
  ASSERT_EQ(
      run_magbench(dir, "calibrate " + shell_quoted(dir / "raw.csv") + args + shell_quoted(dir / "b.json")).exit_code,
      0);
  const std::string a = read_text(dir / "a.json");
  EXPECT_EQ(a, read_text(dir / "b.json"));
  const nlohmann::json j = nlohmann::json::parse(a);
  EXPECT_EQ(j["firmware"]["name"], "ardupilot");
  EXPECT_EQ(j["firmware"]["status"], "success");
  EXPECT_EQ(j["firmware"]["accepted_samples"], kNumSamples);
  EXPECT_EQ(j["firmware"]["ofs"].size(), 3u);
}

}  // namespace
}  // namespace magbench
