// ArduPilot's onboard compass calibrator (CompassCalibrator), reimplemented to run as the vehicle runs it:
// one sample at a time, in single precision, with the firmware's sample buffer, its pseudo-random
// thinning and its state machine. Written from, and cited to:
//   libraries/AP_Compass/CompassCalibrator.cpp @32c5e6bcedd5399a173da48a166bb52753ecb969
//   libraries/AP_Compass/CompassCalibrator.h   @015eed715961c0686bffa5c924a4600f50c8eead (not stored at
//       32c5e6b; this stored version declares the same start(retry, delay, offset_max, idx) interface)
//   libraries/AP_Math/matrix_alg.cpp           @6c082e829e7cacd2aa4aa87eb36f2e2cbd794a74 (inverse4x4, mat_inverseN)
//   libraries/AP_Math/AP_Math.cpp               get_random16 (seeds 1234 / 76542), AP_Math.h sq/norm,
//   libraries/AP_Math/definitions.h             M_PI as a float constant.
// docs/firmware-ardupilot.md describes the firmware step by step and what is reproduced.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace magbench::ardupilot {

inline constexpr int kNumSamples = 300;             // COMPASS_CAL_NUM_SAMPLES (CompassCalibrator.h)
inline constexpr int kSphereParams = 4;             // COMPASS_CAL_NUM_SPHERE_PARAMS: radius, offset
inline constexpr int kEllipsoidParams = 9;          // COMPASS_CAL_NUM_ELLIPSOID_PARAMS: offset, diag, offdiag
inline constexpr int kStepOneFitSteps = 10;         // update(): _fit_step >= 10 ends step one
inline constexpr int kStepTwoSphereSteps = 15;      // update(): sphere steps while _fit_step < 15
inline constexpr int kStepTwoFitSteps = 35;         // update(): _fit_step >= 35 ends step two
inline constexpr float kInitialRadius_mG = 200.0f;  // reset_state()
inline constexpr float kDefaultFitness_mG = 16.0f;  // COMPASS_CAL_FIT, the AP_Compass parameter's default
inline constexpr int kDefaultOffsetMax_mG = 1800;   // COMPASS_OFFS_MAX default (issue 13)
inline constexpr float kMaxScaleFactor = 1.5f;      // COMPASS_MAX_SCALE_FACTOR (later CompassCalibrator.h)

// The firmware's 16-bit generator (AP_Math get_random16): two multiply-with-carry halves, a fixed seed at
// boot. Only the calibrator draws from it here, as on a vehicle whose other users of it are idle.
class Random16 {
 public:
  std::uint16_t next();

 private:
  std::uint32_t m_z_ = 1234;
  std::uint32_t m_w_ = 76542;
};

struct Vec3f {
  float x = 0.0f, y = 0.0f, z = 0.0f;
};

// CompassSample: a buffered sample as int16 in eighths of a milligauss (COMPASS_CAL_SAMPLE_SCALE_TO_FIXED:
// round(8 v), clamped to the int16 range, NaN to 0; get() divides by 8).
struct CompassSample {
  std::int16_t x = 0, y = 0, z = 0;
  void set(const Vec3f& in);
  Vec3f get() const;
};

// matrix_alg.cpp's inverses, with its operation order (row-major n x n). Both may be called in place.
// False when the determinant is zero (|det| < FLT_EPSILON) or infinite (4x4), or any entry of the result is
// NaN or infinite (LU).
bool inverse4x4(const float* m, float* out);
bool inverse_lu(const float* a, float* out, int n);

// compass_cal_status_t, plus BAD_RADIUS of later firmware for the optional WMM radius check.
enum class Status { kRunningStepOne, kRunningStepTwo, kSuccess, kFailed, kBadRadius };
const char* status_name(Status status);

// param_t: radius, offset, diag, offdiag, laid out as the firmware's get_sphere_params() (radius, offset)
// and get_ellipsoid_params() (offset, diag, offdiag) see them.
struct Params {
  float p[10] = {kInitialRadius_mG, 0, 0, 0, 1, 1, 1, 0, 0, 0};
  float& radius() { return p[0]; }
  float radius() const { return p[0]; }
  Vec3f offset() const { return {p[1], p[2], p[3]}; }
  Vec3f diag() const { return {p[4], p[5], p[6]}; }
  Vec3f offdiag() const { return {p[7], p[8], p[9]}; }
};

struct Settings {
  float fitness_mG = kDefaultFitness_mG;               // COMPASS_CAL_FIT: the RMS residual a fit must reach
  std::uint16_t offset_max_mG = kDefaultOffsetMax_mG;  // COMPASS_OFFS_MAX (AP_Int16, passed as uint16_t)
  bool retry = true;                                   // start(retry, ...): restart on failure, as the GCSs ask
  std::optional<float> expected_radius_mG;             // WMM field for later firmware's fix_radius(), when asked
};

// One calibration as CompassCalibrator::start(retry, delay 0, offset_max) leaves it; feed() is
// new_sample() followed by one update(), the vehicle's order when the main loop runs once per sample.
class Calibrator {
 public:
  explicit Calibrator(const Settings& settings);

  // One sample (milligauss, as the compass backend hands it over) and its index in the stream.
  void feed(const Vec3f& sample, long source_index);
  bool running() const { return status_ == Status::kRunningStepOne || status_ == Status::kRunningStepTwo; }

  Status status() const { return status_; }
  const Params& params() const { return params_; }
  float scale_factor() const { return scale_factor_; }
  float mean_squared_residual() const { return fitness_; }  // _fitness; get_fitness() is its square root
  int samples_collected() const { return collected_; }
  int samples_thinned() const { return thinned_; }
  int attempt() const { return attempt_; }
  int fit_steps() const { return fit_step_; }
  int attempt_fit_steps() const { return attempt_fit_steps_; }  // LM steps run in the current attempt
  long samples_read() const { return samples_read_; }
  // The stream index of each buffered sample, in buffer order (slots 0 .. samples_collected - 1).
  std::vector<long> buffer_sources() const { return std::vector<long>(sources_, sources_ + collected_); }
  // Why each failed attempt failed, in order (with retry every failure restarts and is listed here).
  const std::vector<std::string>& failures() const { return failures_; }

 private:
  void reset_state();
  void initialize_fit();
  void fail(Status status, std::string reason);
  void enter_step_two();
  void update();
  bool accept_sample(const Vec3f& sample) const;
  void thin_samples();
  float mean_squared_residuals(const Params& params) const;
  void calc_initial_offset();
  void run_sphere_fit();
  void run_ellipsoid_fit();
  std::string fit_rejection() const;  // empty when fit_acceptable() passes, else the first check failed
  std::string radius_rejection();     // fix_radius(): empty when accepted (sets the scale factor)

  Settings settings_;
  Random16 random_;
  Status status_ = Status::kRunningStepOne;
  Params params_;
  float scale_factor_ = 0.0f;
  float fitness_ = 1.0e30f;
  float initial_fitness_ = 1.0e30f;
  float sphere_lambda_ = 1.0f;
  float ellipsoid_lambda_ = 1.0f;
  int fit_step_ = 0;
  int attempt_fit_steps_ = 0;
  int collected_ = 0;
  int thinned_ = 0;
  int attempt_ = 1;
  long samples_read_ = 0;
  CompassSample buffer_[kNumSamples];
  long sources_[kNumSamples] = {};
  std::vector<std::string> failures_;
};

// accept_sample()'s separation: the chord 2 r sin(theta / 2) between neighbours when kNumSamples points
// are packed on a sphere of radius r (theta from the triangulated-polyhedron formula, in float).
float min_sample_distance(float radius_mG);

}  // namespace magbench::ardupilot
