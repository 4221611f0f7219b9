#include "magbench/solvers/quadric.hpp"

#include "magbench/solvers/moment_pass.hpp"

#include <fmt/format.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

namespace magbench {
namespace {

// Exponents and coefficient of each entry of phi.
template <int Dim>
struct PhiTerm {
  std::array<int, 3> exponent{};
  double coefficient = 1.0;
};

template <int Dim>
const std::array<PhiTerm<Dim>, kQuadricSize<Dim>>& phi_terms() {
  static const auto terms = [] {
    std::array<PhiTerm<Dim>, kQuadricSize<Dim>> t{};
    int k = 0;
    for (int j = 0; j < Dim; ++j) t[k++].exponent[j] = 2;
    for (int j = 0; j < Dim; ++j) {
      for (int l = j + 1; l < Dim; ++l) {
        t[k].exponent[j] = 1;
        t[k].exponent[l] = 1;
        t[k++].coefficient = 2.0;
      }
    }
    for (int j = 0; j < Dim; ++j) t[k++].exponent[j] = 1;
    return t;  // the last entry, the constant, has all exponents zero
  }();
  return terms;
}

// Index in phi of the off-diagonal term 2 x_j x_l, j < l.
template <int Dim>
int offdiagonal_index(int j, int l) {
  int k = Dim;
  for (int a = 0; a < Dim; ++a) {
    for (int b = a + 1; b < Dim; ++b) {
      if (a == j && b == l) return k;
      ++k;
    }
  }
  return -1;
}

// Coefficients of the Hermite polynomials H_k(t; s2) with E[H_k(t + noise)] = t^k (docs/algorithms.md (A.29)).
std::array<std::array<double, 5>, 5> hermite(double s2) {
  return {
      {{1, 0, 0, 0, 0}, {0, 1, 0, 0, 0}, {-s2, 0, 1, 0, 0}, {0, -3 * s2, 0, 1, 0}, {3 * s2 * s2, 0, -6 * s2, 0, 1}}};
}

}  // namespace

const char* precision_name(Precision precision) { return precision == Precision::kFloat ? "float" : "double"; }

template <int Dim>
void centre_and_scale(const Samples<Dim>& samples, Vector<Dim>& centre, double& scale) {
  centre = samples.rowwise().mean();
  double spread = 0.0;
  for (Eigen::Index i = 0; i < samples.cols(); ++i) spread += (samples.col(i) - centre).squaredNorm();
  scale = std::sqrt(spread / static_cast<double>(samples.cols()));
  if (!(scale > 0.0)) scale = 1.0;
}

// Exponents of the 34 sums of the 3-D kernels, in their order (moment_pass.hpp).
constexpr int kMonomialExponents[kMonomialSums][3] = {
    {1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {2, 0, 0}, {1, 1, 0}, {1, 0, 1}, {0, 2, 0}, {0, 1, 1}, {0, 0, 2},
    {3, 0, 0}, {2, 1, 0}, {2, 0, 1}, {1, 2, 0}, {1, 1, 1}, {1, 0, 2}, {0, 3, 0}, {0, 2, 1}, {0, 1, 2},
    {0, 0, 3}, {4, 0, 0}, {3, 1, 0}, {3, 0, 1}, {2, 2, 0}, {2, 1, 1}, {2, 0, 2}, {1, 3, 0}, {1, 2, 1},
    {1, 1, 2}, {1, 0, 3}, {0, 4, 0}, {0, 3, 1}, {0, 2, 2}, {0, 1, 3}, {0, 0, 4}};

template <class Scalar>
Moments<3> moments_from_sums(const Scalar* sums, Eigen::Index count, const Vector<3>& centre, double scale) {
  Moments<3> m;
  m.centre = centre;
  m.scale = scale;
  m.count = static_cast<double>(count);
  m.sums[0] = m.count;
  for (int k = 0; k < kMonomialSums; ++k) {
    const auto& e = kMonomialExponents[k];
    m.sums[static_cast<std::size_t>(25 * e[0] + 5 * e[1] + e[2])] = static_cast<double>(sums[k]);
  }
  return m;
}

// The 3-D kernel in double: the vector pass of moment_pass.hpp, in its fixed order on any CPU and thread count.
Moments<3> accumulate_moments_3d(const Samples<3>& samples, const Vector<3>& centre, double scale, int threads) {
  const std::array<double, kMonomialSums> sums = sum_monomials(samples, centre, 1.0 / scale, threads);
  return moments_from_sums(sums.data(), samples.cols(), centre, scale);
}

// The 3-D kernel with float accumulators, as a microcontroller accumulates (precision=float): one sequential
// sum per monomial, sample after sample, in float; the sums are then widened exactly to double.
Moments<3> accumulate_moments_3d_float(const Samples<3>& samples, const Vector<3>& centre, double scale) {
  using Scalar = float;
  const Scalar inv = Scalar(1) / static_cast<Scalar>(scale);
  const Scalar cx = static_cast<Scalar>(centre(0)), cy = static_cast<Scalar>(centre(1)),
               cz = static_cast<Scalar>(centre(2));
  // One accumulator per monomial; no allocation, no branches.
  Scalar s[kMonomialSums] = {};
  const double* p = samples.data();
  for (Eigen::Index i = 0; i < samples.cols(); ++i) {
    const Scalar x = (static_cast<Scalar>(p[3 * i]) - cx) * inv, y = (static_cast<Scalar>(p[3 * i + 1]) - cy) * inv,
                 z = (static_cast<Scalar>(p[3 * i + 2]) - cz) * inv;
    const Scalar xx = x * x, yy = y * y, zz = z * z, xy = x * y, xz = x * z, yz = y * z;
    s[0] += x, s[1] += y, s[2] += z;
    s[3] += xx, s[4] += xy, s[5] += xz, s[6] += yy, s[7] += yz, s[8] += zz;
    s[9] += xx * x, s[10] += xx * y, s[11] += xx * z, s[12] += xy * y, s[13] += xy * z;
    s[14] += xz * z, s[15] += yy * y, s[16] += yy * z, s[17] += yz * z, s[18] += zz * z;
    s[19] += xx * xx, s[20] += xx * xy, s[21] += xx * xz, s[22] += xx * yy, s[23] += xx * yz;
    s[24] += xx * zz, s[25] += xy * yy, s[26] += xy * yz, s[27] += xy * zz, s[28] += xz * zz;
    s[29] += yy * yy, s[30] += yy * yz, s[31] += yy * zz, s[32] += yz * zz, s[33] += zz * zz;
  }
  return moments_from_sums(s, samples.cols(), centre, scale);
}

template <class Scalar>
Moments<2> accumulate_moments_2d_in(const Samples<2>& samples, const Vector<2>& centre, double scale) {
  Moments<2> m;
  m.centre = centre;
  m.scale = scale;
  m.count = static_cast<double>(samples.cols());
  const Scalar inv = Scalar(1) / static_cast<Scalar>(scale);
  const Scalar cx = static_cast<Scalar>(centre(0)), cy = static_cast<Scalar>(centre(1));
  Scalar s[5][5] = {};
  for (Eigen::Index i = 0; i < samples.cols(); ++i) {
    const Scalar x = (static_cast<Scalar>(samples(0, i)) - cx) * inv,
                 y = (static_cast<Scalar>(samples(1, i)) - cy) * inv;
    Scalar xa = 1;
    for (int a = 0; a <= 4; ++a) {
      Scalar yb = 1;
      for (int b = 0; a + b <= 4; ++b) {
        s[a][b] += xa * yb;
        yb *= y;
      }
      xa *= x;
    }
  }
  for (int a = 0; a <= 4; ++a) {
    for (int b = 0; a + b <= 4; ++b) m.sums[static_cast<std::size_t>(25 * a + 5 * b)] = s[a][b];
  }
  return m;
}

template <>
Moments<3> accumulate_moments<3>(const Samples<3>& samples, const Vector<3>& centre, double scale) {
  return accumulate_moments_3d(samples, centre, scale, 1);
}

template <>
Moments<2> accumulate_moments<2>(const Samples<2>& samples, const Vector<2>& centre, double scale) {
  return accumulate_moments_2d_in<double>(samples, centre, scale);
}

template <int Dim>
Moments<Dim> accumulate_moments(const Samples<Dim>& samples, const Vector<Dim>& centre, double scale,
                                Precision precision, int threads) {
  if constexpr (Dim == 3) {
    if (precision == Precision::kDouble) return accumulate_moments_3d(samples, centre, scale, threads);
    return accumulate_moments_3d_float(samples, centre, scale);
  } else {
    if (precision == Precision::kDouble) return accumulate_moments_2d_in<double>(samples, centre, scale);
    return accumulate_moments_2d_in<float>(samples, centre, scale);
  }
}

// recentred in the arithmetic type Scalar (float for precision=float, as the firmware would recentre).
template <class Scalar, int Dim>
Moments<Dim> recentred_in(const Moments<Dim>& m, const Vector<Dim>& centre, double scale) {
  // x' = alpha x + beta for the new coordinates, expanded per axis with the binomial theorem.
  static constexpr Scalar binomial[5][5] = {{1}, {1, 1}, {1, 2, 1}, {1, 3, 3, 1}, {1, 4, 6, 4, 1}};
  const Scalar alpha = static_cast<Scalar>(m.scale) / static_cast<Scalar>(scale);
  Scalar beta[3] = {0, 0, 0};
  for (int j = 0; j < Dim; ++j) {
    beta[j] = (static_cast<Scalar>(m.centre(j)) - static_cast<Scalar>(centre(j))) / static_cast<Scalar>(scale);
  }
  // powers[j][e] = beta_j^e, alpha_powers[e] = alpha^e
  Scalar powers[3][5], alpha_powers[5];
  for (int j = 0; j < 3; ++j) {
    powers[j][0] = 1;
    for (int e = 1; e < 5; ++e) powers[j][e] = powers[j][e - 1] * beta[j];
  }
  alpha_powers[0] = 1;
  for (int e = 1; e < 5; ++e) alpha_powers[e] = alpha_powers[e - 1] * alpha;
  Moments<Dim> out;
  out.centre = centre;
  out.scale = scale;
  out.count = m.count;
  const int c_max = Dim == 3 ? 4 : 0;
  for (int a = 0; a <= 4; ++a) {
    for (int b = 0; a + b <= 4; ++b) {
      for (int c = 0; a + b + c <= 4 && c <= c_max; ++c) {
        Scalar total = 0;
        for (int i = 0; i <= a; ++i) {
          for (int j = 0; j <= b; ++j) {
            for (int k = 0; k <= c; ++k) {
              total += binomial[a][i] * binomial[b][j] * binomial[c][k] * alpha_powers[i + j + k] * powers[0][a - i] *
                       powers[1][b - j] * powers[2][c - k] * static_cast<Scalar>(m(i, j, k));
            }
          }
        }
        out.sums[static_cast<std::size_t>(25 * a + 5 * b + c)] = total;
      }
    }
  }
  return out;
}

// recentred in double, one axis at a time. x' = alpha x + beta_j on axis j maps its powers triangularly,
// x'^a = sum_i binomial(a, i) alpha^i beta_j^(a - i) x^i, and the map of the monomials x^a y^b z^c is the
// product of the three axes' maps, so it is applied axis by axis: 3 x 35 sums of at most 5 terms instead of
// the 210 terms of the full expansion (recentred_in, which precision=float keeps, as its firmware would
// compute). The same sums in another order: the last bits differ from the full expansion's.
template <int Dim>
Moments<Dim> recentred_by_axis(const Moments<Dim>& m, const Vector<Dim>& centre, double scale) {
  static constexpr double binomial[5][5] = {{1}, {1, 1}, {1, 2, 1}, {1, 3, 3, 1}, {1, 4, 6, 4, 1}};
  const double alpha = m.scale / scale;
  double alpha_powers[5];
  alpha_powers[0] = 1.0;
  for (int e = 1; e < 5; ++e) alpha_powers[e] = alpha_powers[e - 1] * alpha;
  // axis_map[j][a][i]: the coefficient of x_j^i in x_j'^a.
  double axis_map[Dim][5][5] = {};
  for (int j = 0; j < Dim; ++j) {
    const double beta = (m.centre(j) - centre(j)) / scale;
    double beta_powers[5];
    beta_powers[0] = 1.0;
    for (int e = 1; e < 5; ++e) beta_powers[e] = beta_powers[e - 1] * beta;
    for (int a = 0; a <= 4; ++a) {
      for (int i = 0; i <= a; ++i) axis_map[j][a][i] = binomial[a][i] * alpha_powers[i] * beta_powers[a - i];
    }
  }
  // Ping-pong between two arrays, each pass writing every sum of degree <= 4 (the others stay zero); the
  // axis a compile-time constant, so that the index arithmetic folds.
  std::array<double, 125> first = m.sums, second{};
  const auto map_axis = [&]<int axis>(const std::array<double, 125>& in, std::array<double, 125>& out) {
    constexpr int c_max = Dim == 3 ? 4 : 0;
    for (int a = 0; a <= 4; ++a) {
      for (int b = 0; a + b <= 4; ++b) {
        for (int c = 0; a + b + c <= 4 && c <= c_max; ++c) {
          const int e = axis == 0 ? a : axis == 1 ? b : c;
          // The stride of the mapped exponent in `sums` and the index of its zeroth power.
          constexpr int stride = axis == 0 ? 25 : axis == 1 ? 5 : 1;
          const int base = 25 * a + 5 * b + c - stride * e;
          double total = 0.0;
          for (int i = 0; i <= e; ++i) total += axis_map[axis][e][i] * in[static_cast<std::size_t>(base + stride * i)];
          out[static_cast<std::size_t>(25 * a + 5 * b + c)] = total;
        }
      }
    }
  };
  Moments<Dim> result;
  if constexpr (Dim == 3) {
    map_axis.template operator()<2>(first, second);
    map_axis.template operator()<1>(second, first);
    map_axis.template operator()<0>(first, second);
    result.sums = second;
  } else {
    map_axis.template operator()<1>(first, second);
    map_axis.template operator()<0>(second, first);
    result.sums = first;
  }
  result.centre = centre;
  result.scale = scale;
  result.count = m.count;
  return result;
}

template <int Dim>
Moments<Dim> recentred(const Moments<Dim>& m, const Vector<Dim>& centre, double scale) {
  return recentred_by_axis<Dim>(m, centre, scale);
}

// precision=float after the float moment pass: the mean, the variance and the recentring in float too.
template <int Dim>
void normalise_in_float(const Samples<Dim>& samples, const Moments<Dim>& raw, const Vector<Dim>& shift,
                        Moments<Dim>& moments) {
  Vector<Dim> mean_offset;
  float variance = 0.0f;
  for (int j = 0; j < Dim; ++j) {
    const int e[3] = {j == 0, j == 1, j == 2};
    const float mean = static_cast<float>(raw(e[0], e[1], e[2])) / static_cast<float>(raw.count);
    const float second = static_cast<float>(raw(2 * e[0], 2 * e[1], 2 * e[2])) / static_cast<float>(raw.count);
    mean_offset(j) = mean;
    variance += second - mean * mean;
  }
  const double scale = variance > 0.0f ? static_cast<double>(std::sqrt(variance)) : 1.0;
  // The centre as a float holds it (the firmware's), so that offset = centre + scale b is what it computes.
  const Vector<Dim> centre = (shift + mean_offset).template cast<float>().template cast<double>();
  moments = recentred_in<float, Dim>(raw, centre, scale);
  if (!(variance > 0.0f)) moments.scale = (samples.colwise() - shift).cwiseAbs().maxCoeff();  // as in double
}

template <int Dim>
bool normalise_raw_moments(const Moments<Dim>& raw, Moments<Dim>& moments) {
  Vector<Dim> mean_offset, second;
  for (int j = 0; j < Dim; ++j) {
    const int e[3] = {j == 0, j == 1, j == 2};
    mean_offset(j) = raw(e[0], e[1], e[2]) / raw.count;
    second(j) = raw(2 * e[0], 2 * e[1], 2 * e[2]) / raw.count;
  }
  const double variance = (second - mean_offset.cwiseAbs2()).sum();
  const double scale = variance > 0.0 ? std::sqrt(variance) : 1.0;
  moments = recentred<Dim>(raw, Vector<Dim>(raw.centre + mean_offset), scale);
  return variance > 0.0;
}

template <int Dim>
bool normalised_moments(const Samples<Dim>& samples, Moments<Dim>& moments) {
  return normalised_moments<Dim>(samples, moments, Precision::kDouble);
}

template <int Dim>
bool normalised_moments(const Samples<Dim>& samples, Moments<Dim>& moments, Precision precision, int threads) {
  const Vector<Dim> shift = samples.col(0);
  const Moments<Dim> raw = accumulate_moments<Dim>(samples, shift, 1.0, precision, threads);
  if (!std::all_of(raw.sums.begin(), raw.sums.end(), [](double x) { return std::isfinite(x); })) {
    if (!samples.allFinite()) return false;
    // Finite samples whose fourth powers overflow: normalise first, in two more passes.
    Vector<Dim> centre;
    double scale = 1.0;
    centre_and_scale<Dim>(samples, centre, scale);
    moments = accumulate_moments<Dim>(samples, centre, scale, precision, threads);
    return true;
  }
  if (precision == Precision::kFloat) {
    normalise_in_float<Dim>(samples, raw, shift, moments);
    return true;
  }
  if (!normalise_raw_moments<Dim>(raw, moments)) {
    // A constant recording (the check reports it), or readings so small that their squares underflow: then
    // the spread is the largest difference from the first sample (one more pass, on this failing path only),
    // which the check reports as below its representable range.
    moments.scale = (samples.colwise() - shift).cwiseAbs().maxCoeff();
  }
  return true;
}

template <int Dim>
QuadricMatrix<Dim> quadric_scatter(const Moments<Dim>& m, double noise_variance) {
  const auto& terms = phi_terms<Dim>();
  const auto h = hermite(noise_variance);
  // Adjusted moment of x^a y^b z^c: sum over the Hermite expansion of each factor.
  const auto moment = [&](int a, int b, int c) {
    if (noise_variance == 0.0) return m(a, b, c);
    double total = 0.0;
    for (int i = 0; i <= a; ++i) {
      for (int j = 0; j <= b; ++j) {
        for (int k = 0; k <= c; ++k) {
          const double w = h[a][i] * h[b][j] * h[c][k];
          if (w != 0.0) total += w * m(i, j, k);
        }
      }
    }
    return total;
  };
  // Each adjusted moment once (35 in 3-D), though the 55 entries of S read several twice or more.
  std::array<double, 125> adjusted{};
  const std::array<double, 125>* sums = &m.sums;
  if (noise_variance != 0.0) {
    constexpr int c_max = Dim == 3 ? 4 : 0;
    for (int a = 0; a <= 4; ++a) {
      for (int b = 0; a + b <= 4; ++b) {
        for (int c = 0; a + b + c <= 4 && c <= c_max; ++c) {
          adjusted[static_cast<std::size_t>(25 * a + 5 * b + c)] = moment(a, b, c);
        }
      }
    }
    sums = &adjusted;
  }
  QuadricMatrix<Dim> s;
  for (int i = 0; i < kQuadricSize<Dim>; ++i) {
    for (int k = i; k < kQuadricSize<Dim>; ++k) {
      const auto& u = terms[i];
      const auto& v = terms[k];
      const int a = u.exponent[0] + v.exponent[0], b = u.exponent[1] + v.exponent[1], c = u.exponent[2] + v.exponent[2];
      s(i, k) = s(k, i) = u.coefficient * v.coefficient * (*sums)[static_cast<std::size_t>(25 * a + 5 * b + c)];
    }
  }
  return s;
}

template <int Dim>
QuadricMatrix<Dim> affine_quadric_map(const Matrix<Dim>& a, const Vector<Dim>& c) {
  constexpr int n = kQuadricSize<Dim>;
  QuadricMatrix<Dim> t = QuadricMatrix<Dim>::Zero();
  // Row `row` += factor * (g.x + g0)(h.x + h0), written in the phi basis.
  const auto add_product = [&](int row, const Vector<Dim>& g, double g0, const Vector<Dim>& h, double h0,
                               double factor) {
    for (int m = 0; m < Dim; ++m) t(row, m) += factor * g(m) * h(m);
    for (int m = 0; m < Dim; ++m) {
      for (int q = m + 1; q < Dim; ++q)
        t(row, offdiagonal_index<Dim>(m, q)) += factor * 0.5 * (g(m) * h(q) + g(q) * h(m));
    }
    for (int m = 0; m < Dim; ++m) t(row, n - 1 - Dim + m) += factor * (g0 * h(m) + h0 * g(m));
    t(row, n - 1) += factor * g0 * h0;
  };
  for (int j = 0; j < Dim; ++j) add_product(j, a.row(j).transpose(), c(j), a.row(j).transpose(), c(j), 1.0);
  for (int j = 0; j < Dim; ++j) {
    for (int l = j + 1; l < Dim; ++l) {
      add_product(offdiagonal_index<Dim>(j, l), a.row(j).transpose(), c(j), a.row(l).transpose(), c(l), 2.0);
    }
  }
  for (int j = 0; j < Dim; ++j) {
    for (int m = 0; m < Dim; ++m) t(n - 1 - Dim + j, n - 1 - Dim + m) = a(j, m);
    t(n - 1 - Dim + j, n - 1) = c(j);
  }
  t(n - 1, n - 1) = 1.0;
  return t;
}

template <int Dim>
void split_quadric(const QuadricVector<Dim>& theta, Matrix<Dim>& a, Vector<Dim>& p, double& d) {
  constexpr int n = kQuadricSize<Dim>;
  for (int j = 0; j < Dim; ++j) a(j, j) = theta(j);
  for (int j = 0; j < Dim; ++j) {
    for (int l = j + 1; l < Dim; ++l) a(j, l) = a(l, j) = theta(offdiagonal_index<Dim>(j, l));
  }
  p = theta.template segment<Dim>(n - 1 - Dim);
  d = theta(n - 1);
}

template <int Dim>
QuadricVector<Dim> join_quadric(const Matrix<Dim>& a, const Vector<Dim>& p, double d) {
  constexpr int n = kQuadricSize<Dim>;
  QuadricVector<Dim> theta;
  for (int j = 0; j < Dim; ++j) theta(j) = a(j, j);
  for (int j = 0; j < Dim; ++j) {
    for (int l = j + 1; l < Dim; ++l) theta(offdiagonal_index<Dim>(j, l)) = 0.5 * (a(j, l) + a(l, j));
  }
  theta.template segment<Dim>(n - 1 - Dim) = p;
  theta(n - 1) = d;
  return theta;
}

template <int Dim>
Matrix<Dim> second_moments(const Moments<Dim>& m) {
  Matrix<Dim> s;
  for (int j = 0; j < Dim; ++j) {
    for (int l = 0; l < Dim; ++l) {
      int e[3] = {0, 0, 0};
      ++e[j];
      ++e[l];
      s(j, l) = m(e[0], e[1], e[2]);
    }
  }
  return s;
}

template <int Dim>
std::string ellipsoid_from_quadric(const QuadricVector<Dim>& theta, const Moments<Dim>& moments,
                                   Calibration<Dim>& calibration) {
  if (!theta.allFinite()) return "the fit produced non-finite quadric coefficients";
  Matrix<Dim> a;
  Vector<Dim> p;
  double d = 0.0;
  split_quadric<Dim>(theta, a, p, d);
  const Eigen::SelfAdjointEigenSolver<Matrix<Dim>> eig(a);
  const Vector<Dim> lambda = eig.eigenvalues();
  const double largest = lambda.cwiseAbs().maxCoeff();
  if (!(largest > 0.0) || lambda.minCoeff() * lambda.maxCoeff() <= 0.0 ||
      lambda.cwiseAbs().minCoeff() < 1e-12 * largest) {
    return fmt::format(
        "the fitted quadric is not an ellipsoid (its shape matrix has eigenvalues {:.3g} .. {:.3g}): "
        "the data do not determine an ellipsoid; more coverage or less noise is needed",
        lambda.minCoeff(), lambda.maxCoeff());
  }
  // Centre b = -A^{-1} p / 2 and k = b^T A b - d, solved through the eigendecomposition (no inverse).
  const Vector<Dim> b = -0.5 * (eig.eigenvectors() * (eig.eigenvectors().transpose() * p).cwiseQuotient(lambda));
  const double k = b.dot(a * b) - d;
  const Vector<Dim> g = lambda / k;
  if (!(g.minCoeff() > 0.0) || !g.allFinite()) {
    return fmt::format(
        "the fitted quadric is not an ellipsoid (A/k has eigenvalues {:.3g} .. {:.3g}): an imaginary "
        "or degenerate quadric",
        g.minCoeff(), g.maxCoeff());
  }
  // Back to raw coordinates y = centre + scale x: (y - o)^T M (y - o) = 1.
  calibration.offset = moments.centre + moments.scale * b;
  const Matrix<Dim> metric =
      eig.eigenvectors() * (g / (moments.scale * moments.scale)).asDiagonal() * eig.eigenvectors().transpose();
  calibration.compensation_matrix = compensation_from_metric<Dim>(metric, CanonicalForm::kUpperTriangular);
  calibration.field_norm = 1.0;
  return {};
}

#define MAGBENCH_INSTANTIATE(D)                                                                           \
  template void centre_and_scale<D>(const Samples<D>&, Vector<D>&, double&);                              \
  template Moments<D> recentred<D>(const Moments<D>&, const Vector<D>&, double);                          \
  template bool normalised_moments<D>(const Samples<D>&, Moments<D>&);                                    \
  template bool normalise_raw_moments<D>(const Moments<D>&, Moments<D>&);                                 \
  template bool normalised_moments<D>(const Samples<D>&, Moments<D>&, Precision, int);                    \
  template Moments<D> accumulate_moments<D>(const Samples<D>&, const Vector<D>&, double, Precision, int); \
  template QuadricMatrix<D> quadric_scatter<D>(const Moments<D>&, double);                                \
  template QuadricMatrix<D> affine_quadric_map<D>(const Matrix<D>&, const Vector<D>&);                    \
  template void split_quadric<D>(const QuadricVector<D>&, Matrix<D>&, Vector<D>&, double&);               \
  template QuadricVector<D> join_quadric<D>(const Matrix<D>&, const Vector<D>&, double);                  \
  template Matrix<D> second_moments<D>(const Moments<D>&);                                                \
  template std::string ellipsoid_from_quadric<D>(const QuadricVector<D>&, const Moments<D>&, Calibration<D>&);
MAGBENCH_INSTANTIATE(2)
MAGBENCH_INSTANTIATE(3)
#undef MAGBENCH_INSTANTIATE

}  // namespace magbench
