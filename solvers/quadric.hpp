// Quadric (3-D) and conic (2-D) machinery shared by the single-pass solvers
// (docs/algorithms.md#one-pass-normalised-moments, (A.10)-(A.15); why one pass: docs/design.md).
//
// Every algebraic fit minimises a quadratic form in the coefficient vector theta of
//   f(x) = theta^T phi(x),   phi(x) = [x_j^2 (j), 2 x_j x_l (j < l), x_j (j), 1],
// i.e. [x1^2, x2^2, x3^2, 2x1x2, 2x1x3, 2x2x3, x1, x2, x3, 1] in 3-D and [x^2, y^2, 2xy, x, y, 1] in 2-D.
// Its matrix sum phi phi^T holds monomials of degree <= 4 only, so one pass over the samples that sums
// those monomials (35 in 3-D, 15 in 2-D) is all the data access a solver needs; everything after that
// costs the same at N = 10^2 and 10^7. The pass works in normalised coordinates x = (y - centre) / scale
// (mean and RMS radius), so raw counts and large hard iron do not ruin the conditioning.
#pragma once

#include <array>
#include <string>

#include "magbench/models/calibration.hpp"

namespace magbench {

// Dynamic-size matrices of at most a quadric's 10 x 10, stored inline: the small algebra after the pass
// over the data allocates nothing.
using SmallMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 10, 10>;
using SmallVector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 10, 1>;

template <int Dim>
inline constexpr int kQuadricSize = Dim*(Dim + 1) / 2 + Dim + 1;
template <int Dim>
using QuadricVector = Eigen::Matrix<double, kQuadricSize<Dim>, 1>;
template <int Dim>
using QuadricMatrix = Eigen::Matrix<double, kQuadricSize<Dim>, kQuadricSize<Dim>>;

// Sums of x^a y^b z^c (a + b + c <= 4) of the normalised samples.
template <int Dim>
struct Moments {
  std::array<double, 125> sums{};  // indexed by 25 a + 5 b + c; only degrees <= 4 are filled
  Vector<Dim> centre = Vector<Dim>::Zero();
  double scale = 1.0;
  double count = 0.0;

  double operator()(int a, int b, int c = 0) const { return sums[static_cast<std::size_t>(25 * a + 5 * b + c)]; }
};

// The arithmetic of a solve: double (the default), or float as a microcontroller computes (the option
// precision=float, solvers/embedded.hpp).
enum class Precision { kDouble, kFloat };
const char* precision_name(Precision precision);

// Mean and RMS distance from it.
template <int Dim>
void centre_and_scale(const Samples<Dim>& samples, Vector<Dim>& centre, double& scale);

// The one pass over the data (the reference kernel of the benchmarks in 3-D), on one thread. In 3-D the sums
// are vector code picked for the CPU at run time, added in an order fixed by the samples alone (chunks of
// 8192 samples, 8 lanes each; docs/algorithms.md#moment-pass-order), so that they are the same bits on
// every CPU and with any thread count; in 2-D they are sequential, sample after sample.
template <int Dim>
Moments<Dim> accumulate_moments(const Samples<Dim>& samples, const Vector<Dim>& centre, double scale);
// The same pass with the accumulators (and the normalisation) in `precision`: kFloat sums in float,
// sequentially, as an MCU's firmware would, and widens the sums exactly into the double Moments. `threads`
// (>= 1) threads share the 3-D double pass, with the same result as one; the float and 2-D passes run on
// the caller's thread alone.
template <int Dim>
Moments<Dim> accumulate_moments(const Samples<Dim>& samples, const Vector<Dim>& centre, double scale,
                                Precision precision, int threads = 1);
// The same moments about another centre and scale (binomial expansion; no pass over the data).
template <int Dim>
Moments<Dim> recentred(const Moments<Dim>& moments, const Vector<Dim>& centre, double scale);
// Moments about the mean, scaled by the RMS radius, from a single pass (accumulated about the first
// sample, then recentred). Returns false when a sample is not finite. A constant recording gets scale 1
// and zero spread.
template <int Dim>
bool normalised_moments(const Samples<Dim>& samples, Moments<Dim>& moments);
// The double normalisation of normalised_moments from sums accumulated about a point in raw units (scale 1):
// recentred about their mean and scaled by their RMS radius. Returns false when the spread is zero or
// underflows (normalised_moments then measures it on the samples). Shared with the streaming moments.
template <int Dim>
bool normalise_raw_moments(const Moments<Dim>& raw, Moments<Dim>& moments);
// With kFloat the pass, the mean, the variance and the recentring run in float (the centre rounded to a
// float); the sums are stored widened to double. `threads` as for accumulate_moments: the same moments,
// bit for bit, with any number.
template <int Dim>
bool normalised_moments(const Samples<Dim>& samples, Moments<Dim>& moments, Precision precision, int threads = 1);

// sum phi(x) phi(x)^T. With noise_variance > 0 (per axis, normalised units), the adjusted matrix of ALS
// (Markovsky et al. 2004, docs/algorithms.md (A.29)): every monomial replaced by its unbiased Hermite form.
template <int Dim>
QuadricMatrix<Dim> quadric_scatter(const Moments<Dim>& moments, double noise_variance = 0.0);

// T with phi(a x + c) = T phi(x): the scatter of transformed samples is T S T^T.
template <int Dim>
QuadricMatrix<Dim> affine_quadric_map(const Matrix<Dim>& a, const Vector<Dim>& c);

// The common extraction (docs/algorithms.md (A.14)): quadric coefficients in normalised coordinates to
// the calibration mapping the raw samples onto the unit sphere (field_norm 1). Returns an empty message on
// success, otherwise why the quadric is not an ellipsoid.
template <int Dim>
std::string ellipsoid_from_quadric(const QuadricVector<Dim>& theta, const Moments<Dim>& moments,
                                   Calibration<Dim>& calibration);

// The quadratic part A (symmetric), linear part p and constant d of theta, and back:
// theta^T phi(x) = x^T A x + p^T x + d.
template <int Dim>
void split_quadric(const QuadricVector<Dim>& theta, Matrix<Dim>& a, Vector<Dim>& p, double& d);
template <int Dim>
QuadricVector<Dim> join_quadric(const Matrix<Dim>& a, const Vector<Dim>& p, double d);

// sum x x^T of the normalised samples (the covariance times the count).
template <int Dim>
Matrix<Dim> second_moments(const Moments<Dim>& moments);

}  // namespace magbench
