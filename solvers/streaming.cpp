#include "magbench/solvers/streaming.hpp"

#include <fmt/format.h>

#include <Eigen/LU>
#include <algorithm>
#include <cmath>

#include "magbench/solvers/buffer.hpp"

namespace magbench {
namespace {

// Exponents of the streamed sums, in the order StreamingMoments::add writes them.
template <int Dim>
const std::array<std::array<int, 3>, StreamingMoments<Dim>::kSums>& sum_exponents() {
  static const auto table = [] {
    std::array<std::array<int, 3>, StreamingMoments<Dim>::kSums> t{};
    if constexpr (Dim == 3) {
      t = {{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {2, 0, 0}, {1, 1, 0}, {1, 0, 1}, {0, 2, 0}, {0, 1, 1}, {0, 0, 2},
            {3, 0, 0}, {2, 1, 0}, {2, 0, 1}, {1, 2, 0}, {1, 1, 1}, {1, 0, 2}, {0, 3, 0}, {0, 2, 1}, {0, 1, 2},
            {0, 0, 3}, {4, 0, 0}, {3, 1, 0}, {3, 0, 1}, {2, 2, 0}, {2, 1, 1}, {2, 0, 2}, {1, 3, 0}, {1, 2, 1},
            {1, 1, 2}, {1, 0, 3}, {0, 4, 0}, {0, 3, 1}, {0, 2, 2}, {0, 1, 3}, {0, 0, 4}}};
    } else {
      t = {{{1, 0, 0},
            {0, 1, 0},
            {2, 0, 0},
            {1, 1, 0},
            {0, 2, 0},
            {3, 0, 0},
            {2, 1, 0},
            {1, 2, 0},
            {0, 3, 0},
            {4, 0, 0},
            {3, 1, 0},
            {2, 2, 0},
            {1, 3, 0},
            {0, 4, 0}}};
    }
    return t;
  }();
  return table;
}

std::size_t sum_index(const std::array<int, 3>& e) { return static_cast<std::size_t>(25 * e[0] + 5 * e[1] + e[2]); }

}  // namespace

template <int Dim>
StreamingMoments<Dim>::StreamingMoments(double half_life_samples) {
  if (half_life_samples > 0.0) {
    half_life_ = half_life_samples;
    growth_ = std::exp2(1.0 / half_life_samples);  // 1 / lambda, lambda = 2^(-1/h)
  }
}

template <int Dim>
Moments<Dim> StreamingMoments<Dim>::raw() const {
  Moments<Dim> m;
  m.centre = shift_;
  m.scale = 1.0;
  // Relative to the newest sample's weight (weight_ / growth_): without forgetting every weight is 1.
  const double newest = growth_ == 1.0 ? 1.0 : weight_ / growth_;
  m.count = count_ / newest;
  m.sums[0] = m.count;
  const auto& exps = sum_exponents<Dim>();
  for (int k = 0; k < kSums; ++k)
    m.sums[sum_index(exps[static_cast<std::size_t>(k)])] = sums_[static_cast<std::size_t>(k)] / newest;
  return m;
}

template <int Dim>
void StreamingMoments<Dim>::renormalise() {
  Moments<Dim> m = raw();
  Vector<Dim> mean;
  for (int j = 0; j < Dim; ++j) mean(j) = m.sums[static_cast<std::size_t>(j == 0 ? 25 : j == 1 ? 5 : 1)] / m.count;
  m = recentred<Dim>(m, Vector<Dim>(shift_ + mean), 1.0);
  shift_ = m.centre;
  const auto& exps = sum_exponents<Dim>();
  for (int k = 0; k < kSums; ++k)
    sums_[static_cast<std::size_t>(k)] = m.sums[sum_index(exps[static_cast<std::size_t>(k)])];
  count_ = m.count;
  weight_ = growth_;  // the newest sample weighs 1 after the division in raw(); the next one 1 / lambda
}

template <int Dim>
bool StreamingMoments<Dim>::normalised(Moments<Dim>& moments) const {
  if (samples_ == 0) return false;
  return normalise_raw_moments<Dim>(raw(), moments);
}

template <int Dim>
std::string StreamingCalibrator<Dim>::refusal(const Solver& solver, const SolverOptions& options) {
  if (solver.working_units() != nullptr) {
    return fmt::format("method '{}' emulates a firmware's batch calibration, which does not stream", solver.name());
  }
  try {
    const OptionValues values =
        OptionValues::parse(solver.accepted_option_specs(), options.method_options, solver.name());
    const EmbeddedSettings embedded = embedded_settings(values, options.method_options);
    if (embedded.buffer_samples > 0 || embedded.precision != Precision::kDouble) {
      return "the embedded options (buffer, precision=float) emulate a firmware's batch; they do not apply to moments "
             "updated per sample";
    }
    if (std::string reason = solver.streaming_refusal(values); !reason.empty()) return reason;
  } catch (const InputError& e) {
    return e.what();
  }
  return {};
}

template <int Dim>
StreamingCalibrator<Dim>::StreamingCalibrator(const Solver& solver, SolverOptions options, double half_life_samples)
    : solver_(solver), options_(std::move(options)), moments_(half_life_samples) {
  if (std::string reason = refusal(solver_, options_); !reason.empty()) throw InputError(reason);
}

template <int Dim>
SolverSummary<Dim> StreamingCalibrator<Dim>::current() const {
  Moments<Dim> moments;
  if (!moments_.normalised(moments)) {
    SolverSummary<Dim> summary;
    summary.samples = static_cast<int>(moments_.samples());
    summary.message = moments_.samples() == 0 ? "no samples yet" : "all samples are the same point";
    return summary;
  }
  return solver_.solve_moments(moments, moments_.samples(), options_);
}

template <int Dim>
OffsetRampFilter<Dim>::OffsetRampFilter(double memory_samples) : memory_(memory_samples) {}

template <int Dim>
void OffsetRampFilter<Dim>::set_shape(const Calibration<Dim>& calibration, long long samples_seen) {
  shape_ = calibration;
  gain_ = std::pow(std::abs(calibration.compensation_matrix.determinant()), 1.0 / Dim);
  if (started_ && static_cast<double>(samples_seen) >= 2.0 * memory_) return;
  started_ = true;
  state_.setZero();
  state_.template head<Dim>() = calibration.offset;
  // The solve's offset to about 1 % of the field; the rate unknown to about that per memory length.
  const double offset_sd = 0.01 * calibration.field_norm / gain_;
  covariance_.setZero();
  covariance_.template topLeftCorner<Dim, Dim>().diagonal().setConstant(offset_sd * offset_sd);
  covariance_.template bottomRightCorner<Dim, Dim>().diagonal().setConstant(std::pow(offset_sd / memory_, 2));
  innovation_variance_ = std::pow(1e-3 * calibration.field_norm, 2);
  innovation_weight_ = 1.0;
}

template <int Dim>
void OffsetRampFilter<Dim>::update(const Vector<Dim>& sample) {
  if (!started_) return;
  // Process noise from the innovation variance R (field units) and the memory M: a random walk of the
  // offset with steady-state memory about M samples per axis (each sample sees one direction of Dim), and an
  // integrated random walk of the rate with memory about M too (q ~ R / M^2 and R / M^4; docs/online.md).
  const double r_raw = Dim * innovation_variance_ / (gain_ * gain_);
  const double q_offset = r_raw / (memory_ * memory_);
  const double q_rate = r_raw / (memory_ * memory_ * memory_ * memory_);
  // Predict: o += v; P = F P F^T + Q with F = [I I; 0 I].
  state_.template head<Dim>() += state_.template tail<Dim>();
  const Matrix<Dim> oo = covariance_.template topLeftCorner<Dim, Dim>(),
                    ov = covariance_.template topRightCorner<Dim, Dim>(),
                    vv = covariance_.template bottomRightCorner<Dim, Dim>();
  covariance_.template topLeftCorner<Dim, Dim>() = oo + ov + ov.transpose() + vv;
  covariance_.template topRightCorner<Dim, Dim>() = ov + vv;
  covariance_.template bottomLeftCorner<Dim, Dim>() = (ov + vv).transpose();
  covariance_.template topLeftCorner<Dim, Dim>().diagonal().array() += q_offset;
  covariance_.template bottomRightCorner<Dim, Dim>().diagonal().array() += q_rate;
  // Correct with h(o) = |W (y - o)|, dh/do = -(W^T r)^T / |r|.
  const Matrix<Dim>& w = shape_.compensation_matrix;
  const Vector<Dim> r = w * (sample - state_.template head<Dim>());
  const double magnitude = r.norm();
  if (!(magnitude > 0.0)) return;
  const Vector<Dim> h = -(w.transpose() * r) / magnitude;
  const double innovation = shape_.field_norm - magnitude;
  const State ph = covariance_.template leftCols<Dim>() * h;
  const double s = h.dot(ph.template head<Dim>()) + innovation_variance_;
  const State k = ph / s;
  state_ += k * innovation;
  covariance_ -= k * ph.transpose();
  covariance_ = (0.5 * (covariance_ + covariance_.transpose())).eval();
  // R: a running mean of the squared innovations over about the memory.
  innovation_weight_ = std::min(innovation_weight_ + 1.0, memory_);
  innovation_variance_ += (innovation * innovation - innovation_variance_) / innovation_weight_;
}

template <int Dim>
Calibration<Dim> OffsetRampFilter<Dim>::calibration() const {
  Calibration<Dim> c = shape_;
  c.offset = state_.template head<Dim>();
  return c;
}

template class StreamingMoments<2>;
template class StreamingMoments<3>;
template class StreamingCalibrator<2>;
template class StreamingCalibrator<3>;
template class OffsetRampFilter<2>;
template class OffsetRampFilter<3>;

}  // namespace magbench
