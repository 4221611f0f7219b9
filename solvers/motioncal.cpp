// Reimplemented from PaulStoffregen/MotionCal @c24740cd8f8a2ccd5f8aa06be8965ff52b7ee920: rawdata.c (raw_data,
// add_magcal_data, choose_discard_magcal), quality.c (sphere_region, quality_surface_gap_error), visualize.c
// (display_callback's loop over the buffer), serialdata.c (ascii_parse's int16 store). See motioncal.hpp.
#include "magbench/solvers/motioncal.hpp"

#include <fmt/format.h>

#include <climits>
#include <cmath>
#include <limits>
#include <numbers>

namespace magbench {
namespace motioncal {
namespace {

std::uint64_t distance_squared(const std::array<std::int16_t, 3>& a, const std::array<std::int16_t, 3>& b) {
  // choose_discard_magcal: int32 differences, their squares summed as 64-bit
  std::uint64_t d = 0;
  for (int k = 0; k < 3; k++) {
    const std::int32_t dk = static_cast<std::int32_t>(a[k]) - static_cast<std::int32_t>(b[k]);
    d += static_cast<std::uint64_t>(static_cast<std::int64_t>(dk) * static_cast<std::int64_t>(dk));
  }
  return d;
}

// C's float-to-int conversion of floorf's result as x86-64 does it (cvttss2si): NaN gives INT_MIN.
int float_to_int(float value) { return std::isnan(value) ? INT_MIN : static_cast<int>(value); }

// sphere_region (quality.c): which of 100 equal-area regions the point falls in.
int sphere_region(float x, float y, float z) {
  constexpr double pi = std::numbers::pi;
  const float longitude = std::atan2(y, x) + static_cast<float>(pi);
  const float latitude = static_cast<float>(pi / 2.0) - std::atan2(std::sqrt(x * x + y * y), z);
  int region;
  if (latitude > 1.37046F) {
    region = 0;
  } else if (latitude < -1.37046F) {
    region = 99;
  } else if (latitude > 0.74776F || latitude < -0.74776F) {
    region = float_to_int(std::floor(longitude * static_cast<float>(15.0 / (pi * 2.0))));
    if (region < 0)
      region = 0;
    else if (region > 14)
      region = 14;
    region += latitude > 0.0 ? 1 : 84;
  } else {
    region = float_to_int(std::floor(longitude * static_cast<float>(34.0 / (pi * 2.0))));
    if (region < 0)
      region = 0;
    else if (region > 33)
      region = 33;
    region += latitude >= 0.0 ? 16 : 50;
  }
  return region;
}

int slot_region(const MagCalibration& cal, int slot) {
  const auto& raw = cal.BpFast[static_cast<std::size_t>(slot)];
  const std::array<float, 3> p = apply_calibration(cal, raw[0], raw[1], raw[2]);
  return sphere_region(p[0], p[1], p[2]);
}

float gap_error_of(const int (&spheredist)[100]) {
  float error = 0.0F;
  for (const int num : spheredist) {
    if (num == 0)
      error += 1.0F;
    else if (num == 1)
      error += 0.2F;
    else if (num == 2)
      error += 0.01F;
  }
  return error;
}

}  // namespace

std::int16_t to_counts(double microtesla, CountRounding rounding, bool* wrapped) {
  // the sender: float reading times 10 (float), to int (truncated; C++ rounding when asked), printed in decimal
  const float scaled = static_cast<float>(microtesla) * 10.0F;
  const float whole = rounding == CountRounding::kTruncate ? std::trunc(scaled) : std::nearbyint(scaled);
  // beyond int's range the sketch's conversion is undefined: saturated here (such readings wrap anyway)
  const std::int64_t value = whole >= 2147483647.0F    ? INT_MAX
                             : whole <= -2147483648.0F ? INT_MIN
                                                       : static_cast<std::int64_t>(whole);
  if (wrapped != nullptr) *wrapped = value < INT16_MIN || value > INT16_MAX;
  // ascii_parse stores the int into an int16_t: modulo 2^16
  return static_cast<std::int16_t>(static_cast<std::uint16_t>(static_cast<std::uint64_t>(value) & 0xFFFFU));
}

GlibcRandom::GlibcRandom() {
  // srandom_r(1): r[0] = 1, r[i] = 16807 r[i-1] mod (2^31 - 1) by Schrage's method, r[31..33] = r[0..2];
  // then r[i] = r[i-3] + r[i-31] (mod 2^32), the first 310 discarded.
  std::int32_t word = 1;
  state_[0] = 1;
  for (int i = 1; i < 31; i++) {
    const std::int32_t hi = word / 127773, lo = word % 127773;
    word = 16807 * lo - 2836 * hi;
    if (word < 0) word += 2147483647;
    state_[i] = static_cast<std::uint32_t>(word);
  }
  for (int i = 31; i < 34; i++) state_[i] = state_[i - 31];
  index_ = 34;
  for (int i = 0; i < 310; i++) next();
}

std::int32_t GlibcRandom::next() {
  // r[i] into the ring slot of r[i-34]; r[i-3] and r[i-31] are at i+31 and i+3 modulo 34
  const int slot = index_ % 34;
  const std::uint32_t value = state_[(index_ + 31) % 34] + state_[(index_ + 3) % 34];
  state_[slot] = value;
  index_ = 34 + (slot + 1) % 34;  // only i modulo 34 matters
  return static_cast<std::int32_t>(value >> 1);
}

float surface_gap_error(const MagCalibration& cal) {
  int spheredist[100] = {};
  for (int i = 0; i < cal.capacity(); i++) {
    if (cal.valid[static_cast<std::size_t>(i)]) spheredist[slot_region(cal, i)]++;
  }
  return gap_error_of(spheredist);
}

Stream::Stream(const StreamOptions& options)
    : options_(options),
      cal_(options.capacity),
      sources_(static_cast<std::size_t>(options.capacity), -1),
      regions_(static_cast<std::size_t>(options.capacity), -1) {
  reset(cal_);
}

void Stream::recount_regions() {
  for (int& n : spheredist_) n = 0;
  for (int i = 0; i < filled_; i++) {
    regions_[static_cast<std::size_t>(i)] = slot_region(cal_, i);
    spheredist_[regions_[static_cast<std::size_t>(i)]]++;
  }
}

void Stream::build_row_minima() {
  const int n = options_.capacity;
  row_minimum_.assign(static_cast<std::size_t>(n), std::numeric_limits<std::uint64_t>::max());
  for (int i = 0; i < n; i++) rescan_row(i);
}

void Stream::rescan_row(int i) {
  std::uint64_t best = std::numeric_limits<std::uint64_t>::max();
  const auto& p = cal_.BpFast[static_cast<std::size_t>(i)];
  for (int j = i + 1; j < options_.capacity; j++) {
    const std::uint64_t d = distance_squared(p, cal_.BpFast[static_cast<std::size_t>(j)]);
    if (d < best) best = d;
  }
  row_minimum_[static_cast<std::size_t>(i)] = best;
}

// The closest pair by the GUI's scan order (i < j, rows then columns), one random() per new minimum found,
// keeping i or j by its low bit. Rows whose smallest distance is not below the running minimum hold no new
// minimum (and draw nothing), so they are skipped: the same slot and the same draws as the full scan.
int Stream::closest_pair_slot() {
  std::uint64_t minsum = std::numeric_limits<std::uint64_t>::max();
  int minindex = 0;
  const int n = options_.capacity;
  for (int i = 0; i < n; i++) {
    if (!(row_minimum_[static_cast<std::size_t>(i)] < minsum)) continue;
    const auto& p = cal_.BpFast[static_cast<std::size_t>(i)];
    for (int j = i + 1; j < n; j++) {
      const std::uint64_t d = distance_squared(p, cal_.BpFast[static_cast<std::size_t>(j)]);
      if (d < minsum) {
        minsum = d;
        minindex = (random_.next() & 1) ? i : j;
      }
    }
  }
  return minindex;
}

int Stream::choose_discard() {
  float gaps = gaps_;
  if (gaps < 25.0F) {
    // "occasionally look for points farthest from average field strength", more often as coverage improves
    if (gaps < 1.0F) gaps = 1.0F;
    if (++runcount_ > static_cast<int>(gaps * 10.0F)) {
      int j = options_.capacity;
      float errormax = 0.0F;
      for (int i = 0; i < options_.capacity; i++) {
        const auto& raw = cal_.BpFast[static_cast<std::size_t>(i)];
        const std::array<float, 3> p = apply_calibration(cal_, raw[0], raw[1], raw[2]);
        const float field = std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
        const float error = std::fabs(field - cal_.B);
        if (error > errormax) {
          errormax = error;
          j = i;
        }
      }
      runcount_ = 0;
      if (j < options_.capacity) {
        worst_fit_++;
        return j;
      }
    }
  } else {
    runcount_ = 0;
  }
  closest_pair_++;
  return closest_pair_slot();
}

void Stream::add(const std::int16_t counts[3], Eigen::Index source) {
  const int n = options_.capacity;
  // add_magcal_data: the first empty slot, else the one choose_discard_magcal gives up
  int slot = filled_ < n ? filled_ : n;
  if (slot >= n) {
    if (row_minimum_.empty()) build_row_minima();
    slot = choose_discard();
    if (slot < 0 || slot >= n) slot = static_cast<int>(random_.next() % n);
  }
  const std::array<std::int16_t, 3> old = cal_.BpFast[static_cast<std::size_t>(slot)];
  const bool replacing = cal_.valid[static_cast<std::size_t>(slot)] != 0;
  cal_.BpFast[static_cast<std::size_t>(slot)] = {counts[0], counts[1], counts[2]};
  cal_.valid[static_cast<std::size_t>(slot)] = 1;
  sources_[static_cast<std::size_t>(slot)] = source;
  if (replacing) {
    spheredist_[regions_[static_cast<std::size_t>(slot)]]--;
    if (!row_minimum_.empty()) {
      const auto& now = cal_.BpFast[static_cast<std::size_t>(slot)];
      for (int i = 0; i < slot; i++) {
        const auto& p = cal_.BpFast[static_cast<std::size_t>(i)];
        const std::uint64_t before = distance_squared(p, old), after = distance_squared(p, now);
        std::uint64_t& best = row_minimum_[static_cast<std::size_t>(i)];
        if (after < best)
          best = after;
        else if (before == best && after > before)
          rescan_row(i);
      }
      rescan_row(slot);
    }
  } else {
    filled_++;
  }
  regions_[static_cast<std::size_t>(slot)] = slot_region(cal_, slot);
  spheredist_[regions_[static_cast<std::size_t>(slot)]]++;

  // raw_data: MagCal_Run, which fits only at every 20th reading
  if (++waitcount_ >= kRunEvery) {
    waitcount_ = 0;
    const RunOutcome outcome = run_calibration(cal_, options_.forced_solver);
    if (outcome.solver != 0) {
      runs_++;
      last_solver_ = outcome.solver;
      last_trial_field_ = cal_.trB;
    }
    if (outcome.accepted) {
      accepted_++;
      accepted_count_ = filled_;
      recount_regions();  // every point is drawn through the new calibration
    }
  }
  // the redraw (display_callback) between readings: its gap error is what the next discard reads
  if (++readings_ % options_.display_every == 0) gaps_ = gap_error_of(spheredist_);
}

}  // namespace motioncal

namespace {

int forced_solver_of(const std::optional<FitKind>& kind) {
  if (!kind) return 0;
  switch (*kind) {
    case FitKind::kOffsetOnly:
      return 4;
    case FitKind::kDiagonal:
      return 7;
    case FitKind::kFull:
      return 10;
  }
  return 0;
}

std::string solver_word(int solver) { return solver == 0 ? "none" : fmt::format("{}-element", solver); }

int minimum_for(int solver) {
  return solver == 4 ? motioncal::kMinimum4 : solver == 7 ? motioncal::kMinimum7 : motioncal::kMinimum10;
}

}  // namespace

std::vector<Eigen::Index> motioncal_buffer(const Samples<3>& samples, int capacity) {
  if (capacity < 1 || capacity > INT16_MAX) {
    throw InputError(
        fmt::format("MotionCal's buffer holds 1 .. {} samples (its count is an int16), not {}", INT16_MAX, capacity));
  }
  if (!samples.allFinite()) throw InputError("MotionCal's buffer cannot take non-finite samples");
  motioncal::StreamOptions options;
  options.capacity = capacity;
  motioncal::Stream stream(options);
  for (Eigen::Index i = 0; i < samples.cols(); ++i) {
    std::int16_t counts[3];
    for (int k = 0; k < 3; k++) counts[k] = motioncal::to_counts(samples(k, i), motioncal::CountRounding::kTruncate);
    stream.add(counts, i);
  }
  std::vector<Eigen::Index> held;
  for (const Eigen::Index source : stream.slot_sources()) {
    if (source >= 0) held.push_back(source);
  }
  return held;
}

OptionTable<MotionCalOptions> MotionCalOptions::table() {
  using O = MotionCalOptions;
  OptionTable<O> table;
  table
      .choice("counts", &O::counts, {"truncate", "nearest"},
              "how a reading in uT becomes MotionCal's int16 count of 0.1 uT: truncate (the sender sketches' "
              "int(uT*10)) or nearest")
      .integer("display_every", &O::display_every, 1, 1e6,
               "readings between two redraws of the GUI; the buffer's replacement rule reads the coverage (gap "
               "error) of the last redraw");
  return table;
}

SolverSummary<3> MotionCalSolver::solve_spatial(const SolverInput<3>& input) const {
  motioncal::StreamOptions options;
  options.forced_solver = forced_solver_of(input.options.fit_kind);
  const MotionCalOptions typed = typed_options<MotionCalOptions>(input.values, input.options);
  options.display_every = typed.display_every;
  options.rounding = typed.counts == MotionCalOptions::Counts::kNearest ? motioncal::CountRounding::kNearest
                                                                        : motioncal::CountRounding::kTruncate;
  motioncal::Stream stream(options);
  int wrapped = 0;
  for (Eigen::Index i = 0; i < input.samples.cols(); ++i) {
    std::int16_t counts[3];
    bool any = false;
    for (int k = 0; k < 3; k++) {
      bool w = false;
      counts[k] = motioncal::to_counts(input.samples(k, i), options.rounding, &w);
      any = any || w;
    }
    wrapped += any ? 1 : 0;
    stream.add(counts, i);
  }
  const motioncal::MagCalibration& cal = stream.calibration();

  SolverSummary<3> summary;
  summary.iterations = stream.runs();
  FirmwareReport report{"motioncal", "uT", {}, {}, {}};
  Eigen::Vector3d v;
  Eigen::Matrix3d inv_w;
  for (int i = 0; i < 3; i++) {
    v(i) = cal.V[i];
    for (int j = 0; j < 3; j++) inv_w(i, j) = cal.invW[i][j];
  }
  const auto number = [](double x) { return Eigen::MatrixXd::Constant(1, 1, x); };
  report.values = {{"V", v},
                   {"invW", inv_w},
                   {"B", number(cal.B)},
                   {"fit_error", number(cal.FitError)},
                   {"fit_error_age", number(cal.FitErrorAge)}};
  report.counts = {{"samples_in_buffer", stream.filled()},
                   {"samples_fitted", cal.ValidMagCal ? stream.accepted_count() : 0},
                   {"samples_read", static_cast<long long>(input.samples.cols())},
                   {"calibration_runs", stream.runs()},
                   {"accepted_solutions", stream.accepted()},
                   {"replaced_worst_fit", stream.replacements_worst_fit()},
                   {"replaced_closest_pair", stream.replacements_closest_pair()},
                   {"wrapped_samples", wrapped}};
  const int solver = cal.ValidMagCal;
  std::string fallback = "none";
  if (options.forced_solver == 0 && solver != 0 && solver < 10) {
    fallback = stream.accepted_count() < motioncal::kMinimum10
                   ? fmt::format(
                         "{}: the buffer held {} samples at the accepted run, fewer than the {} of the 10-element "
                         "fit (MINMEASUREMENTS10CAL)",
                         solver_word(solver), stream.accepted_count(), motioncal::kMinimum10)
                   : fmt::format("{}: every 10-element trial was rejected by the fit-error rules", solver_word(solver));
  }
  report.words = {{"solver", solver_word(solver)},
                  {"choice", options.forced_solver == 0
                                 ? std::string("automatic")
                                 : fmt::format("forced by --fit {}", fit_kind_name(*input.options.fit_kind))},
                  {"fallback", fallback}};

  if (solver == 0) {
    summary.status = SolverStatus::kNumericalFailure;
    const int needed = options.forced_solver == 0 ? motioncal::kMinimum4 : minimum_for(options.forced_solver);
    if (stream.runs() == 0) {
      const Eigen::Index last_run = input.samples.cols() / motioncal::kRunEvery * motioncal::kRunEvery;
      summary.message = fmt::format(
          "MotionCal never calibrated: its {} fit needs {} samples in the buffer at one of its runs (every {}th "
          "reading), and {}",
          options.forced_solver == 0 ? std::string("smallest (4-element)") : solver_word(options.forced_solver), needed,
          motioncal::kRunEvery,
          last_run == 0 ? fmt::format("there were only {} readings", input.samples.cols())
                        : fmt::format("its last run (reading {} of {}) had {}", last_run, input.samples.cols(),
                                      std::min<Eigen::Index>(last_run, stream.filled())));
    } else {
      summary.message = fmt::format(
          "MotionCal accepted no calibration: each of its {} trial fits gave a field B outside {:g} .. {:g} uT "
          "(MINBFITUT .. MAXBFITUT; the last {:.4g} uT); is the data in uT?",
          stream.runs(), motioncal::kMinimumFieldUt, motioncal::kMaximumFieldUt, stream.last_trial_field());
    }
    report.words.emplace_back("failure", summary.message);
    summary.firmware = std::move(report);
    return summary;
  }
  summary.status = SolverStatus::kConverged;
  summary.calibration.offset = v;
  summary.calibration.compensation_matrix = inv_w;
  summary.calibration.field_norm = cal.B;
  summary.firmware = std::move(report);
  return summary;
}

}  // namespace magbench
