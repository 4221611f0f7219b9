// The seed paper's iterative algorithm (Wang et al., section 2; as implemented: docs/algorithms.md#iterative).
// Each iteration fits a symmetric increment Q and a vector L by linear least squares from the current
// corrected samples (eqs. 11-15), takes C_inc = V D^{-1/2} V^T from Q = V D V^T (eqs. 16-17), composes
// it into C and b (eq. 7), and stops when C_inc = I and the offset increment is zero.
//
// Readings the paper leaves open are options:
//   update=consistent|literal   b += C_prev b_inc (exact composition) or b += b_inc (eq. 7 as printed)
//   window=all|stream           every sample each iteration, or q consecutive samples per iteration
//   window_size=q (>= 10)       for stream
//   strict=off|on               when Q is not positive definite (centre guess outside the data ellipsoid,
//                               e.g. hard iron larger than the field): take a centre-only step and go on,
//                               or fail as the paper's algorithm would
//   space=moments|samples       window=all runs on the 35 moments of one pass (the increment's normal
//                               equations are linear in them); samples is the literal per-sample
//                               implementation, kept as the test oracle
// Mathematics: docs/algorithms.md#iterative, (A.18)-(A.22).
#pragma once

#include "magbench/solvers/solver.hpp"

namespace magbench {

// The options of `iterative`, typed (docs/options.md): the readings the paper leaves open, and its stopping
// test. F below is the iteration's unit of length: the data's RMS radius (the first window's for
// window=stream), or the reference field with update=literal.
struct IterativeOptions {
  enum class Update { kConsistent, kLiteral };
  enum class Window { kAll, kStream };
  enum class Space { kMoments, kSamples };

  // --opt update: the offset step of eq. (7), b += C_prev b_inc (consistent: the exact composition of the
  // increments) or b += b_inc (literal: as printed; not scale-free).
  Update update = Update::kConsistent;
  // --opt window: every sample at every iteration (all), or iteration k on the k-th window of window_size
  // consecutive samples, cycling over the recording (stream).
  Window window = Window::kAll;
  // --opt window_size: q, the samples of one stream window (>= 10: the increment has 9 unknowns, the paper
  // asks for more than 9).
  int window_size = 20;
  // --opt strict: when the increment matrix Q is not positive definite (the centre guess outside the data
  // ellipsoid), fail as the paper's algorithm would (true) or take a centre-only step and go on (false).
  bool strict = false;
  // --opt space: window=all on the one-pass moments (the increment's normal equations are linear in them),
  // or sample by sample (the literal implementation, the test oracle).
  Space space = Space::kMoments;
  // --opt max_iterations: the iteration cap. nullopt ("default"): SolverOptions::max_iterations (200).
  std::optional<int> max_iterations;
  // --opt tolerance: stop when |C_inc - I|_F < increment_tolerance and |b_inc| / F < increment_tolerance
  // (dimensionless; step 10). nullopt ("default"): SolverOptions::tolerance (1e-10).
  std::optional<double> increment_tolerance;

  bool IsValid(std::string* why) const { return table().valid(*this, why); }
  static OptionTable<IterativeOptions> table();
  bool operator==(const IterativeOptions&) const = default;
};

class IterativeSolver final : public Solver {
 public:
  std::string name() const override { return "iterative"; }
  std::string description() const override {
    return "Wang et al.: the seed paper's iterative algorithm (eqs. 6-17), options for its ambiguous readings";
  }
  std::vector<FitKind> fit_kinds() const override { return {FitKind::kFull, FitKind::kDiagonal, FitKind::kOffsetOnly}; }
  std::vector<OptionSpec> option_specs() const override { return IterativeOptions::table().specs(); }
  bool supports_planar() const override { return true; }
  // The increment's least squares spans all quadratics (full) or multiples of I (eye): both are
  // rotation invariant function spaces. diag is tied to the sensor axes.
  bool rotation_invariant(const OptionValues&, FitKind kind) const override { return kind != FitKind::kDiagonal; }

  // window=all on the moments streams (track); window=stream and space=samples re-read samples.
  std::string streaming_refusal(const OptionValues& values) const override;

  // Counted in solvers/working_memory.cpp (docs/embedded.md).
  std::optional<WorkingMemory> working_memory(int buffer_samples, Precision precision) const override;
  std::string float_precision_scope() const override;

 protected:
  SolverSummary<3> solve_spatial(const SolverInput<3>& input) const override;
  SolverSummary<2> solve_planar(const SolverInput<2>& input) const override;
};

// The paper's streaming reading on a stream (track --method iterative --opt window=stream, docs/online.md
// section 5): the samples buffered q = window_size at a time, and on each completed window one iteration of
// the batch's window=stream update (IterativeSolver's own step) continuing from the current (C, b). Fixed
// memory (the q samples and the state), O(1) amortised work per sample. The calibration after m windows is
// the batch window=stream answer on those m q samples with m iterations (max_iterations=m, tolerance=0),
// whose iteration k reads window k. It iterates as long as windows come (max_iterations, when given, stops
// it as it stops the batch) and stays failed once an iteration fails, as the batch does.
template <int Dim>
class IterativeWindowStream {
 public:
  // Whether these options select the window reading (window=stream) that this class streams.
  static bool applies(const SolverOptions& options);
  // Throws InputError on options the solver does not accept or the embedded ones.
  explicit IterativeWindowStream(SolverOptions options);

  // O(1) amortised: buffered; the q-th sample of a window runs one iteration on it (O(q)).
  void update(const Vector<Dim>& sample);
  // The calibration after the last completed window, scaled as Solver::solve scales it.
  SolverSummary<Dim> current() const;
  long long samples() const { return samples_; }
  int window_size() const { return window_size_; }

 private:
  SolverOptions options_;
  OptionValues values_;
  FitKind kind_ = FitKind::kFull;
  int window_size_ = 20;
  long long max_iterations_ = -1;  // -1: as many as windows come
  Samples<Dim> window_;
  int filled_ = 0;
  long long samples_ = 0;
  double unit_ = 0.0;  // the iteration's unit: the first window's RMS radius (0 before it)
  Matrix<Dim> c_ = Matrix<Dim>::Identity();
  Vector<Dim> b_ = Vector<Dim>::Zero();
  SolverSummary<Dim> state_;  // status, iterations, the last iteration's record (only: fixed memory)
};

}  // namespace magbench
