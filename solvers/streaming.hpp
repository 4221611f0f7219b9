// Online calibration (docs/online.md): the moments of degree <= 4 that the linear solvers read, updated per
// sample in O(1) time and fixed memory with an exponential forgetting factor, and solved whenever a
// calibration is wanted; and a Kalman filter on the offset with a ramp state, which follows a moving offset
// without the lag that forgetting has.
//
// StreamingMoments sums the monomials about the first sample in raw units, as normalised_moments does before
// it normalises, so that without forgetting its moments are those of the batch (to round-off: the batch adds
// the same terms in its fixed chunked order), and a solver's answer on them the batch answer
// (Solver::solve_moments). With a half-life h the weight of a sample k samples old is
// lambda^k, lambda = 2^(-1/h): stored as a weight growing by 1/lambda per new sample (one multiply per
// sample, not one per accumulator), renormalised before it leaves double's range.
#pragma once

#include <array>
#include <string>

#include "magbench/solvers/solver.hpp"

namespace magbench {

template <int Dim>
class StreamingMoments {
 public:
  // Monomials x^a y^b z^c with 0 < a + b + c <= 4: 34 in 3-D, 14 in 2-D (the count is kept apart).
  static constexpr int kSums = Dim == 3 ? 34 : 14;

  // half_life_samples <= 0: no forgetting (every sample weighs 1, as in the batch).
  explicit StreamingMoments(double half_life_samples = 0.0);

  // O(1): the sample's monomials, weighted, into the sums. The sample must be finite.
  void add(const Vector<Dim>& sample) {
    if (samples_ == 0) shift_ = sample;
    const Vector<Dim> d = sample - shift_;
    const double w = weight_;
    if constexpr (Dim == 3) {
      const double x = d(0), y = d(1), z = d(2);
      const double xx = x * x, yy = y * y, zz = z * z, xy = x * y, xz = x * z, yz = y * z;
      // The terms of accumulate_moments' kernel (solvers/moment_pass.hpp), added sequentially.
      const double m[kSums] = {x,       y,       z,       xx,      xy,      xz,      yy,      yz,      zz,
                               xx * x,  xx * y,  xx * z,  xy * y,  xy * z,  xz * z,  yy * y,  yy * z,  yz * z,
                               zz * z,  xx * xx, xx * xy, xx * xz, xx * yy, xx * yz, xx * zz, xy * yy, xy * yz,
                               xy * zz, xz * zz, yy * yy, yy * yz, yy * zz, yz * zz, zz * zz};
      for (int k = 0; k < kSums; ++k) sums_[static_cast<std::size_t>(k)] += w * m[k];
    } else {
      const double x = d(0), y = d(1);
      const double xx = x * x, xy = x * y, yy = y * y;
      const double m[kSums] = {x,      y,      xx,      xy,      yy,      xx * x,  xx * y,
                               xy * y, yy * y, xx * xx, xx * xy, xx * yy, xy * yy, yy * yy};
      for (int k = 0; k < kSums; ++k) sums_[static_cast<std::size_t>(k)] += w * m[k];
    }
    count_ += w;
    ++samples_;
    if (growth_ != 1.0) {
      weight_ *= growth_;
      if (weight_ > kRenormaliseAt) renormalise();
    }
  }

  // The normalised moments of what was added (weighted), as normalised_moments gives them. False when
  // nothing was added or the weighted spread is zero.
  bool normalised(Moments<Dim>& moments) const;

  long long samples() const { return samples_; }
  // Sum of the weights, relative to the newest sample's: the effective number of samples.
  double effective_samples() const { return count_ / (weight_ / (growth_ == 1.0 ? 1.0 : growth_)); }
  double half_life() const { return half_life_; }

 private:
  static constexpr double kRenormaliseAt = 1e64;
  // Divides every sum by the current weight and moves the origin to the weighted mean (the old origin, the
  // first sample, may be far behind an offset that has drifted).
  void renormalise();
  Moments<Dim> raw() const;

  std::array<double, kSums> sums_{};
  Vector<Dim> shift_ = Vector<Dim>::Zero();
  double count_ = 0.0;
  double weight_ = 1.0;  // of the next sample
  double growth_ = 1.0;  // 1 / lambda
  double half_life_ = 0.0;
  long long samples_ = 0;
};

// A solver run on streaming moments: update() per sample, current() the calibration of what it has seen.
template <int Dim>
class StreamingCalibrator {
 public:
  // Why `solver` cannot stream with these options (its streaming_refusal, an option it does not accept, an
  // embedded option); empty when it can.
  static std::string refusal(const Solver& solver, const SolverOptions& options);

  // Throws InputError with refusal()'s reason when the solver cannot stream.
  StreamingCalibrator(const Solver& solver, SolverOptions options, double half_life_samples = 0.0);

  void update(const Vector<Dim>& sample) { moments_.add(sample); }
  // Solves the current moments: Solver::solve_moments, the batch answer when nothing is forgotten.
  SolverSummary<Dim> current() const;
  const StreamingMoments<Dim>& moments() const { return moments_; }

 private:
  const Solver& solver_;
  SolverOptions options_;
  StreamingMoments<Dim> moments_;
};

// The ramp Kalman filter ("--drift ramp", docs/online.md): state [offset; offset per sample], an integrated
// random walk (the rate of drift itself wanders), observed through each sample's corrected magnitude
// |W (y - o)| = field with W and the field of the latest streaming solve (the shape does not drift). An
// extended Kalman filter: one scalar update per sample, O(Dim^2) work, no matrix inverse.
template <int Dim>
class OffsetRampFilter {
 public:
  // memory_samples: the filter's time constant (its process noise is set from it and the measured
  // innovation variance so that its memory is comparable to a forgetting half-life of the same length).
  explicit OffsetRampFilter(double memory_samples);

  // A new shape from the streaming solve after `samples_seen` samples. Until two memories of samples have
  // been seen the filter restarts at the solve's offset with no drift rate (the first solves, on a sphere
  // barely covered, are far off, and a filter started there would trust them); from then on only W and
  // the field are taken.
  void set_shape(const Calibration<Dim>& calibration, long long samples_seen);
  // O(1): predict one sample ahead, then correct with the sample's magnitude.
  void update(const Vector<Dim>& sample);

  bool started() const { return started_; }
  // The current calibration: the last shape with the filter's offset.
  Calibration<Dim> calibration() const;
  Vector<Dim> drift_per_sample() const { return state_.template tail<Dim>(); }

 private:
  using State = Eigen::Matrix<double, 2 * Dim, 1>;
  using Covariance = Eigen::Matrix<double, 2 * Dim, 2 * Dim>;
  double memory_ = 1000.0;
  bool started_ = false;
  Calibration<Dim> shape_;
  State state_ = State::Zero();
  Covariance covariance_ = Covariance::Zero();
  double gain_ = 1.0;                 // |det W|^(1/Dim): field units per raw unit
  double innovation_variance_ = 0.0;  // running mean of the squared innovations (field units^2)
  double innovation_weight_ = 0.0;
};

}  // namespace magbench
