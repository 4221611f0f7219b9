// Adjusted least squares (Markovsky, Kukush & Van Huffel 2004; docs/algorithms.md#als): the algebraic fit
// with every data moment replaced by its unbiased version under Gaussian noise, so the estimate is
// consistent. The noise sigma is given (--opt sigma=S, raw units) or estimated as the value at which the
// adjusted matrix becomes singular. Works on the same one-pass moments as the other linear fits.
// Mathematics: docs/algorithms.md#als, (A.29)-(A.31).
#pragma once

#include "magbench/solvers/solver.hpp"

namespace magbench {

// The options of `als`, typed (docs/options.md; --opt sigma=S|estimate).
struct AlsOptions {
  // --opt sigma: the noise standard deviation per axis e of y = y_true + e, e ~ N(0, sigma^2 I), raw units,
  // by which every moment is adjusted (docs/algorithms.md#als). nullopt ("estimate"): the smallest sigma at
  // which the adjusted matrix Psi(sigma^2) turns singular.
  std::optional<double> sigma;

  bool IsValid(std::string* why) const { return table().valid(*this, why); }
  static OptionTable<AlsOptions> table();
  bool operator==(const AlsOptions&) const = default;
};

class AlsSolver final : public Solver {
 public:
  std::string name() const override { return "als"; }
  std::string description() const override {
    return "adjusted least squares (Markovsky et al. 2004): consistent under noise, sigma given or estimated";
  }
  std::vector<FitKind> fit_kinds() const override { return {FitKind::kFull, FitKind::kDiagonal, FitKind::kOffsetOnly}; }
  std::vector<OptionSpec> option_specs() const override { return AlsOptions::table().specs(); }
  bool supports_planar() const override { return true; }
  // With sigma estimated the answer is the null vector of Psi(sigma^2), whatever the normalisation; with
  // sigma given, |theta| = 1 breaks the invariance (except for eye).
  bool rotation_invariant(const OptionValues& values, FitKind kind) const override {
    return kind == FitKind::kOffsetOnly || (kind == FitKind::kFull && !AlsOptions::table().read(values).sigma);
  }

  // Its answer is a function of the moments alone (track streams it; solvers/streaming.hpp).
  std::string streaming_refusal(const OptionValues&) const override { return {}; }

  // Counted in solvers/working_memory.cpp (docs/embedded.md).
  std::optional<WorkingMemory> working_memory(int buffer_samples, Precision precision) const override;

 protected:
  SolverSummary<3> solve_spatial(const SolverInput<3>& input) const override;
  SolverSummary<2> solve_planar(const SolverInput<2>& input) const override;
};

}  // namespace magbench
