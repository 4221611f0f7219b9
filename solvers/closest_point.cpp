#include "magbench/solvers/closest_point.hpp"

#include <algorithm>
#include <cmath>

namespace magbench {

template <int Dim>
bool closest_point(const Vector<Dim>& sigma, const Vector<Dim>& d, ClosestPoint<Dim>& out) {
  const Vector<Dim> s2 = sigma.cwiseAbs2();
  const Vector<Dim> sd = sigma.cwiseProduct(d).cwiseAbs();
  // Bracket: every term <= 1 at the root gives mu <= s2_k - sd_k; some term >= 1/Dim gives the lower end.
  double mu = (s2 - sd).minCoeff();
  const double lower = (s2 - std::sqrt(double(Dim)) * sd).minCoeff();
  bool degenerate = false;
  for (int iteration = 0; iteration < 100; ++iteration) {
    double f = -1.0, slope = 0.0;
    for (int k = 0; k < Dim; ++k) {
      const double gap = s2(k) - mu;
      if (sd(k) == 0.0) continue;
      const double term = sd(k) / gap;
      f += term * term;
      slope += 2.0 * term * term / gap;
    }
    if (f < 0.0 && iteration == 0) {
      degenerate = true;  // inside, on the shortest axis' plane: the closest point is off that plane
      break;
    }
    const double step = f / slope;
    mu = std::max(mu - step, lower);
    if (!(std::abs(step) > 1e-15 * std::max(std::abs(mu), s2(Dim - 1)))) break;
  }
  Vector<Dim>& m = out.normal;
  Vector<Dim>& e = out.offset;
  if (!degenerate) {
    m = d.cwiseQuotient(s2 - Vector<Dim>::Constant(mu));
    e = -mu * m;
    out.distance = -mu * m.norm();
    out.mu = mu;
  } else {
    Vector<Dim> w = sigma.cwiseProduct(d).cwiseQuotient(s2 - Vector<Dim>::Constant(s2(Dim - 1)));
    w(Dim - 1) = std::sqrt(std::max(0.0, 1.0 - w.template head<Dim - 1>().squaredNorm()));
    e = d - sigma.cwiseProduct(w);
    m = -e;
    out.distance = -e.norm();
    out.mu = s2(Dim - 1);
  }
  return m.norm() > 0.0 && std::isfinite(out.distance);
}

template <int Dim>
bool closest_points(const Vector<Dim>& sigma, ClosestPointBatch<Dim>& b, int* fallbacks) {
  constexpr int B = kClosestPointBatch;
  double s2[Dim];
  for (int k = 0; k < Dim; ++k) s2[k] = sigma(k) * sigma(k);
  const double s2_min = s2[Dim - 1];
  const double sqrt_dim = std::sqrt(double(Dim));
  alignas(64) double sd[Dim][B];
  alignas(64) double lower[B], upper[B];
  alignas(64) double mu[B];
  alignas(64) double miss[B];  // > 0 (or NaN) where the last round's test failed
  for (int i = 0; i < B; ++i) {
    double lo = s2[0], up = s2[0];
    for (int k = 0; k < Dim; ++k) {
      sd[k][i] = std::abs(sigma(k) * b.d[k][i]);
      lo = std::min(lo, s2[k] - sqrt_dim * sd[k][i]);
      up = std::min(up, s2[k] - sd[k][i]);
    }
    lower[i] = lo;
    upper[i] = up;
    mu[i] = std::min(std::max(b.mu[i], lo), up);
  }
  // Each round evaluates f, f' and f'' at every lane's mu, tests whether the Newton step from there leaves
  // an error below the tolerance (second order), and takes the psi step, clamped into the bracket; the
  // rounds stop when every lane passed. The same arithmetic in every lane (no branch), so it vectorises;
  // a lane whose arithmetic is not finite (the off-plane case, a sample at the centre) never passes.
  for (int round = 0; round < kClosestPointIterations; ++round) {
    double excess = 0.0;  // the sum of the lanes' misses: 0 once every lane passed, NaN if one is not finite
    for (int i = 0; i < B; ++i) {
      const double at = mu[i];
      double s = 0.0, f1 = 0.0, f2 = 0.0;  // f = s - 1, f' = 2 f1, f'' = 6 f2
      for (int k = 0; k < Dim; ++k) {
        const double inv = 1.0 / (s2[k] - at);
        const double t = sd[k][i] * inv;
        const double t2 = t * t;
        s += t2;
        f1 += t2 * inv;
        f2 += t2 * inv * inv;
      }
      const double step = (s - 1.0) / (2.0 * f1);       // Newton on f
      const double left = 1.5 * f2 / f1 * step * step;  // the error after it, (f'' / 2 f') step^2
      miss[i] = std::max(left - 1e-16 * std::max(std::abs(at), s2_min), 0.0);
      excess += miss[i];
      // psi / psi' = (f / f') 2 s / (1 + sqrt(s)): the same step to first order, exact on a sphere.
      mu[i] = std::min(std::max(at - step * (2.0 * s / (1.0 + std::sqrt(s))), lower[i]), upper[i]);
    }
    if (excess == 0.0) break;
  }
  for (int i = 0; i < B; ++i) {
    double length2 = 0.0;
    for (int k = 0; k < Dim; ++k) {
      const double m = b.d[k][i] / (s2[k] - mu[i]);
      b.normal[k][i] = m;
      b.offset[k][i] = -mu[i] * m;
      length2 += m * m;
    }
    b.distance[i] = -mu[i] * std::sqrt(length2);
    b.mu[i] = mu[i];
  }
  bool defined = true;
  int handed = 0;
  for (int i = 0; i < B; ++i) {
    if (miss[i] == 0.0 && std::isfinite(b.distance[i])) {
      double length2 = 0.0;
      for (int k = 0; k < Dim; ++k) length2 += b.normal[k][i] * b.normal[k][i];
      if (length2 > 0.0) continue;
    }
    ++handed;
    Vector<Dim> d;
    for (int k = 0; k < Dim; ++k) d(k) = b.d[k][i];
    ClosestPoint<Dim> point;
    defined = closest_point<Dim>(sigma, d, point) && defined;
    for (int k = 0; k < Dim; ++k) {
      b.normal[k][i] = point.normal(k);
      b.offset[k][i] = point.offset(k);
    }
    b.distance[i] = point.distance;
    b.mu[i] = point.mu;
  }
  if (fallbacks != nullptr) *fallbacks += handed;
  return defined;
}

template bool closest_point<2>(const Vector<2>&, const Vector<2>&, ClosestPoint<2>&);
template bool closest_point<3>(const Vector<3>&, const Vector<3>&, ClosestPoint<3>&);
template bool closest_points<2>(const Vector<2>&, ClosestPointBatch<2>&, int*);
template bool closest_points<3>(const Vector<3>&, ClosestPointBatch<3>&, int*);

}  // namespace magbench
