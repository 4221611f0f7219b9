// ArduPilot CompassCalibrator, single precision, in the firmware's operation order (see ardupilot_fit.hpp
// for the sources and commits; "CC.cpp" below is CompassCalibrator.cpp @32c5e6b, "matrix_alg" is
// matrix_alg.cpp @6c082e8). Every float expression keeps the firmware's association, because the
// sample selection downstream depends on the last bit of the radius; this file is compiled with
// -ffp-contract=off so that no multiply-add is fused.
#include "magbench/solvers/ardupilot_fit.hpp"

#include <fmt/format.h>

#include <cfloat>
#include <cmath>
#include <cstdint>
#include <utility>

namespace magbench::ardupilot {
namespace {

constexpr float kPi = 3.141592653589793f;  // definitions.h redefines M_PI as this float
constexpr float kLmaDamping = 10.0f;       // run_sphere_fit / run_ellipsoid_fit: lma_damping

Vec3f add(const Vec3f& a, const Vec3f& b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
Vec3f sub(const Vec3f& a, const Vec3f& b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
// Vector3f::length() = norm(x, y, z) = sqrtf(sq(x) + (sq(y) + sq(z))) (AP_Math.h's variadic sq).
float length(const Vec3f& v) { return std::sqrt(v.x * v.x + (v.y * v.y + v.z * v.z)); }
// The soft-iron matrix [diag.x offdiag.x offdiag.y; offdiag.x diag.y offdiag.z; offdiag.y offdiag.z diag.z]
// times v, row by row as Matrix3f::operator*(Vector3f).
Vec3f softiron_times(const Params& q, const Vec3f& v) {
  const float dx = q.p[4], dy = q.p[5], dz = q.p[6], ox = q.p[7], oy = q.p[8], oz = q.p[9];
  return {dx * v.x + ox * v.y + oy * v.z, ox * v.x + dy * v.y + oz * v.z, oy * v.x + oz * v.y + dz * v.z};
}
// calc_residual(): radius - |S (sample + offset)|.
float residual(const Vec3f& sample, const Params& q) {
  return q.p[0] - length(softiron_times(q, add(sample, q.offset())));
}
bool is_equal(float a, float b) { return std::fabs(a - b) < FLT_EPSILON; }  // AP_Math is_equal(float)

// The partial derivatives of the residual (calc_sphere_jacob / calc_ellipsoid_jacob). With s = sample +
// offset and (A, B, C) = S s, d|S s|/d offset = S (A, B, C) / |S s|.
struct Jacobian {
  float offset[3], diag[3], offdiag[3];
};
Jacobian jacobian(const Vec3f& sample, const Params& q) {
  const float dx = q.p[4], dy = q.p[5], dz = q.p[6], ox = q.p[7], oy = q.p[8], oz = q.p[9];
  const Vec3f s = add(sample, q.offset());
  const float a = (dx * s.x) + (ox * s.y) + (oy * s.z);
  const float b = (ox * s.x) + (dy * s.y) + (oz * s.z);
  const float c = (oy * s.x) + (oz * s.y) + (dz * s.z);
  const float len = length(softiron_times(q, s));
  Jacobian j;
  j.offset[0] = -(((dx * a) + (ox * b) + (oy * c)) / len);
  j.offset[1] = -(((ox * a) + (dy * b) + (oz * c)) / len);
  j.offset[2] = -(((oy * a) + (oz * b) + (dz * c)) / len);
  j.diag[0] = -(s.x * a) / len;
  j.diag[1] = -(s.y * b) / len;
  j.diag[2] = -(s.z * c) / len;
  j.offdiag[0] = -((s.y * a) + (s.x * b)) / len;
  j.offdiag[1] = -((s.z * a) + (s.x * c)) / len;
  j.offdiag[2] = -((s.z * b) + (s.y * c)) / len;
  return j;
}

}  // namespace

std::uint16_t Random16::next() {
  // AP_Math.cpp get_random16(): the low 16 bits of (m_z << 16) + m_w.
  m_z_ = 36969u * (m_z_ & 0xFFFFu) + (m_z_ >> 16);
  m_w_ = 18000u * (m_w_ & 0xFFFFu) + (m_w_ >> 16);
  return static_cast<std::uint16_t>(((m_z_ << 16) + m_w_) & 0xFFFFu);
}

void CompassSample::set(const Vec3f& in) {
  // constrain_float(roundf(v * 8.0f), INT16_MIN, INT16_MAX), NaN going to the middle of the range (-0.5 -> 0).
  const auto fixed = [](float v) -> std::int16_t {
    const float r = std::round(v * 8.0f);
    if (std::isnan(r)) return 0;
    if (r < -32768.0f) return INT16_MIN;
    if (r > 32767.0f) return INT16_MAX;
    return static_cast<std::int16_t>(r);
  };
  x = fixed(in.x);
  y = fixed(in.y);
  z = fixed(in.z);
}

Vec3f CompassSample::get() const { return {x / 8.0f, y / 8.0f, z / 8.0f}; }

const char* status_name(Status status) {
  switch (status) {
    case Status::kRunningStepOne:
      return "running_step_one";
    case Status::kRunningStepTwo:
      return "running_step_two";
    case Status::kSuccess:
      return "success";
    case Status::kFailed:
      return "failed";
    case Status::kBadRadius:
      return "bad_radius";
  }
  return "?";
}

float min_sample_distance(float radius_mG) {
  // CC.cpp accept_sample(): faces = 2 N - 4, a = 4 pi / (3 faces) + pi / 3,
  // theta = 0.5 acos(cos a / (1 - cos a)), distance = r * 2 * sin(theta / 2).
  static const float theta = [] {
    const int faces = 2 * kNumSamples - 4;
    const float a = (4.0f * kPi / (3.0f * static_cast<float>(faces))) + kPi / 3.0f;
    return 0.5f * std::acos(std::cos(a) / (1.0f - std::cos(a)));
  }();
  return radius_mG * 2.0f * std::sin(theta / 2.0f);
}

Calibrator::Calibrator(const Settings& settings) : settings_(settings) {
  // start(): _attempt = 1, set_status(WAITING_TO_START) -> reset_state(), then RUNNING_STEP_ONE at once
  // (no start delay) -> initialize_fit().
  reset_state();
  status_ = Status::kRunningStepOne;
}

void Calibrator::reset_state() {
  collected_ = 0;
  thinned_ = 0;
  params_ = Params{};
  scale_factor_ = 0.0f;
  attempt_fit_steps_ = 0;
  initialize_fit();
}

void Calibrator::initialize_fit() {
  fitness_ = collected_ != 0 ? mean_squared_residuals(params_) : 1.0e30f;
  ellipsoid_lambda_ = 1.0f;
  sphere_lambda_ = 1.0f;
  initial_fitness_ = fitness_;
  fit_step_ = 0;
}

void Calibrator::fail(Status status, std::string reason) {
  // set_status(FAILED / BAD_RADIUS): with _retry, WAITING_TO_START (reset_state) and straight on to
  // RUNNING_STEP_ONE, _attempt++; the stream continues into the new attempt. No attempt limit at 32c5e6b.
  failures_.push_back(fmt::format("attempt {}: {}", attempt_, reason));
  if (settings_.retry) {
    reset_state();
    status_ = Status::kRunningStepOne;
    ++attempt_;
    return;
  }
  status_ = status;
}

void Calibrator::enter_step_two() {
  // set_status(RUNNING_STEP_TWO): only from RUNNING_STEP_ONE.
  if (status_ != Status::kRunningStepOne) return;
  thin_samples();
  initialize_fit();
  status_ = Status::kRunningStepTwo;
}

void Calibrator::feed(const Vec3f& sample, long source_index) {
  if (!running()) return;
  ++samples_read_;
  // new_sample(): stored only while the buffer has room and the sample is far enough from every stored one.
  if (collected_ < kNumSamples && accept_sample(sample)) {
    buffer_[collected_].set(sample);
    sources_[collected_] = source_index;
    ++collected_;
  }
  update();
}

void Calibrator::update() {
  // CC.cpp update(): one fit step per call once the buffer is full (fitting()).
  if (!(running() && collected_ == kNumSamples)) return;
  if (status_ == Status::kRunningStepOne) {
    if (fit_step_ >= kStepOneFitSteps) {
      if (is_equal(fitness_, initial_fitness_) || std::isnan(fitness_)) {
        fail(Status::kFailed, fmt::format("step one: the sphere fit did not improve on its start (mean squared "
                                          "residual {:g} mG^2): diverging",
                                          fitness_));
      }
      // As the firmware does, step two follows even after a retry restarted the attempt: thin_samples()
      // then runs on an empty buffer (its uint16_t loop wraps, see thin_samples).
      enter_step_two();
    } else {
      if (fit_step_ == 0) calc_initial_offset();
      run_sphere_fit();
      ++fit_step_;
      ++attempt_fit_steps_;
    }
  } else if (status_ == Status::kRunningStepTwo) {
    if (fit_step_ >= kStepTwoFitSteps) {
      if (std::string why = fit_rejection(); !why.empty()) {
        fail(Status::kFailed, "fit not acceptable: " + why);
      } else if (std::string bad = radius_rejection(); !bad.empty()) {
        fail(Status::kBadRadius, bad);
      } else {
        status_ = Status::kSuccess;  // no orientation check (calculate_orientation passes when not asked)
      }
    } else {
      if (fit_step_ < kStepTwoSphereSteps) {
        run_sphere_fit();
      } else {
        run_ellipsoid_fit();
      }
      ++fit_step_;
      ++attempt_fit_steps_;
    }
  }
}

bool Calibrator::accept_sample(const Vec3f& sample) const {
  const float min_distance = min_sample_distance(params_.radius());
  for (int i = 0; i < collected_; ++i) {
    if (length(sub(sample, buffer_[i].get())) < min_distance) return false;
  }
  return true;
}

void Calibrator::thin_samples() {
  thinned_ = 0;
  // Fisher-Yates shuffle, i from _samples_collected - 1 down to 1 in uint16_t: with an empty buffer the
  // start wraps to 65535 and the firmware swaps past its 300-slot buffer (undefined behaviour there); here
  // those draws are made and nothing outside the buffer exists. Slots that would be written are refilled
  // before they are read, so only the generator's state carries over.
  for (std::uint16_t i = static_cast<std::uint16_t>(collected_ - 1); i >= 1; --i) {
    const std::uint16_t j = static_cast<std::uint16_t>(random_.next() % (i + 1));
    if (i < collected_ && j < collected_) {
      std::swap(buffer_[i], buffer_[j]);
      std::swap(sources_[i], sources_[j]);
    }
  }
  // Then every sample is tested against the whole buffer, itself included: its zero distance to itself is
  // below the threshold, so each visited slot is dropped and refilled from the end, which leaves exactly
  // half of a full buffer (the shuffled last half, reversed) whenever the radius is positive.
  for (int i = 0; i < collected_; ++i) {
    if (!accept_sample(buffer_[i].get())) {
      buffer_[i] = buffer_[collected_ - 1];
      sources_[i] = sources_[collected_ - 1];
      --collected_;
      ++thinned_;
    }
  }
}

float Calibrator::mean_squared_residuals(const Params& params) const {
  if (collected_ == 0) return 1.0e30f;
  float sum = 0.0f;
  for (int i = 0; i < collected_; ++i) {
    const float r = residual(buffer_[i].get(), params);
    sum += r * r;
  }
  sum /= static_cast<float>(collected_);
  return sum;
}

void Calibrator::calc_initial_offset() {
  // The offset starts at minus the mean of the buffer: offset -= sample for each, then /= count.
  Vec3f offset;
  for (int k = 0; k < collected_; ++k) offset = sub(offset, buffer_[k].get());
  const float n = static_cast<float>(collected_);
  params_.p[1] = offset.x / n;
  params_.p[2] = offset.y / n;
  params_.p[3] = offset.z / n;
}

void Calibrator::run_sphere_fit() {
  // CC.cpp run_sphere_fit(): one Levenberg-Marquardt step on (radius, offset), trying lambda and lambda / 10.
  constexpr int n = kSphereParams;
  float fitness = fitness_;
  Params fit1 = params_, fit2 = params_;
  float jtj[n * n] = {}, jtj2[n * n] = {}, jtfi[n] = {};
  for (int k = 0; k < collected_; ++k) {
    const Vec3f sample = buffer_[k].get();
    const Jacobian jac = jacobian(sample, fit1);
    const float row[n] = {1.0f, jac.offset[0], jac.offset[1], jac.offset[2]};
    for (int i = 0; i < n; ++i) {
      for (int j = 0; j < n; ++j) {
        jtj[i * n + j] += row[i] * row[j];
        jtj2[i * n + j] += row[i] * row[j];
      }
      jtfi[i] += row[i] * residual(sample, fit1);
    }
  }
  for (int i = 0; i < n; ++i) {
    jtj[i * n + i] += sphere_lambda_;
    jtj2[i * n + i] += sphere_lambda_ / kLmaDamping;
  }
  if (!inverse4x4(jtj, jtj)) return;
  if (!inverse4x4(jtj2, jtj2)) return;
  for (int r = 0; r < n; ++r) {
    for (int c = 0; c < n; ++c) {
      fit1.p[r] -= jtfi[c] * jtj[r * n + c];
      fit2.p[r] -= jtfi[c] * jtj2[r * n + c];
    }
  }
  const float f1 = mean_squared_residuals(fit1), f2 = mean_squared_residuals(fit2);
  if (f1 > fitness_ && f2 > fitness_) {
    sphere_lambda_ *= kLmaDamping;
  } else if (f2 < fitness_ && f2 < f1) {
    sphere_lambda_ /= kLmaDamping;
    fit1 = fit2;
    fitness = f2;
  } else if (f1 < fitness_) {
    fitness = f1;
  }
  if (!std::isnan(fitness) && fitness < fitness_) {
    fitness_ = fitness;
    params_ = fit1;
  }
}

void Calibrator::run_ellipsoid_fit() {
  // CC.cpp run_ellipsoid_fit(): the same step on (offset, diag, offdiag); no NaN test on the new fitness.
  constexpr int n = kEllipsoidParams;
  float fitness = fitness_;
  Params fit1 = params_, fit2 = params_;
  float jtj[n * n] = {}, jtj2[n * n] = {}, jtfi[n] = {};
  for (int k = 0; k < collected_; ++k) {
    const Vec3f sample = buffer_[k].get();
    const Jacobian jac = jacobian(sample, fit1);
    const float row[n] = {jac.offset[0], jac.offset[1],  jac.offset[2],  jac.diag[0],   jac.diag[1],
                          jac.diag[2],   jac.offdiag[0], jac.offdiag[1], jac.offdiag[2]};
    for (int i = 0; i < n; ++i) {
      for (int j = 0; j < n; ++j) {
        jtj[i * n + j] += row[i] * row[j];
        jtj2[i * n + j] += row[i] * row[j];
      }
      jtfi[i] += row[i] * residual(sample, fit1);
    }
  }
  for (int i = 0; i < n; ++i) {
    jtj[i * n + i] += ellipsoid_lambda_;
    jtj2[i * n + i] += ellipsoid_lambda_ / kLmaDamping;
  }
  if (!inverse_lu(jtj, jtj, n)) return;
  if (!inverse_lu(jtj2, jtj2, n)) return;
  for (int r = 0; r < n; ++r) {
    for (int c = 0; c < n; ++c) {
      fit1.p[1 + r] -= jtfi[c] * jtj[r * n + c];
      fit2.p[1 + r] -= jtfi[c] * jtj2[r * n + c];
    }
  }
  const float f1 = mean_squared_residuals(fit1), f2 = mean_squared_residuals(fit2);
  if (f1 > fitness_ && f2 > fitness_) {
    ellipsoid_lambda_ *= kLmaDamping;
  } else if (f2 < fitness_ && f2 < f1) {
    ellipsoid_lambda_ /= kLmaDamping;
    fit1 = fit2;
    fitness = f2;
  } else if (f1 < fitness_) {
    fitness = f1;
  }
  if (fitness < fitness_) {
    fitness_ = fitness;
    params_ = fit1;
  }
}

std::string Calibrator::fit_rejection() const {
  // CC.cpp fit_acceptable(), check by check, naming the first that fails.
  const Params& q = params_;
  const float offset_max = static_cast<float>(settings_.offset_max_mG);
  if (std::isnan(fitness_)) return "the fitness is NaN";
  if (!(q.radius() > 150 && q.radius() < 950)) {
    return fmt::format("radius {:.1f} mG outside (150, 950) mG, Earth's field range", q.radius());
  }
  for (int i = 0; i < 3; ++i) {
    if (!(std::fabs(q.p[1 + i]) < offset_max)) {
      return fmt::format("offset {} = {:.1f} mG reaches COMPASS_OFFS_MAX {} mG", "xyz"[i], q.p[1 + i],
                         settings_.offset_max_mG);
    }
  }
  for (int i = 0; i < 3; ++i) {
    if (!(q.p[4 + i] > 0.2f && q.p[4 + i] < 5.0f))
      return fmt::format("diagonal {} = {:.4g} outside (0.2, 5)", "xyz"[i], q.p[4 + i]);
  }
  for (int i = 0; i < 3; ++i) {
    if (!(std::fabs(q.p[7 + i]) < 1.0f)) return fmt::format("off-diagonal {} = {:.4g} reaches 1", "xyz"[i], q.p[7 + i]);
  }
  if (!(fitness_ <= settings_.fitness_mG * settings_.fitness_mG)) {
    return fmt::format("fitness {:.3g} mG above COMPASS_CAL_FIT {:g} mG", std::sqrt(fitness_), settings_.fitness_mG);
  }
  return {};
}

std::string Calibrator::radius_rejection() {
  // fix_radius() of later firmware (CompassCalibrator.cpp, master): scale = WMM intensity / radius, refused
  // beyond COMPASS_MAX_SCALE_FACTOR either way. Off unless an expected radius is given (no GPS fix: scale 0).
  if (!settings_.expected_radius_mG) {
    scale_factor_ = 0.0f;
    return {};
  }
  const float expected = *settings_.expected_radius_mG;
  const float correction = expected / params_.radius();
  if (correction > kMaxScaleFactor || correction < (1.0 / kMaxScaleFactor)) {
    return fmt::format("bad radius {:.0f} mG, expected {:.0f} mG (scale correction beyond {:g})", params_.radius(),
                       expected, kMaxScaleFactor);
  }
  scale_factor_ = correction;
  return {};
}

}  // namespace magbench::ardupilot
