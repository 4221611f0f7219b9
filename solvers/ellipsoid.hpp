// Algebraic ellipsoid fits (docs/algorithms.md#ellipsoid), one solver with the variant as an option:
//   svd          min |D theta| with |theta| = 1 (not rotation invariant: |theta| weighs cross terms once)
//   pylvanainen  trace(A) = 3 (Pylvanainen 2008): rotation and translation invariant   [default]
//   li           Li & Griffiths 2004 ellipsoid-specific constraint k J - I^2 = 1, with the search over k
//                that lifts its axis-ratio-2 limit; with --planar, Fitzgibbon's ellipse-specific fit
// The default is pylvanainen: it is Euclidean invariant, so the answer does not depend on the sensor
// frame or on where the data sit, and, unlike li, it does not pull partial-coverage fits towards spheres.
// With --planar, svd and pylvanainen are the conic least squares with the same constraints.
// Mathematics: docs/algorithms.md#ellipsoid, (A.24)-(A.28).
#pragma once

#include "magbench/solvers/solver.hpp"

namespace magbench {

// The options of `ellipsoid`, typed (docs/options.md).
struct EllipsoidOptions {
  enum class Variant { kSvd, kPylvanainen, kLi };

  // --opt variant: the normalisation of the algebraic fit min theta^T S theta (the list above).
  Variant variant = Variant::kPylvanainen;
  // --opt li_k: li's k in the constraint k J - I^2 = 1 (k = 4 guarantees an ellipsoid), dimensionless.
  double li_k = 4.0;
  // --opt li_search: li raises k from li_k to the largest (up to 1e6) that still gives an ellipsoid.
  bool li_search = true;

  bool IsValid(std::string* why) const { return table().valid(*this, why); }
  static OptionTable<EllipsoidOptions> table();
  bool operator==(const EllipsoidOptions&) const = default;
};

class EllipsoidSolver final : public Solver {
 public:
  std::string name() const override { return "ellipsoid"; }
  std::string description() const override {
    return "algebraic ellipsoid fit: svd, pylvanainen (default) or li (ellipsoid-specific, with the search over k)";
  }
  std::vector<FitKind> fit_kinds() const override { return {FitKind::kFull, FitKind::kDiagonal, FitKind::kOffsetOnly}; }
  std::vector<OptionSpec> option_specs() const override { return EllipsoidOptions::table().specs(); }
  bool supports_planar() const override { return true; }
  // trace(A) and Li's k J - I^2 are invariants of A; |theta| = 1 (svd) is not (it weighs cross terms
  // once), except for eye, where theta = [a, a, a, 0, 0, 0, p, d]. diag is tied to the sensor axes.
  bool rotation_invariant(const OptionValues& values, FitKind kind) const override {
    return kind == FitKind::kOffsetOnly || (kind == FitKind::kFull && EllipsoidOptions::table().read(values).variant !=
                                                                          EllipsoidOptions::Variant::kSvd);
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
