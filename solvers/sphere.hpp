// Hard-iron-only calibration: a sphere (3-D) or circle (2-D) fitted by linear least squares.
// Mathematics: docs/algorithms.md#sphere, (A.16)-(A.17).
#pragma once

#include "magbench/solvers/solver.hpp"

namespace magbench {

class SphereSolver final : public Solver {
 public:
  std::string name() const override { return "sphere"; }
  std::string description() const override {
    return "hard iron only: offset and radius by linear least squares on |y|^2 (sphere, or circle with --planar)";
  }
  std::vector<FitKind> fit_kinds() const override { return {FitKind::kOffsetOnly}; }
  bool supports_planar() const override { return true; }
  bool rotation_invariant(const OptionValues&, FitKind) const override { return true; }

  // Counted in solvers/working_memory.cpp (docs/embedded.md).
  std::optional<WorkingMemory> working_memory(int buffer_samples, Precision precision) const override;

 protected:
  SolverSummary<3> solve_spatial(const SolverInput<3>& input) const override;
  SolverSummary<2> solve_planar(const SolverInput<2>& input) const override;
};

}  // namespace magbench
