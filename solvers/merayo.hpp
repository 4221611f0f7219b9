// Merayo et al. (2000), scalar calibration by linear least squares (docs/algorithms.md#merayo): the quadric
// normalised by A11 = 1, so |y1|^2 is regressed on the other monomials; the triangular factor of the
// fitted metric gives the gains and non-orthogonality angles (the "instrument" field of the output).
// Mathematics: docs/algorithms.md#merayo, (A.23), with (A.14)-(A.15).
#pragma once

#include "magbench/solvers/solver.hpp"

namespace magbench {

class MerayoSolver final : public Solver {
 public:
  std::string name() const override { return "merayo"; }
  std::string description() const override {
    return "Merayo et al. 2000: linear least squares with A11 = 1, triangular decomposition into gains and angles";
  }
  std::vector<FitKind> fit_kinds() const override { return {FitKind::kFull, FitKind::kDiagonal, FitKind::kOffsetOnly}; }
  bool supports_planar() const override { return true; }
  // A11 = 1 singles out the first sensor axis, except for eye, where A = a I.
  bool rotation_invariant(const OptionValues&, FitKind kind) const override { return kind == FitKind::kOffsetOnly; }

  // Its answer is a function of the moments alone (track streams it; solvers/streaming.hpp).
  std::string streaming_refusal(const OptionValues&) const override { return {}; }

  // Counted in solvers/working_memory.cpp (docs/embedded.md).
  std::optional<WorkingMemory> working_memory(int buffer_samples, Precision precision) const override;

 protected:
  SolverSummary<3> solve_spatial(const SolverInput<3>& input) const override;
  SolverSummary<2> solve_planar(const SolverInput<2>& input) const override;
};

}  // namespace magbench
