// The moments of degree <= 4 of the samples: the one pass over the data that single-pass solvers share.
// A quadric in 3-D has 10 coefficients; its normal matrix holds products of two degree-2 monomials, so
// every entry is one of the 35 monomials x^a y^b z^c with a + b + c <= 4.
#pragma once

#include <array>

#include "models/types.hpp"

namespace magbench {

struct QuarticMoments {
  // Sums of x^a y^b z^c, a + b + c <= 4, over the samples in normalised coordinates
  // (raw - centre) / scale; indexed by monomial_index(a, b, c).
  std::array<double, 35> sums{};
  Vector3 centre = Vector3::Zero();
  double scale = 1.0;
  long long count = 0;

  double operator()(int a, int b, int c) const { return sums[static_cast<std::size_t>(monomial_index(a, b, c))]; }
  // Position of x^a y^b z^c in `sums`: graded, then lexicographic within a degree.
  static int monomial_index(int a, int b, int c);
};

// Mean and RMS distance from it: the centring and scaling every design matrix is built in.
void centre_and_scale(const Samples<3>& samples, Vector3& centre, double& scale);

// One pass: accumulates the 35 sums of the normalised samples.
QuarticMoments accumulate_moments(const Samples<3>& samples, const Vector3& centre, double scale);

}  // namespace magbench
