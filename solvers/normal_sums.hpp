// The sums of the normal equations over one batch of per-sample gradients (normal_equations.hpp): H += G G^T,
// g += G r and q += r^T r, on the widest vector unit the CPU has (AVX2, else the baseline's SSE2), with the
// same bits on both: every sum is split over 8 fixed lanes (sample i of a batch in lane i mod 8), the lanes
// are added in one fixed order at the end, and the file is compiled without fused multiply-adds.
#pragma once

#include <Eigen/Core>

namespace magbench {

// Samples per batch: normal_equations.hpp's kNormalBatch.
inline constexpr int kNormalSumsBatch = 64;
inline constexpr int kNormalSumsLanes = 8;

// P gradient rows and the residual row of each batch accumulated lane by lane; read out by finish().
template <int P>
class NormalSums {
 public:
  // The (P + 1)(P + 2) / 2 products of the rows (the P gradient rows, then the residuals): H, g and q.
  static constexpr int kProducts = (P + 1) * (P + 2) / 2;

  // One batch: `gradients` P rows of kNormalSumsBatch (row-major, padding columns zero), `residuals` one row
  // (padding zero).
  void add(const double* gradients, const double* residuals);
  // H (both triangles), g and q of every batch added.
  void finish(Eigen::Matrix<double, P, P>& hessian, Eigen::Matrix<double, P, 1>& gradient, double& sum_sq) const;

 private:
  alignas(64) double lanes_[kProducts][kNormalSumsLanes] = {};
};

extern template class NormalSums<0>;  // q alone
extern template class NormalSums<5>;
extern template class NormalSums<9>;

}  // namespace magbench
