#include "solvers/moments.hpp"

#include <cmath>

namespace magbench {

int QuarticMoments::monomial_index(int a, int b, int c) {
  // Monomials of degree below d: C(d + 2, 3). Within degree d, order by decreasing a, then decreasing b.
  const int d = a + b + c;
  const int before = d * (d + 1) * (d + 2) / 6;
  const int rest = d - a;  // b + c
  const int within = rest * (rest + 1) / 2 + (rest - b);
  return before + within;
}

void centre_and_scale(const Samples<3>& samples, Vector3& centre, double& scale) {
  centre = samples.rowwise().mean();
  double spread = 0.0;
  for (Eigen::Index i = 0; i < samples.cols(); ++i) spread += (samples.col(i) - centre).squaredNorm();
  scale = std::sqrt(spread / static_cast<double>(samples.cols()));
  if (!(scale > 0.0)) scale = 1.0;
}

QuarticMoments accumulate_moments(const Samples<3>& samples, const Vector3& centre, double scale) {
  QuarticMoments m;
  m.centre = centre;
  m.scale = scale;
  m.count = samples.cols();
  const double inv = 1.0 / scale;
  // Accumulate in local variables (registers), one per monomial, then store: the loop vectorises.
  double s[35] = {};
  const double* p = samples.data();
  for (Eigen::Index i = 0; i < samples.cols(); ++i) {
    const double x = (p[3 * i] - centre(0)) * inv;
    const double y = (p[3 * i + 1] - centre(1)) * inv;
    const double z = (p[3 * i + 2] - centre(2)) * inv;
    const double xx = x * x, yy = y * y, zz = z * z, xy = x * y, xz = x * z, yz = y * z;
    // degree 0, 1
    s[0] += 1.0;
    s[1] += x; s[2] += y; s[3] += z;
    // degree 2: xx xy xz yy yz zz
    s[4] += xx; s[5] += xy; s[6] += xz; s[7] += yy; s[8] += yz; s[9] += zz;
    // degree 3: xxx xxy xxz xyy xyz xzz yyy yyz yzz zzz
    s[10] += xx * x; s[11] += xx * y; s[12] += xx * z; s[13] += xy * y; s[14] += xy * z;
    s[15] += xz * z; s[16] += yy * y; s[17] += yy * z; s[18] += yz * z; s[19] += zz * z;
    // degree 4: xxxx xxxy xxxz xxyy xxyz xxzz xyyy xyyz xyzz xzzz yyyy yyyz yyzz yzzz zzzz
    s[20] += xx * xx; s[21] += xx * xy; s[22] += xx * xz; s[23] += xx * yy; s[24] += xx * yz;
    s[25] += xx * zz; s[26] += xy * yy; s[27] += xy * yz; s[28] += xy * zz; s[29] += xz * zz;
    s[30] += yy * yy; s[31] += yy * yz; s[32] += yy * zz; s[33] += yz * zz; s[34] += zz * zz;
  }
  for (int k = 0; k < 35; ++k) m.sums[static_cast<std::size_t>(k)] = s[k];
  return m;
}

}  // namespace magbench
