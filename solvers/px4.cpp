#include "magbench/solvers/px4.hpp"

#include <fmt/format.h>

#include <cfloat>
#include <cmath>
#include <vector>

// Everything below is float arithmetic in PX4's order of operations; this file is compiled with
// -ffp-contract=off (CMakeLists.txt) so that no multiply-add is fused where PX4's x86 builds fuse none.
namespace magbench {
namespace px4 {
namespace {

template <int M>
using SquareF = std::array<std::array<float, M>, M>;

// matrix::inv (SquareMatrix.hpp @5d2e7c8): LU without pivoting, except that a diagonal element below
// FLT_EPSILON is swapped with the first row beneath it above FLT_EPSILON; false (out untouched) when a pivot
// stays below FLT_EPSILON or the inverse is not finite.
template <int M>
bool invert(const SquareF<M>& a, SquareF<M>& out) {
  SquareF<M> l{}, u = a, p{};
  for (int i = 0; i < M; ++i) l[i][i] = p[i][i] = 1.f;
  const auto swap_rows = [](SquareF<M>& m, int r, int s) { std::swap(m[r], m[s]); };
  const auto swap_cols = [](SquareF<M>& m, int r, int s) {
    for (int i = 0; i < M; ++i) std::swap(m[i][r], m[i][s]);
  };
  for (int n = 0; n < M; ++n) {
    if (std::fabs(u[n][n]) < FLT_EPSILON) {
      for (int i = n + 1; i < M; ++i) {
        if (std::fabs(u[i][n]) > FLT_EPSILON) {
          swap_rows(u, i, n);
          swap_rows(p, i, n);
          swap_rows(l, i, n);
          swap_cols(l, i, n);
          break;
        }
      }
    }
    if (std::fabs(u[n][n]) < FLT_EPSILON) return false;
    for (int i = n + 1; i < M; ++i) {
      l[i][n] = u[i][n] / u[n][n];
      for (int k = n; k < M; ++k) u[i][k] -= l[i][n] * u[n][k];
    }
  }
  for (int c = 0; c < M; ++c) {  // L Y = P, forward (unit diagonal)
    for (int i = 0; i < M; ++i) {
      for (int j = 0; j < i; ++j) p[i][c] -= l[i][j] * p[j][c];
    }
  }
  for (int c = 0; c < M; ++c) {  // U X = Y, backward
    for (int k = 0; k < M; ++k) {
      const int i = M - 1 - k;
      for (int j = i + 1; j < M; ++j) p[i][c] -= u[i][j] * p[j][c];
      p[i][c] /= u[i][i];
    }
  }
  for (const auto& row : p) {
    for (const float v : row) {
      if (!std::isfinite(v)) return false;
    }
  }
  out = p;
  return true;
}

// lm_fit.cpp's iteration_result.
struct IterationState {
  float gradient_damping = 1.f;
  float cost = 1e30f;
  bool success = true;
};

constexpr float kLmaDamping = 10.f;  // lma_damping of both iterations

// The LM choice shared by both iterations (lm_fit.cpp, after "Levenberg-Marquardt-part-starts-here"):
// fit1 is the step with lambda, fit2 the step with lambda / 10. Returns the fitness to compare with the cost
// and whether fit2's parameters replace fit1's. When both are worse, lambda grows but the fitness stays
// the old cost, so the (worse) fit1 step is still taken: PX4's behaviour, kept.
bool choose_step(float fit1, float fit2, IterationState& state, float& fitness) {
  fitness = state.cost;
  if (fit1 > state.cost && fit2 > state.cost) {
    state.gradient_damping *= kLmaDamping;
  } else if (fit2 < state.cost && fit2 < fit1) {
    state.gradient_damping /= kLmaDamping;
    fitness = fit2;
    return true;
  } else if (fit1 < state.cost) {
    fitness = fit1;
  }
  return false;
}

// lm_sphere_fit_iteration: radius and offset (4 unknowns) with the scale matrix held.
void sphere_iteration(const float x[], const float y[], const float z[], unsigned n, SphereParams& p,
                      IterationState& state) {
  const auto& d = p.diag;
  const auto& od = p.offdiag;
  SquareF<4> jtj{};
  float jtfi[4] = {};
  for (unsigned k = 0; k < n; ++k) {
    const float dx = x[k] - p.offset[0], dy = y[k] - p.offset[1], dz = z[k] - p.offset[2];
    const float a = (d[0] * dx) + (od[0] * dy) + (od[1] * dz);
    const float b = (od[0] * dx) + (d[1] * dy) + (od[2] * dz);
    const float c = (od[1] * dx) + (od[2] * dy) + (d[2] * dz);
    const float length = std::sqrt(a * a + b * b + c * c);
    const float jacobian[4] = {1.f, ((d[0] * a) + (od[0] * b) + (od[1] * c)) / length,
                               ((od[0] * a) + (d[1] * b) + (od[2] * c)) / length,
                               ((od[1] * a) + (od[2] * b) + (d[2] * c)) / length};
    const float residual = p.radius - length;
    for (int i = 0; i < 4; ++i) {
      for (int j = 0; j < 4; ++j) jtj[i][j] += jacobian[i] * jacobian[j];
      jtfi[i] += jacobian[i] * residual;
    }
  }
  float fit1_params[4] = {p.radius, p.offset[0], p.offset[1], p.offset[2]};
  float fit2_params[4] = {p.radius, p.offset[0], p.offset[1], p.offset[2]};
  SquareF<4> symmetric{};
  for (int i = 0; i < 4; ++i) {
    for (int j = 0; j < 4; ++j) symmetric[i][j] = (jtj[i][j] + jtj[j][i]) * 0.5f;  // "fix numerical issues"
  }
  SquareF<4> jtj1 = symmetric, jtj2 = symmetric;
  for (int i = 0; i < 4; ++i) {
    jtj1[i][i] += state.gradient_damping;
    jtj2[i][i] += state.gradient_damping / kLmaDamping;
  }
  if (!invert<4>(jtj1, jtj1) || !invert<4>(jtj2, jtj2)) {
    state.success = false;
    return;
  }
  for (int row = 0; row < 4; ++row) {
    for (int col = 0; col < 4; ++col) {
      fit1_params[row] -= jtfi[col] * jtj1[row][col];
      fit2_params[row] -= jtfi[col] * jtj2[row][col];
    }
  }
  float fit1 = 0.f, fit2 = 0.f;
  for (unsigned k = 0; k < n; ++k) {
    // PX4 adds instead of subtracting the z offset in a and b of the fit1 trial (lm_fit.cpp, "Calculate mean
    // squared residuals"): kept, since it decides which step is taken.
    float a = (d[0] * (x[k] - fit1_params[1])) + (od[0] * (y[k] - fit1_params[2])) + (od[1] * (z[k] + fit1_params[3]));
    float b = (od[0] * (x[k] - fit1_params[1])) + (d[1] * (y[k] - fit1_params[2])) + (od[2] * (z[k] + fit1_params[3]));
    float c = (od[1] * (x[k] - fit1_params[1])) + (od[2] * (y[k] - fit1_params[2])) + (d[2] * (z[k] - fit1_params[3]));
    float residual = fit1_params[0] - std::sqrt(a * a + b * b + c * c);
    fit1 += residual * residual;
    a = (d[0] * (x[k] - fit2_params[1])) + (od[0] * (y[k] - fit2_params[2])) + (od[1] * (z[k] - fit2_params[3]));
    b = (od[0] * (x[k] - fit2_params[1])) + (d[1] * (y[k] - fit2_params[2])) + (od[2] * (z[k] - fit2_params[3]));
    c = (od[1] * (x[k] - fit2_params[1])) + (od[2] * (y[k] - fit2_params[2])) + (d[2] * (z[k] - fit2_params[3]));
    residual = fit2_params[0] - std::sqrt(a * a + b * b + c * c);
    fit2 += residual * residual;
  }
  fit1 = std::sqrt(fit1) / static_cast<float>(n);
  fit2 = std::sqrt(fit2) / static_cast<float>(n);
  float fitness = 0.f;
  const float* chosen = choose_step(fit1, fit2, state, fitness) ? fit2_params : fit1_params;
  if (std::isfinite(fitness) && fitness <= state.cost) {
    state.cost = fitness;
    p.radius = chosen[0];
    p.offset = {chosen[1], chosen[2], chosen[3]};
    state.success = true;
  } else {
    state.success = false;
  }
}

// lm_ellipsoid_fit_iteration: offset, diagonal and off-diagonal (9 unknowns) with the radius held.
void ellipsoid_iteration(const float x[], const float y[], const float z[], unsigned n, SphereParams& p,
                         IterationState& state) {
  const auto& d = p.diag;
  const auto& od = p.offdiag;
  SquareF<9> jtj{};
  float jtfi[9] = {};
  // PX4 accumulates fit1 from the current parameters' residuals here and goes on adding the fit1 trial's
  // below without resetting it, so fit1 = sqrt(SSE(current) + SSE(trial 1)) / N: kept.
  float fit1 = 0.f, fit2 = 0.f;
  for (unsigned k = 0; k < n; ++k) {
    const float dx = x[k] - p.offset[0], dy = y[k] - p.offset[1], dz = z[k] - p.offset[2];
    const float a = (d[0] * dx) + (od[0] * dy) + (od[1] * dz);
    const float b = (od[0] * dx) + (d[1] * dy) + (od[2] * dz);
    const float c = (od[1] * dx) + (od[2] * dy) + (d[2] * dz);
    const float length = std::sqrt(a * a + b * b + c * c);
    const float residual = p.radius - length;
    fit1 += residual * residual;
    const float jacobian[9] = {((d[0] * a) + (od[0] * b) + (od[1] * c)) / length,
                               ((od[0] * a) + (d[1] * b) + (od[2] * c)) / length,
                               ((od[1] * a) + (od[2] * b) + (d[2] * c)) / length,
                               -1.f * (dx * a) / length,
                               -1.f * (dy * b) / length,
                               -1.f * (dz * c) / length,
                               -1.f * ((dy * a) + (dx * b)) / length,
                               -1.f * ((dz * a) + (dx * c)) / length,
                               -1.f * ((dz * b) + (dy * c)) / length};
    for (int i = 0; i < 9; ++i) {
      for (int j = 0; j < 9; ++j) jtj[i][j] += jacobian[i] * jacobian[j];
      jtfi[i] += jacobian[i] * residual;
    }
  }
  float fit1_params[9] = {p.offset[0], p.offset[1], p.offset[2], d[0], d[1], d[2], od[0], od[1], od[2]};
  float fit2_params[9];
  std::copy(std::begin(fit1_params), std::end(fit1_params), std::begin(fit2_params));
  SquareF<9> jtj1 = jtj, jtj2 = jtj;  // no symmetrisation here, unlike the sphere iteration
  for (int i = 0; i < 9; ++i) {
    jtj1[i][i] += state.gradient_damping;
    jtj2[i][i] += state.gradient_damping / kLmaDamping;
  }
  if (!invert<9>(jtj1, jtj1) || !invert<9>(jtj2, jtj2)) {
    state.success = false;
    return;
  }
  for (int row = 0; row < 9; ++row) {
    for (int col = 0; col < 9; ++col) {
      fit1_params[row] -= jtfi[col] * jtj1[row][col];
      fit2_params[row] -= jtfi[col] * jtj2[row][col];
    }
  }
  const auto trial_residual = [&](const float* f, unsigned k) {
    const float a = (f[3] * (x[k] - f[0])) + (f[6] * (y[k] - f[1])) + (f[7] * (z[k] - f[2]));
    const float b = (f[6] * (x[k] - f[0])) + (f[4] * (y[k] - f[1])) + (f[8] * (z[k] - f[2]));
    const float c = (f[7] * (x[k] - f[0])) + (f[8] * (y[k] - f[1])) + (f[5] * (z[k] - f[2]));
    return p.radius - std::sqrt(a * a + b * b + c * c);
  };
  for (unsigned k = 0; k < n; ++k) {
    const float r1 = trial_residual(fit1_params, k);
    fit1 += r1 * r1;
    const float r2 = trial_residual(fit2_params, k);
    fit2 += r2 * r2;
  }
  fit1 = std::sqrt(fit1) / static_cast<float>(n);
  fit2 = std::sqrt(fit2) / static_cast<float>(n);
  float fitness = 0.f;
  const float* chosen = choose_step(fit1, fit2, state, fitness) ? fit2_params : fit1_params;
  if (std::isfinite(fitness) && fitness <= state.cost) {
    state.cost = fitness;
    p.offset = {chosen[0], chosen[1], chosen[2]};
    p.diag = {chosen[3], chosen[4], chosen[5]};
    p.offdiag = {chosen[6], chosen[7], chosen[8]};
    state.success = true;
  } else {
    state.success = false;
  }
}

}  // namespace

FitReport lm_mag_fit(const float x[], const float y[], const float z[], unsigned samples, SphereParams& params,
                     bool full_ellipsoid) {
  // lm_mag_fit's constants (lm_fit.cpp): the thresholds are written as double literals there and rounded
  // to float on initialisation, as here.
  constexpr int kMaxIterations = 100, kMinIterations = 10;
  const float cost_threshold = static_cast<float>(0.01), step_threshold = static_cast<float>(0.001);
  const float min_radius = static_cast<float>(0.2), max_radius = static_cast<float>(0.7);
  IterationState state;
  FitReport report;
  for (int i = 0; i < kMaxIterations; ++i) {
    if (full_ellipsoid) {
      ellipsoid_iteration(x, y, z, samples, params, state);
    } else {
      sphere_iteration(x, y, z, samples, params, state);
    }
    report.iterations = i + 1;
    if (state.success && min_radius < params.radius && params.radius < max_radius && i > kMinIterations &&
        (state.cost < cost_threshold || state.gradient_damping < step_threshold)) {
      report.ok = true;
      break;
    }
  }
  report.fitness = state.cost;
  report.gradient_damping = state.gradient_damping;
  return report;
}

CheckReport check_calibration_result(const SphereParams& p) {
  // mag_calibration.cpp @e3fd506, check_calibration_result, for the first magnetometer (instance 0).
  CheckReport report;
  const float must_be_finite[] = {p.offset[0], p.offset[1], p.offset[2],  p.radius,     p.diag[0],
                                  p.diag[1],   p.diag[2],   p.offdiag[0], p.offdiag[1], p.offdiag[2]};
  for (const float v : must_be_finite) {
    if (!std::isfinite(v)) {
      report.reason = "Retry calibration (sphere NaN, 0)";
      return report;
    }
  }
  if (p.radius < 0.2f || p.radius >= 0.7f) {  // "earth field between 0.25 and 0.65 Gauss"
    report.reason =
        fmt::format("Retry calibration (mag 0 sphere radius invalid {:.3f})", static_cast<double>(p.radius));
    return report;
  }
  for (const float v : {p.radius, p.diag[0], p.diag[1], p.diag[2]}) {
    if (v <= 0.f) {
      report.reason = "Retry calibration (mag 0 with non-positive scale)";
      return report;
    }
  }
  constexpr float kMagMaxOffsetLen = 1.3f;  // MAG_MAX_OFFSET_LEN: a warning only
  for (const float v : p.offset) {
    if (std::fabs(v) > kMagMaxOffsetLen) {
      report.warning = "Warning: mag 0 with large offsets";
      break;
    }
  }
  report.ok = true;
  return report;
}

}  // namespace px4

OptionTable<Px4Options> Px4Options::table() {
  using O = Px4Options;
  OptionTable<O> table;
  table
      .real("initial_radius", &O::initial_radius, 0.001, 10.0,
            "radius the sphere fit starts from, gauss: PX4's MAG_SPHERE_RADIUS_DEFAULT 0.2, or the World Magnetic "
            "Model's field strength PX4 uses when it has a GPS fix")
      .integer("sides", &O::sides, 1, 6,
               "sides in CAL_MAG_SIDES: 6 stores offset, scales and off-diagonals; 3-5 fit the ellipsoid but keep the "
               "existing (here identity) scale matrix and store the offset only; 1-2 fit the sphere only")
      .choice("deadband", &O::deadband, {"off", "on"},
              "on: store a value only as Magnetometer::set_offset/set_scale/set_offdiagonal do, when it differs from "
              "the existing calibration (here a fresh one: offset 0, identity) by more than 0.005 G / 0.01 / 0.01");
  return table;
}

SolverSummary<3> Px4Solver::solve_spatial(const SolverInput<3>& input) const {
  const auto n = static_cast<unsigned>(input.samples.cols());
  if (n > 65535u) {
    return SolverSummary<3>::Failure(SolverStatus::kNumericalFailure,
                                     fmt::format("{} samples: PX4's lm_fit counts samples in a uint16_t, so above "
                                                 "65535 its loops never end on the firmware (PX4 itself collects "
                                                 "240); give at most 65535",
                                                 n));
  }
  SolverSummary<3> summary;
  // The collected set, in float as PX4's worker_data.x/y/z hold it.
  std::vector<float> x(n), y(n), z(n);
  for (unsigned i = 0; i < n; ++i) {
    x[i] = static_cast<float>(input.samples(0, i));
    y[i] = static_cast<float>(input.samples(1, i));
    z[i] = static_cast<float>(input.samples(2, i));
  }
  const Px4Options typed = typed_options<Px4Options>(input.values, input.options);
  const int sides = typed.sides;
  // mag_calibrate_all: offset 0, identity scale, radius get_sphere_radius(); the ellipsoid fit starts from the
  // sphere fit's result and only after a successful sphere fit, unless calibration_sides <= 2.
  px4::SphereParams params;
  params.radius = static_cast<float>(typed.initial_radius);
  const px4::FitReport sphere = px4::lm_mag_fit(x.data(), y.data(), z.data(), n, params, false);
  px4::FitReport ellipsoid;
  const bool ellipsoid_runs = sphere.ok && sides > 2;
  if (ellipsoid_runs) ellipsoid = px4::lm_mag_fit(x.data(), y.data(), z.data(), n, params, true);

  FirmwareReport firmware{"px4", "G", {}, {}, {}};
  firmware.words.emplace_back("sphere_fit", sphere.ok ? "ok" : "failed");
  firmware.words.emplace_back("ellipsoid_fit", !sphere.ok        ? "not run"
                                               : !ellipsoid_runs ? "skipped (sides <= 2)"
                                               : ellipsoid.ok    ? "ok"
                                                                 : "failed (its last accepted iterate is kept)");
  summary.iterations = sphere.iterations + ellipsoid.iterations;
  const double fitness = ellipsoid_runs ? ellipsoid.fitness : sphere.fitness;
  const auto add = [&](const char* key, Eigen::MatrixXd value) { firmware.values.emplace_back(key, std::move(value)); };
  add("sphere_fitness", Eigen::MatrixXd::Constant(1, 1, sphere.fitness));
  add("fitness", Eigen::MatrixXd::Constant(1, 1, fitness));
  firmware.counts = {{"sphere_iterations", sphere.iterations}, {"ellipsoid_iterations", ellipsoid.iterations}};

  const auto fail = [&](const std::string& reason) {
    firmware.words.emplace_back("check", sphere.ok ? "failed" : "not run");
    firmware.words.emplace_back("reason", reason);
    summary.status = SolverStatus::kNumericalFailure;
    summary.message = fmt::format("PX4 refuses the calibration: {}", reason);
    summary.firmware = firmware;
    return summary;
  };
  if (!sphere.ok) return fail("Retry calibration (unable to fit mag 0)");
  const px4::CheckReport check = px4::check_calibration_result(params);
  if (!check.ok) return fail(check.reason);
  firmware.words.emplace_back("check", "ok");
  firmware.words.emplace_back("reason", check.warning);

  // What mag_calibrate_all stores (Magnetometer::set_offset, set_scale, set_offdiagonal) over a fresh
  // calibration: offset 0, identity. With fewer than 6 sides PX4 appends to the existing calibration: offset
  // = existing + fitted / existing scale diagonal, the scale matrix unchanged.
  const bool deadband = typed.deadband;
  const auto norm_squared = [](const std::array<float, 3>& v) { return v[0] * v[0] + v[1] * v[1] + v[2] * v[2]; };
  std::array<float, 3> offset{0.f, 0.f, 0.f}, diag{1.f, 1.f, 1.f}, offdiag{0.f, 0.f, 0.f};
  if (!deadband || norm_squared(params.offset) > 0.005f * 0.005f) offset = params.offset;
  if (sides == 6) {
    const std::array<float, 3> diag_change = {diag[0] - params.diag[0], diag[1] - params.diag[1],
                                              diag[2] - params.diag[2]};
    if (!deadband || norm_squared(diag_change) > 0.01f * 0.01f) diag = params.diag;
    if (!deadband || norm_squared(params.offdiag) > 0.01f * 0.01f) offdiag = params.offdiag;
  }
  const Eigen::Vector3d offset_g(offset[0], offset[1], offset[2]);
  const Eigen::Vector3d diag_g(diag[0], diag[1], diag[2]), offdiag_g(offdiag[0], offdiag[1], offdiag[2]);
  add("offsets", offset_g);
  add("scales", diag_g);
  add("offdiagonals", offdiag_g);
  add("radius", Eigen::MatrixXd::Constant(1, 1, params.radius));

  // Magnetometer::Correct: mag = scale * (raw - offset), scale = [diag offdiag] symmetric; |mag| ~ radius.
  Matrix3 scale;
  scale << diag_g(0), offdiag_g(0), offdiag_g(1), offdiag_g(0), diag_g(1), offdiag_g(2), offdiag_g(1), offdiag_g(2),
      diag_g(2);
  summary.status = SolverStatus::kConverged;
  summary.calibration.compensation_matrix = scale;
  summary.calibration.offset = offset_g;
  summary.calibration.field_norm = params.radius;
  summary.diagnostics.emplace_back("px4_fitness_G", fitness);
  summary.firmware = firmware;
  return summary;
}

}  // namespace magbench
