// The one interface every calibration solver implements, in the spirit of Ceres: an Options struct in,
// a Summary out (with a one-line BriefReport), no hidden state. Solvers are stateless and found by name in
// the registry (registry.hpp).
#pragma once

#include <algorithm>
#include <cstddef>
#include <initializer_list>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

#include "magbench/models/calibration.hpp"
#include "magbench/solvers/options.hpp"
#include "magbench/solvers/quadric.hpp"

namespace magbench {

// What part of W is fitted, like MATLAB magcal's "eye", "diag" and "sym".
enum class FitKind {
  kOffsetOnly,  // "eye": offset and a scalar gain (hard iron only)
  kDiagonal,    // "diag": offset and per-axis gains
  kFull,        // "full": offset and the whole symmetric W^T W
};
const char* fit_kind_name(FitKind kind);
// Accepts "eye", "diag", "full" (and "sym", magcal's name for full). Throws InputError.
FitKind parse_fit_kind(const std::string& name);
// Unknowns of the fit in Dim dimensions, the field magnitude counted: also the fewest samples it needs.
int fit_unknowns(FitKind kind, int dim);

// SolverOptions' default stopping test, which the typed options that own it start from.
inline constexpr int kDefaultMaxIterations = 200;
inline constexpr double kDefaultTolerance = 1e-10;
// The most threads SolverOptions::threads accepts.
inline constexpr int kMaxThreads = 1024;

struct SolverOptions {
  // Reference field magnitude. Without it W is scaled to unit determinant and the summary's field is the
  // fitted radius (a firmware emulation keeps the firmware's W and radius); with it W is scaled so that the
  // corrected magnitude is this value.
  std::optional<double> field_norm;
  std::optional<FitKind> fit_kind;  // the solver's default (its first fit kind) when unset
  // The common stopping test. Each solver reads it as its own test (docs/options.md; the typed options name
  // each one):
  //   iterative      IterativeOptions::increment_tolerance (--opt tolerance=default): stop when
  //                  |C_inc - I|_F < tolerance and |b_inc| / F < tolerance; max_iterations its iteration cap
  //                  (--opt max_iterations=default)
  //   twostep        TwoStepOptions::step_tolerance: stop when the Gauss-Newton step changes the residual by
  //                  less than tolerance (RMS, in units of F^2); max_iterations the Gauss-Newton cap
  //   ceres, ml      RefinementOptions::parameter_tolerance: Ceres' parameter_tolerance (stop when
  //                  |dx| <= (|x| + tolerance) tolerance); max_iterations Ceres' max_num_iterations
  // The other solvers have no iteration of their own that these bound (the firmware emulations keep their
  // firmware's fixed caps).
  int max_iterations = kDefaultMaxIterations;
  double tolerance = kDefaultTolerance;
  // Samples whose smallest spread (singular value of the centred data) is below this share of the largest
  // are refused as lying in a plane or on a line.
  double degeneracy_ratio = 0.02;
  // Threads of the one pass over the samples (the moments, check_samples), like Ceres' num_threads: 1 (the
  // default) runs it on the caller's thread. The samples are cut into fixed chunks whatever the count and
  // their sums added in chunk order, so the moments, and every calibration made from them, are the same bits
  // with any number (docs/options.md). The solvers' own work (and Ceres, num_threads = 1) stays on one thread.
  int threads = 1;
  // Solver-specific "key=value" assignments, checked against the solver's option_specs() by solve().
  std::vector<std::string> method_options;
  // The units of the samples and of field_norm ("nT", "uT", "mG", "G"; models/units.hpp), "" when unknown.
  // A solver that works in a firmware's units (Solver::working_units) refuses samples without them.
  std::string data_units;
  // The form of W in the summary (models/calibration.hpp): W^T W, the offset and the field are what the fit
  // determines, and W is returned as the representative this names, whatever the solver computed (ceres, ml,
  // als and merayo compute an upper-triangular W, iterative a symmetric one): the symmetric polar factor by
  // default, as `magbench calibrate` writes it. std::nullopt returns W as the solver computed it, with no
  // decomposition: for callers that only score what W^T W determines, or start another fit from it.
  std::optional<CanonicalForm> canonical_form = CanonicalForm::kSymmetric;

  // False, with *why (when not null) the message, for options no solve can use: a reference field that is
  // not positive or outside kSmallestField .. kLargestField (solve()'s messages), unknown data units (the
  // --units message), a degeneracy ratio outside [0, 1], a tolerance outside [0, 1], max_iterations
  // outside [1, 1e9] (the ranges of iterative's tolerance and max_iterations keys) or threads outside
  // [1, kMaxThreads]. solve() itself checks
  // only the field (and the units where it needs them); method_options are each solver's own: its typed
  // options' IsValid, or solve(), check them.
  bool IsValid(std::string* why) const;
};

// A solver's typed options (docs/options.md: IterativeOptions, AlsOptions, EmbeddedOptions, ...) into
// `options`: every assignment to one of their keys in method_options is replaced by those of `typed` that
// differ from the defaults, so that calls for the solver's own struct and for EmbeddedOptions combine; a
// struct that owns the common stopping test (TwoStepOptions, CeresOptions, MlOptions) also sets tolerance
// and max_iterations.
template <class Typed>
void set_method_options(SolverOptions& options, const Typed& typed) {
  const auto table = Typed::table();
  table.replace_assignments(options.method_options, typed);
  table.write_common(typed, options);
}

// The typed options of a solve: its checked values (OptionValues::parse of method_options against the
// solver's accepted_option_specs()) and the common stopping test. What a solver's .cpp reads.
template <class Typed>
Typed typed_options(const OptionTable<Typed>& table, const OptionValues& values, const SolverOptions& options) {
  Typed typed = table.read(values);
  table.read_common(options, typed);
  return typed;
}
template <class Typed>
Typed typed_options(const OptionValues& values, const SolverOptions& options) {
  return typed_options<Typed>(Typed::table(), values, options);
}

enum class SolverStatus {
  kConverged,
  kNoConvergence,     // the iteration cap was reached; the calibration is the last iterate
  kInvalidInput,      // refused before solving: non-finite, too few or degenerate samples
  kNumericalFailure,  // the fit is not an ellipsoid, a matrix is not positive definite, ...
};
const char* status_name(SolverStatus status);
// "symmetric" or "upper" (models/calibration.hpp), as calibrate's --canonical and its "canonical" key name them.
const char* canonical_form_name(CanonicalForm form);

// A sequence whose first Capacity elements live inside the object, so that filling it allocates nothing
// (issue 17: no heap allocation on a solve's path after the input check); an element beyond Capacity moves
// all of them to the heap, where they stay until clear(). Copies and moves touch the elements held, not
// the whole capacity. For the summary's history and diagnostics: element types that are cheap to copy and
// need no destructor.
template <class T, std::size_t Capacity>
class InlineVector {
  static_assert(std::is_trivially_destructible_v<T> && std::is_nothrow_copy_constructible_v<T>);

 public:
  using value_type = T;
  using size_type = std::size_t;
  using iterator = T*;
  using const_iterator = const T*;
  static constexpr std::size_t kInlineCapacity = Capacity;

  InlineVector() noexcept {}
  InlineVector(std::initializer_list<T> items) {
    for (const T& item : items) push_back(item);
  }
  InlineVector(const InlineVector& other) : size_(other.size_), heap_(other.heap_) {
    if (heap_.empty()) std::uninitialized_copy_n(other.items_, size_, items_);
  }
  InlineVector(InlineVector&& other) noexcept : size_(other.size_), heap_(std::move(other.heap_)) {
    if (heap_.empty()) std::uninitialized_copy_n(other.items_, size_, items_);
    other.clear();
  }
  InlineVector& operator=(const InlineVector& other) {
    if (this != &other) {
      heap_ = other.heap_;
      size_ = other.size_;
      if (heap_.empty()) std::uninitialized_copy_n(other.items_, size_, items_);
    }
    return *this;
  }
  InlineVector& operator=(InlineVector&& other) noexcept {
    if (this != &other) {
      heap_ = std::move(other.heap_);
      size_ = other.size_;
      if (heap_.empty()) std::uninitialized_copy_n(other.items_, size_, items_);
      other.clear();
    }
    return *this;
  }
  ~InlineVector() = default;

  std::size_t size() const { return size_; }
  bool empty() const { return size_ == 0; }
  // Capacity while the elements are inside, the heap's once they moved there.
  std::size_t capacity() const { return heap_.empty() ? Capacity : heap_.capacity(); }
  // Whether the elements have moved to the heap (more than Capacity were added).
  bool on_heap() const { return !heap_.empty(); }

  T* data() { return heap_.empty() ? items_ : heap_.data(); }
  const T* data() const { return heap_.empty() ? items_ : heap_.data(); }
  T* begin() { return data(); }
  T* end() { return data() + size_; }
  const T* begin() const { return data(); }
  const T* end() const { return data() + size_; }
  T& operator[](std::size_t i) { return data()[i]; }
  const T& operator[](std::size_t i) const { return data()[i]; }
  T& front() { return data()[0]; }
  const T& front() const { return data()[0]; }
  T& back() { return data()[size_ - 1]; }
  const T& back() const { return data()[size_ - 1]; }

  // Room for `count` elements: nothing to do up to Capacity; beyond it the move to the heap happens now.
  void reserve(std::size_t count) {
    if (count <= Capacity && heap_.empty()) return;
    spill(count);
  }
  void push_back(const T& item) { emplace_back(item); }
  template <class... Args>
  T& emplace_back(Args&&... args) {
    if (heap_.empty() && size_ < Capacity) {
      T* item = std::construct_at(items_ + size_, std::forward<Args>(args)...);
      ++size_;
      return *item;
    }
    if (heap_.empty()) spill(2 * Capacity);
    T& item = heap_.emplace_back(std::forward<Args>(args)...);
    ++size_;
    return item;
  }
  void clear() noexcept {
    heap_.clear();
    heap_.shrink_to_fit();
    size_ = 0;
  }

  friend bool operator==(const InlineVector& a, const InlineVector& b) {
    return std::equal(a.begin(), a.end(), b.begin(), b.end());
  }

 private:
  // The elements held inside moved into a heap block of room for `count` (at least one more than now).
  void spill(std::size_t count) {
    if (!heap_.empty()) {
      heap_.reserve(count);
      return;
    }
    std::vector<T> moved;
    moved.reserve(std::max(count, size_ + 1));
    moved.assign(items_, items_ + size_);
    heap_ = std::move(moved);
  }

  std::size_t size_ = 0;
  // Not initialised: only the first size_ are constructed (when heap_ is empty).
  union {
    T items_[Capacity];
  };
  std::vector<T> heap_;  // every element, once more than Capacity were added; empty before
};

// One step of an iterative solver, for convergence plots.
struct IterationRecord {
  double increment_norm = 0.0;    // |C_inc - I|_F, or the parameter step of a Gauss-Newton solver
  double offset_increment = 0.0;  // |offset increment| over the field
};

// The records SolverSummary::history holds without allocating: one per iteration up to the default cap.
inline constexpr std::size_t kHistoryInlineRecords = kDefaultMaxIterations;

// A solver-specific figure of a summary: its name (a string literal, see SolverSummary::diagnostics) and value.
using Diagnostic = std::pair<std::string_view, double>;
// The diagnostics a summary holds without allocating (the most any solver reports is 10: robust's five
// with its refinement's three, sample_passes and buffer_samples_fitted).
inline constexpr std::size_t kDiagnosticsInline = 12;

// What a nonlinear refinement on Ceres reports besides the calibration.
struct RefinementReport {
  std::string initialisation;  // the solver that gave the start, or "identity"
  std::string termination;     // Ceres' termination type, e.g. CONVERGENCE
  int iterations = 0;
  double initial_cost = 0.0;  // Ceres' cost, 1/2 sum of squared residuals (field units)
  double final_cost = 0.0;
  std::string loss = "none";
  double loss_scale = 0.0;   // field units; 0 without a robust loss
  std::string brief_report;  // ceres::Solver::Summary::BriefReport(): its costs in units of the field squared
};

// Standard deviations of the instrument parameters (refinement.hpp: C = S N, offset), from the covariance
// of the fit scaled by the residual variance.
template <int Dim>
struct ParameterUncertainty {
  Vector<Dim> offset = Vector<Dim>::Zero();         // raw units
  Vector<Dim> scale_factors = Vector<Dim>::Zero();  // raw units per field unit, as the instrument's s_i
  Eigen::Matrix<double, Dim*(Dim - 1) / 2, 1> nonorthogonality_deg =
      Eigen::Matrix<double, Dim*(Dim - 1) / 2, 1>::Zero();  // alpha, beta, gamma (3-D) or alpha (2-D)
  double residual_sigma = 0.0;                              // the residuals' standard deviation, field units
};

// What a firmware calibrator stores, by the firmware's own names and in its own units (ArduPilot's ofs,
// diag, offdiag in milligauss, ...), beside the common calibration.
struct FirmwareReport {
  std::string firmware;  // "ardupilot", "px4", "motioncal"
  std::string units;     // of the numbers below that carry units
  // A 1x1 value is written as a number, a single column as a list, anything else as a list of rows.
  std::vector<std::pair<std::string, Eigen::MatrixXd>> values;
  std::vector<std::pair<std::string, long long>> counts;   // samples, iterations, attempts: written as integers
  std::vector<std::pair<std::string, std::string>> words;  // e.g. the solver MotionCal chose, a failure reason
};

template <int Dim>
struct SolverSummary {
  SolverStatus status = SolverStatus::kInvalidInput;
  std::string message;  // why, when not converged
  Calibration<Dim> calibration;
  FitKind fit_kind = FitKind::kFull;
  int samples = 0;
  int iterations = 0;
  double wall_time_s = 0.0;
  // Iterative solvers: one record per iteration. Held inside the summary up to the default iteration cap
  // (kDefaultMaxIterations), so that a solve with the default cap allocates nothing for it.
  InlineVector<IterationRecord, kHistoryInlineRecords> history;
  // Solver-specific figures (e.g. an estimated noise), by name. The names are string literals (static
  // storage: a diagnostic's name is part of the output's contract, never built at run time).
  InlineVector<Diagnostic, kDiagnosticsInline> diagnostics;
  std::optional<RefinementReport> refinement;            // solvers on Ceres
  std::optional<ParameterUncertainty<Dim>> uncertainty;  // solvers on Ceres, unless turned off
  std::optional<FirmwareReport> firmware;                // firmware emulations: what the firmware stores
  // The form W is in (SolverOptions::canonical_form), or std::nullopt: as the solver computed it, asked for
  // or because a failed fit's last iterate has no positive-definite W^T W.
  std::optional<CanonicalForm> canonical_form;

  bool converged() const { return status == SolverStatus::kConverged; }
  // One line: the status, samples, fit, iterations and field, or the status and why.
  std::string BriefReport() const;
  // Several lines, one per item the summary holds (as Ceres' Solver::Summary::FullReport): the status and
  // message, fit, samples, iterations, time, the calibration (offset, W and its form, field), the history's
  // length and last increments, the diagnostics, and the refinement, uncertainty and firmware reports when
  // present.
  std::string FullReport() const;

  // A summary that says only why the solve stopped: the status (not kConverged) and the reason, every other
  // field at its default (Solver::solve fills the fit kind, sample count and time).
  static SolverSummary Failure(SolverStatus failed_status, std::string reason) {
    SolverSummary summary;
    summary.status = failed_status;
    summary.message = std::move(reason);
    return summary;
  }
};

// The summary with W in `form` (to_canonical, models/calibration.hpp) and canonical_form set: the last step of
// Solver::solve and solve_moments, and of a stream that answers as they do (IterativeWindowStream). Returned
// unchanged, in no form, without a form asked for, without a calibration to use (a refused or failed solve),
// or when W^T W is not positive definite (a failed fit's last iterate).
template <int Dim>
SolverSummary<Dim> in_canonical_form(SolverSummary<Dim> summary, const std::optional<CanonicalForm>& form);

// Refuses what no solver can use: non-finite values, fewer samples than the fit has unknowns, and samples
// on a point, a line or (in 3-D) a plane. On success fills the normalised moments of the samples (the one
// pass over the data) and returns an empty string; otherwise the problem and what to do.
// With Precision::kFloat the moments are accumulated in float (normalised_moments); `threads` share the pass
// (SolverOptions::threads: the same moments with any number).
template <int Dim>
std::string check_samples(const Samples<Dim>& samples, FitKind kind, double degeneracy_ratio, Moments<Dim>& moments,
                          Precision precision = Precision::kDouble, int threads = 1);
// The part of check_samples that reads only the normalised moments: range, a point, a line, a plane.
template <int Dim>
std::string check_moments(const Moments<Dim>& moments, double degeneracy_ratio);

// The RAM a solve needs on a microcontroller, counted from the code's own storage (docs/embedded.md).
struct WorkingMemory {
  std::size_t sample_bytes = 0;  // the buffer of samples it must keep; 0 for a solver that streams its moments
  std::size_t solve_bytes = 0;   // accumulators and the matrices of the solve live at its peak
  std::string basis;             // what is counted (and what is not)
  std::size_t total() const { return sample_bytes + solve_bytes; }
};

// What a solver is given: checked samples, their normalised moments, and checked options.
template <int Dim>
struct SolverInput {
  const Samples<Dim>& samples;
  const Moments<Dim>& moments;
  const SolverOptions& options;
  const OptionValues& values;
  FitKind kind;
};

class Solver {
 public:
  virtual ~Solver() = default;

  virtual std::string name() const = 0;
  virtual std::string description() const = 0;
  // The fit kinds it implements; the first is its default. Fixed for the solver's life: solve() reads them once.
  virtual std::vector<FitKind> fit_kinds() const = 0;
  // Its options. Their keys and defaults are fixed for the solver's life (solve() reads the defaults once, for
  // every solve without --opt); what else a spec says (a choice list, a description) may change.
  virtual std::vector<OptionSpec> option_specs() const { return {}; }
  // Its own options followed by the embedded ones every solver accepts (solvers/buffer.hpp: precision,
  // buffer, buffer_policy): what solve() checks --opt against.
  std::vector<OptionSpec> accepted_option_specs() const;
  // What precision=float changes in this solver, and what stays double.
  virtual std::string float_precision_scope() const;
  // The RAM of one solve in `precision` with a buffer of `buffer_samples` 3-D samples, or nullopt when the
  // solver does not compute it.
  virtual std::optional<WorkingMemory> working_memory(int buffer_samples, Precision precision) const;
  std::size_t working_memory_bytes(int buffer_samples, Precision precision) const {
    const auto memory = working_memory(buffer_samples, precision);
    return memory ? memory->total() : 0;
  }
  virtual bool supports_spatial() const { return true; }
  virtual bool supports_planar() const { return false; }
  // Whether rotating the input samples rotates the result covariantly (offset -> R o, W^T W -> R W^T W R^T)
  // with these options, exactly and not only in the limit.
  virtual bool rotation_invariant(const OptionValues&, FitKind) const { return false; }
  // Whether its cost at large N is one pass over the samples (the moment kernel), rather than several
  // passes per iteration; the benchmarks time only these at N = 10^6.
  virtual bool reads_samples_once() const { return true; }
  // The units a firmware emulation works in ("mG", "G", "uT"), or nullptr for a solver that works in any.
  // solve() refuses samples without SolverOptions::data_units for such a solver, converts the samples and
  // the reference field into these units before solve_spatial and the calibration back after it; the
  // summary's FirmwareReport stays in the firmware's units. Registry-wide property tests skip these solvers
  // (their behaviour depends on absolute values, as the firmware's does); each has tests of its own.
  virtual const char* working_units() const { return nullptr; }
  // Online calibration (solvers/streaming.hpp): an empty string when, with these options, the answer is a
  // function of the normalised moments alone (the samples are never read), so that it can be solved from
  // moments updated per sample; otherwise why the solver cannot stream.
  virtual std::string streaming_refusal(const OptionValues& values) const;

  // solve() on moments instead of samples, for a solver whose streaming_refusal is empty: the options
  // checked, the moments judged as check_samples judges them (`samples`: how many were summed, for the
  // fit's minimum), the solve, the scale and the form of W. Bit for bit the batch answer on the same moments.
  SolverSummary<3> solve_moments(const Moments<3>& moments, long long samples, const SolverOptions& options) const;
  SolverSummary<2> solve_moments(const Moments<2>& moments, long long samples, const SolverOptions& options) const;

  // Checks the input and options, solves, scales W to the reference field (or unit determinant), puts it in
  // options.canonical_form and fills the wall time (the decomposition not counted). Never returns non-finite
  // numbers with a usable status. It reads the samples only as the solver needs (the single-pass solvers
  // once); what a fit leaves on its data is one more pass, for the caller who wants it:
  // Calibration::residual_rms.
  SolverSummary<3> solve(const Samples<3>& samples, const SolverOptions& options) const;
  SolverSummary<2> solve(const Samples<2>& samples, const SolverOptions& options) const;

 protected:
  // Given checked samples and options; return a calibration whose field_norm is |W (y - o)| for W as
  // returned (the caller rescales it).
  virtual SolverSummary<3> solve_spatial(const SolverInput<3>& input) const;
  virtual SolverSummary<2> solve_planar(const SolverInput<2>& input) const;

 private:
  // What a solver declares, read once on its first solve: its fit kinds and the checked values of an empty
  // --opt list (every key at its default). A solve without --opt reads these instead of parsing, so that it
  // allocates nothing (tests/test_solve_allocations.cpp). A copied solver reads them again.
  struct Declarations {
    std::vector<FitKind> fit_kinds;
    OptionValues defaults;
  };
  class DeclarationCache {
   public:
    DeclarationCache() = default;
    DeclarationCache(const DeclarationCache&) {}
    DeclarationCache& operator=(const DeclarationCache&) { return *this; }
    const Declarations& get(const Solver& solver) const;

   private:
    mutable std::once_flag once_;
    mutable Declarations declarations_;
  };
  DeclarationCache declarations_;
  // The checked values of options.method_options: the defaults read once when there are none (nothing parsed),
  // else `parsed`, parsed against accepted_option_specs(). Throws InputError as OptionValues::parse does.
  const OptionValues& option_values(const SolverOptions& options, OptionValues& parsed) const;

  template <int Dim>
  SolverSummary<Dim> run(const Samples<Dim>& samples, const SolverOptions& options) const;
  template <int Dim>
  SolverSummary<Dim> run_in_own_units(const Samples<Dim>& samples, const SolverOptions& options) const;
  template <int Dim>
  SolverSummary<Dim> run_on_moments(const Moments<Dim>& moments, long long samples, const SolverOptions& options) const;
  // After the checks: the solve on checked moments and the scale of W (shared by run and solve_moments).
  template <int Dim>
  SolverSummary<Dim> solve_checked(const SolverInput<Dim>& input) const;
};

}  // namespace magbench
