// The px4 solver: PX4's own unit test of its fit (mag_calibration_test.cpp, with its expected values and
// tolerances, which are PX4's and not taken from this code's output), then what a user relies on: a clean
// stream in gauss gives the truth back, refusal without units, the same bytes twice, PX4's reason on failure.
#include <gtest/gtest.h>

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "magbench/solvers/px4.hpp"
#include "magbench/solvers/registry.hpp"
#include "test_support.hpp"

namespace magbench {
namespace {

using testing::run_magbench;
using testing::ScratchDir;
using testing::shell_quoted;

const std::string kReplayData = std::string(MAGBENCH_SOURCE_DIR) + "/tests/data/px4/mag_calibration_test_data.csv";
constexpr float kPiF = 3.14159265358979323846f;  // M_PI_F

struct FloatSamples {
  std::vector<float> x, y, z;
  unsigned size() const { return static_cast<unsigned>(x.size()); }
};

// The inputs PX4's test builds (mag_calibration_test.cpp @e96e028, generate2SidesMagData): n / 2 points on
// the circle in the x-y plane, then n / 2 on the circle in the x-z plane, angles accumulated in float.
FloatSamples two_circles(unsigned n, float radius) {
  FloatSamples s;
  const float step = 2.f * kPiF / static_cast<float>(n / 2);
  float angle = 0.f;
  for (unsigned i = 0; i < n / 2; ++i, angle += step) {
    s.x.push_back(radius * std::sin(angle));
    s.y.push_back(radius * std::cos(angle));
    s.z.push_back(0.f);
  }
  angle = 0.f;
  for (unsigned i = n / 2; i < n; ++i, angle += step) {
    s.x.push_back(radius * std::sin(angle));
    s.y.push_back(0.f);
    s.z.push_back(radius * std::cos(angle));
  }
  return s;
}

// generateRegularData: Deserno's equal-area rings, as PX4 writes it, with its ring count
// int(2 pi sin(theta / d_phi)) (rings with a negative count are empty), padded to n with the last point;
// then modifyOffsetScale adds the offset.
FloatSamples regular_sphere(unsigned n, float radius, const std::array<float, 3>& offset) {
  FloatSamples s;
  const float area = 4.f * kPiF * radius * radius / static_cast<float>(n);
  const float spacing = std::sqrt(area);
  const int rings = static_cast<int>(kPiF / spacing);
  const float d_theta = kPiF / static_cast<float>(rings);
  const float d_phi = area / d_theta;
  for (int m = 0; m < rings; ++m) {
    const float theta = kPiF * (static_cast<float>(m) + 0.5f) / static_cast<float>(rings);
    const int points = static_cast<int>(2.f * kPiF * std::sin(theta / d_phi));
    for (int k = 0; k < points; ++k) {
      const float phi = 2.f * kPiF * static_cast<float>(k) / static_cast<float>(points);
      s.x.push_back(radius * std::sin(theta) * std::cos(phi));
      s.y.push_back(radius * std::sin(theta) * std::sin(phi));
      s.z.push_back(radius * std::cos(theta));
    }
  }
  EXPECT_GT(s.size(), 9u);
  EXPECT_LE(s.size(), n);
  while (s.size() < n) {
    s.x.push_back(s.x.back());
    s.y.push_back(s.y.back());
    s.z.push_back(s.z.back());
  }
  for (unsigned k = 0; k < n; ++k) {
    s.x[k] += offset[0];
    s.y[k] += offset[1];
    s.z[k] += offset[2];
  }
  return s;
}

FloatSamples replay_data() {
  FloatSamples s;
  std::ifstream in(kReplayData);
  std::string line;
  std::getline(in, line);  // mx,my,mz
  float x = 0, y = 0, z = 0;
  char comma = 0;
  while (in >> x >> comma >> y >> comma >> z) {
    s.x.push_back(x);
    s.y.push_back(y);
    s.z.push_back(z);
  }
  return s;
}

// PX4 TEST_F(MagCalTest, sphere2Sides): sphere fit from radius 0.2 on two centred circles of 0.4 G.
TEST(Px4Firmware, Sphere2SidesAsPx4Tests) {
  const FloatSamples s = two_circles(240, 0.4f);
  px4::SphereParams sphere;
  sphere.radius = 0.2f;
  const px4::FitReport fit = px4::lm_mag_fit(s.x.data(), s.y.data(), s.z.data(), s.size(), sphere, false);
  EXPECT_TRUE(fit.ok);
  EXPECT_NEAR(sphere.radius, 0.4f, 0.001f);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(sphere.offset[i], 0.f, 0.001f) << i;
    EXPECT_NEAR(sphere.diag[i], 1.f, 0.001f) << i;
  }
}

// PX4 TEST_F(MagCalTest, sphereRegularlySpaced): 0.4 G sphere centred at (-1.07, 0.35, -0.78).
TEST(Px4Firmware, SphereRegularlySpacedAsPx4Tests) {
  const std::array<float, 3> offset_true = {-1.07f, 0.35f, -0.78f};
  const FloatSamples s = regular_sphere(240, 0.4f, offset_true);
  px4::SphereParams sphere;
  sphere.radius = 0.2f;
  const px4::FitReport fit = px4::lm_mag_fit(s.x.data(), s.y.data(), s.z.data(), s.size(), sphere, false);
  EXPECT_TRUE(fit.ok);
  EXPECT_NEAR(sphere.radius, 0.4f, 0.001f);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(sphere.offset[i], offset_true[i], 0.001f) << i;
}

// PX4 TEST_F(MagCalTest, replayTestData): the replayed log (mag_data1_x/y/z, 231 samples; tests/data/px4/),
// sphere fit, then sphere + ellipsoid fit, against PX4's expected offsets and scales.
TEST(Px4Firmware, ReplayTestDataAsPx4Tests) {
  const FloatSamples s = replay_data();
  ASSERT_EQ(s.size(), 231u);
  const std::array<float, 3> offset_true = {-0.18f, 0.05f, -0.58f}, scale_true = {1.f, 1.06f, 0.94f};
  px4::SphereParams sphere;
  sphere.radius = 0.2f;
  EXPECT_TRUE(px4::lm_mag_fit(s.x.data(), s.y.data(), s.z.data(), s.size(), sphere, false).ok);
  EXPECT_NEAR(sphere.radius, 0.4f, 0.1f);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(sphere.offset[i], offset_true[i], 0.01f) << i;

  px4::SphereParams ellipsoid;
  ellipsoid.radius = 0.2f;
  EXPECT_TRUE(px4::lm_mag_fit(s.x.data(), s.y.data(), s.z.data(), s.size(), ellipsoid, false).ok);
  EXPECT_TRUE(px4::lm_mag_fit(s.x.data(), s.y.data(), s.z.data(), s.size(), ellipsoid, true).ok);
  EXPECT_NEAR(ellipsoid.radius, 0.4f, 0.1f);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(ellipsoid.offset[i], offset_true[i], 0.01f) << i;
    EXPECT_NEAR(ellipsoid.diag[i], scale_true[i], 0.01f) << i;
  }
}

// The replay to the last bit of float: the values below were printed (%.9g, which round-trips a float) by
// PX4's own lm_fit.cpp @15c4f08 with SquareMatrix.hpp @5d2e7c8, compiled from PX4's source with g++ 12.2 -O2
// on x86-64 and run on tests/data/px4/ (a local check, not part of this project; the harness called
// lm_mag_fit as mag_calibrate_all does: radius 0.2, then the sphere fit, then the ellipsoid fit).
TEST(Px4Firmware, ReplayMatchesPx4sCompiledFitToTheBit) {
  const FloatSamples s = replay_data();
  px4::SphereParams p;
  p.radius = 0.2f;
  ASSERT_TRUE(px4::lm_mag_fit(s.x.data(), s.y.data(), s.z.data(), s.size(), p, false).ok);
  EXPECT_EQ(p.offset, (std::array<float, 3>{-0.188634217f, 0.0465531126f, -0.578405559f}));
  EXPECT_EQ(p.radius, 0.362430573f);
  ASSERT_TRUE(px4::lm_mag_fit(s.x.data(), s.y.data(), s.z.data(), s.size(), p, true).ok);
  EXPECT_EQ(p.offset, (std::array<float, 3>{-0.189152539f, 0.0451737568f, -0.578576446f}));
  EXPECT_EQ(p.diag, (std::array<float, 3>{1.00465798f, 1.05974174f, 0.940493584f}));
  EXPECT_EQ(p.offdiag, (std::array<float, 3>{0.012658176f, 0.00409315387f, 0.0136320088f}));
  EXPECT_EQ(p.radius, 0.362430573f);
}

// The same replay through the command line: PX4's flow (sphere, then ellipsoid) gives PX4's expected values.
TEST(Px4Cli, ReplayTestDataThroughCalibrate) {
  ScratchDir dir;
  const auto r = run_magbench(dir, "calibrate " + shell_quoted(kReplayData) + " --method px4 --units G");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto out = nlohmann::json::parse(r.out);
  const auto& fw = out.at("firmware");
  EXPECT_EQ(fw.at("name"), "px4");
  EXPECT_EQ(fw.at("units"), "G");
  EXPECT_EQ(fw.at("check"), "ok");
  EXPECT_EQ(fw.at("ellipsoid_fit"), "ok");
  const std::array<double, 3> offset_true = {-0.18, 0.05, -0.58}, scale_true = {1.0, 1.06, 0.94};
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(fw.at("offsets")[i].get<double>(), offset_true[i], 0.01) << i;
    EXPECT_NEAR(out.at("offset")[i].get<double>(), offset_true[i], 0.01) << i;
    EXPECT_NEAR(fw.at("scales")[i].get<double>(), scale_true[i], 0.01) << i;
  }
  EXPECT_NEAR(fw.at("radius").get<double>(), 0.4, 0.1);
}

// A clean full-sphere stream of 0.5 G with known hard and (symmetric) soft iron.
struct Truth {
  Matrix3 w;  // corrected = w (raw - offset), |corrected| = field
  Vector3 offset{0.12, -0.21, 0.33};
  double field = 0.5;
  Truth() { w << 1.06, 0.03, -0.02, 0.03, 0.95, 0.04, -0.02, 0.04, 1.01; }
};

Samples<3> clean_stream(const Truth& truth, int n) {
  Samples<3> raw(3, n);
  const double golden = kPi * (3.0 - std::sqrt(5.0));
  const Matrix3 distortion = truth.w.inverse();
  for (int i = 0; i < n; ++i) {
    const double zc = 1.0 - 2.0 * (i + 0.5) / n, rho = std::sqrt(1.0 - zc * zc), phi = golden * i;
    raw.col(i) = distortion * (truth.field * Vector3(rho * std::cos(phi), rho * std::sin(phi), zc)) + truth.offset;
  }
  return raw;
}

TEST(Px4Solver, CleanStreamInGaussGivesTheTruth) {
  const Truth truth;
  SolverOptions options;
  options.data_units = "G";
  options.field_norm = truth.field;
  const SolverSummary<3> s = find_solver("px4").solve(clean_stream(truth, 240), options);
  ASSERT_TRUE(s.converged()) << s.message;
  EXPECT_LT((s.calibration.offset - truth.offset).norm(), 1e-6);                         // measured 1.6e-8 G
  EXPECT_LT((s.calibration.compensation_matrix - truth.w).cwiseAbs().maxCoeff(), 1e-5);  // measured 2.9e-8
  ASSERT_TRUE(s.firmware.has_value());
  EXPECT_EQ(s.firmware->firmware, "px4");
  EXPECT_EQ(s.firmware->units, "G");
}

TEST(Px4Solver, ConvertsDataInOtherUnitsToGauss) {
  // The same stream in microtesla (1 G = 100 uT): the same calibration in microtesla, PX4's numbers in gauss.
  const Truth truth;
  SolverOptions gauss, micro;
  gauss.data_units = "G";
  micro.data_units = "uT";
  const SolverSummary<3> g = find_solver("px4").solve(clean_stream(truth, 240), gauss);
  const SolverSummary<3> u = find_solver("px4").solve(Samples<3>(100.0 * clean_stream(truth, 240)), micro);
  ASSERT_TRUE(g.converged() && u.converged());
  EXPECT_LT((u.calibration.offset - 100.0 * g.calibration.offset).norm(), 1e-9);
  EXPECT_NEAR(u.calibration.field_norm, 100.0 * g.calibration.field_norm, 1e-9);
  EXPECT_EQ(u.firmware->values, g.firmware->values);
}

TEST(Px4Solver, TwoSidesFitsTheSphereOnlyAndKeepsTheIdentity) {
  const Truth truth;
  SolverOptions options;
  options.data_units = "G";
  options.method_options = {"sides=2"};
  const SolverSummary<3> s = find_solver("px4").solve(clean_stream(truth, 240), options);
  ASSERT_TRUE(s.converged()) << s.message;
  const Matrix3 w = s.calibration.compensation_matrix;
  EXPECT_LT((w - w(0, 0) * Matrix3::Identity()).norm(), 1e-12);  // a scalar multiple of the identity
  const auto words = s.firmware->words;
  EXPECT_NE(std::find(words.begin(), words.end(),
                      std::pair<std::string, std::string>("ellipsoid_fit", "skipped (sides <= 2)")),
            words.end());
}

TEST(Px4Solver, DeadbandKeepsASmallOffsetOut) {
  // Magnetometer::set_offset stores an offset only when it moves by more than 0.005 G.
  Truth truth;
  truth.w.setIdentity();
  truth.offset = Vector3(0.002, -0.001, 0.002);
  SolverOptions options;
  options.data_units = "G";
  const SolverSummary<3> plain = find_solver("px4").solve(clean_stream(truth, 240), options);
  options.method_options = {"deadband=on"};
  const SolverSummary<3> banded = find_solver("px4").solve(clean_stream(truth, 240), options);
  ASSERT_TRUE(plain.converged() && banded.converged());
  EXPECT_LT((plain.calibration.offset - truth.offset).norm(), 1e-4);
  EXPECT_EQ(banded.calibration.offset, Vector3::Zero());
  EXPECT_EQ(banded.calibration.compensation_matrix, banded.calibration.compensation_matrix(0, 0) * Matrix3::Identity());
}

TEST(Px4Solver, MoreSamplesThanPx4CanCountFail) {
  const Truth truth;
  SolverOptions options;
  options.data_units = "G";
  const SolverSummary<3> s = find_solver("px4").solve(clean_stream(truth, 65536), options);
  EXPECT_EQ(s.status, SolverStatus::kNumericalFailure);
  EXPECT_NE(s.message.find("uint16_t"), std::string::npos) << s.message;
}

TEST(Px4Firmware, CheckCalibrationResultLimits) {
  px4::SphereParams p;
  p.radius = 0.45f;
  EXPECT_TRUE(px4::check_calibration_result(p).ok);
  px4::SphereParams nan = p;
  nan.offdiag[2] = NAN;
  EXPECT_EQ(px4::check_calibration_result(nan).reason, "Retry calibration (sphere NaN, 0)");
  px4::SphereParams large = p;
  large.radius = 0.7f;  // the upper limit is excluded
  EXPECT_EQ(px4::check_calibration_result(large).reason, "Retry calibration (mag 0 sphere radius invalid 0.700)");
  px4::SphereParams negative = p;
  negative.diag[1] = 0.f;
  EXPECT_EQ(px4::check_calibration_result(negative).reason, "Retry calibration (mag 0 with non-positive scale)");
  px4::SphereParams far = p;
  far.offset[0] = -1.31f;  // only a warning
  const px4::CheckReport warned = px4::check_calibration_result(far);
  EXPECT_TRUE(warned.ok);
  EXPECT_EQ(warned.warning, "Warning: mag 0 with large offsets");
}

void write_stream(const std::filesystem::path& path, const Samples<3>& raw) {
  std::string text = "mx,my,mz\n";
  for (Eigen::Index i = 0; i < raw.cols(); ++i) text += fmt::format("{},{},{}\n", raw(0, i), raw(1, i), raw(2, i));
  testing::write_text(path, text);
}

TEST(Px4Cli, RefusesDataWithoutUnits) {
  ScratchDir dir;
  write_stream(dir / "clean.csv", clean_stream(Truth{}, 240));
  const auto r = run_magbench(dir, "calibrate " + shell_quoted(dir / "clean.csv") + " --method px4");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(r.out.empty());
  EXPECT_NE(r.err.find("--units"), std::string::npos) << r.err;
}

TEST(Px4Cli, SameFileSameBytes) {
  ScratchDir dir;
  write_stream(dir / "clean.csv", clean_stream(Truth{}, 240));
  const std::string args = "calibrate " + shell_quoted(dir / "clean.csv") + " --method px4 --units G";
  const auto a = run_magbench(dir, args);
  const auto b = run_magbench(dir, args);
  ASSERT_EQ(a.exit_code, 0) << a.err;
  EXPECT_EQ(a.out, b.out);
}

TEST(Px4Cli, FitFailureExitsOneWithPx4sReason) {
  // A 0.1 G field: lm_mag_fit only succeeds with a radius in 0.2 .. 0.7 G, so PX4 says it cannot fit.
  Truth truth;
  truth.field = 0.1;
  ScratchDir dir;
  write_stream(dir / "weak.csv", clean_stream(truth, 240));
  const auto r = run_magbench(dir, "calibrate " + shell_quoted(dir / "weak.csv") + " --method px4 --units G -o " +
                                       shell_quoted(dir / "out.json"));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("Retry calibration (unable to fit mag 0)"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(dir / "out.json"));
}

// A stream PX4 accepts from its fits but check_calibration_result refuses: 600 samples of 0.245 G over the
// cap z >= -0.5, 15 % soft iron, offsets up to 1 G, 0.01 G noise, from a 64-bit LCG (seed 195). PX4's own
// compiled lm_fit (see ReplayMatchesPx4sCompiledFitToTheBit) ends this stream's ellipsoid fit "successfully"
// with the z scale at -0.1085, so PX4 refuses it for a non-positive scale.
Samples<3> lcg_cap_stream(std::uint64_t seed, int n) {
  std::uint64_t state = seed;
  const auto uniform = [&state] {
    state = 6364136223846793005ULL * state + 1442695040888963407ULL;
    return static_cast<double>(state >> 11) * 0x1p-53;
  };
  const double field = 0.245, z_low = -0.5, soft = 0.15, offsets = 1.0, noise = 0.01;
  Matrix3 a = Matrix3::Identity();
  for (int i = 0; i < 3; ++i) {
    for (int j = i; j < 3; ++j) {
      const double e = soft * (2.0 * uniform() - 1.0);
      a(i, j) += e;
      if (i != j) a(j, i) += e;
    }
  }
  Vector3 o;
  for (int k = 0; k < 3; ++k) o(k) = offsets * (2.0 * uniform() - 1.0);
  Samples<3> raw(3, n);
  for (int i = 0; i < n; ++i) {
    const double z = z_low + (1.0 - z_low) * uniform(), phi = 2.0 * kPi * uniform(), r = std::sqrt(1.0 - z * z);
    const double u[3] = {r * std::cos(phi), r * std::sin(phi), z};
    for (int k = 0; k < 3; ++k) {
      double sum = 0.0;
      for (int j = 0; j < 3; ++j) sum += a(k, j) * field * u[j];
      raw(k, i) = sum + o(k) + noise * (2.0 * uniform() - 1.0);
    }
  }
  return raw;
}

TEST(Px4Cli, CheckFailureExitsOneWithPx4sReason) {
  ScratchDir dir;
  write_stream(dir / "cap.csv", lcg_cap_stream(195, 600));
  const auto r = run_magbench(dir, "calibrate " + shell_quoted(dir / "cap.csv") + " --method px4 --units G");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_TRUE(r.out.empty());
  EXPECT_NE(r.err.find("Retry calibration (mag 0 with non-positive scale)"), std::string::npos) << r.err;
  // The library says the same, with the fit's words: both fits succeeded, the check did not.
  SolverOptions options;
  options.data_units = "G";
  const SolverSummary<3> s = find_solver("px4").solve(lcg_cap_stream(195, 600), options);
  EXPECT_EQ(s.status, SolverStatus::kNumericalFailure);
  ASSERT_TRUE(s.firmware.has_value());
  const auto& words = s.firmware->words;
  const auto word = [&words](const std::string& key) {
    for (const auto& [k, v] : words) {
      if (k == key) return v;
    }
    return std::string("(none)");
  };
  EXPECT_EQ(word("sphere_fit"), "ok");
  EXPECT_EQ(word("ellipsoid_fit"), "ok");
  EXPECT_EQ(word("check"), "failed");
}

}  // namespace
}  // namespace magbench
