// matrix_alg.cpp @6c082e829e7cacd2aa4aa87eb36f2e2cbd794a74 (ArduPilot AP_Math): the two inverses the compass
// calibrator uses, in single precision and in the firmware's operation order (declared in ardupilot_fit.hpp;
// compiled with -ffp-contract=off like it).
#include <cfloat>
#include <cmath>
#include <utility>
#include <vector>

#include "magbench/solvers/ardupilot_fit.hpp"

namespace magbench::ardupilot {
namespace {

// inverse4x4's cofactors (matrix_alg, gluInvertMatrix): entry k is the sum, left to right, of six signed
// triple products m[a] * m[b] * m[c], each multiplied in that order.
struct Term {
  signed char sign, a, b, c;
};
constexpr Term kCofactors[16][6] = {
    {{+1, 5, 10, 15}, {-1, 5, 11, 14}, {-1, 9, 6, 15}, {+1, 9, 7, 14}, {+1, 13, 6, 11}, {-1, 13, 7, 10}},
    {{-1, 1, 10, 15}, {+1, 1, 11, 14}, {+1, 9, 2, 15}, {-1, 9, 3, 14}, {-1, 13, 2, 11}, {+1, 13, 3, 10}},
    {{+1, 1, 6, 15}, {-1, 1, 7, 14}, {-1, 5, 2, 15}, {+1, 5, 3, 14}, {+1, 13, 2, 7}, {-1, 13, 3, 6}},
    {{-1, 1, 6, 11}, {+1, 1, 7, 10}, {+1, 5, 2, 11}, {-1, 5, 3, 10}, {-1, 9, 2, 7}, {+1, 9, 3, 6}},
    {{-1, 4, 10, 15}, {+1, 4, 11, 14}, {+1, 8, 6, 15}, {-1, 8, 7, 14}, {-1, 12, 6, 11}, {+1, 12, 7, 10}},
    {{+1, 0, 10, 15}, {-1, 0, 11, 14}, {-1, 8, 2, 15}, {+1, 8, 3, 14}, {+1, 12, 2, 11}, {-1, 12, 3, 10}},
    {{-1, 0, 6, 15}, {+1, 0, 7, 14}, {+1, 4, 2, 15}, {-1, 4, 3, 14}, {-1, 12, 2, 7}, {+1, 12, 3, 6}},
    {{+1, 0, 6, 11}, {-1, 0, 7, 10}, {-1, 4, 2, 11}, {+1, 4, 3, 10}, {+1, 8, 2, 7}, {-1, 8, 3, 6}},
    {{+1, 4, 9, 15}, {-1, 4, 11, 13}, {-1, 8, 5, 15}, {+1, 8, 7, 13}, {+1, 12, 5, 11}, {-1, 12, 7, 9}},
    {{-1, 0, 9, 15}, {+1, 0, 11, 13}, {+1, 8, 1, 15}, {-1, 8, 3, 13}, {-1, 12, 1, 11}, {+1, 12, 3, 9}},
    {{+1, 0, 5, 15}, {-1, 0, 7, 13}, {-1, 4, 1, 15}, {+1, 4, 3, 13}, {+1, 12, 1, 7}, {-1, 12, 3, 5}},
    {{-1, 0, 5, 11}, {+1, 0, 7, 9}, {+1, 4, 1, 11}, {-1, 4, 3, 9}, {-1, 8, 1, 7}, {+1, 8, 3, 5}},
    {{-1, 4, 9, 14}, {+1, 4, 10, 13}, {+1, 8, 5, 14}, {-1, 8, 6, 13}, {-1, 12, 5, 10}, {+1, 12, 6, 9}},
    {{+1, 0, 9, 14}, {-1, 0, 10, 13}, {-1, 8, 1, 14}, {+1, 8, 2, 13}, {+1, 12, 1, 10}, {-1, 12, 2, 9}},
    {{-1, 0, 5, 14}, {+1, 0, 6, 13}, {+1, 4, 1, 14}, {-1, 4, 2, 13}, {-1, 12, 1, 6}, {+1, 12, 2, 5}},
    {{+1, 0, 5, 10}, {-1, 0, 6, 9}, {-1, 4, 1, 10}, {+1, 4, 2, 9}, {+1, 8, 1, 6}, {-1, 8, 2, 5}},
};

// matrix_alg's matrix_multiply: C[i][j] accumulated from zero over k in order.
void multiply(const float* a, const float* b, float* c, int n) {
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      float sum = 0.0f;
      for (int k = 0; k < n; ++k) sum += a[i * n + k] * b[k * n + j];
      c[i * n + j] = sum;
    }
  }
}

}  // namespace

bool inverse4x4(const float* m, float* out) {
  float inv[16];
  for (int k = 0; k < 16; ++k) {
    // Row k of kCofactors is the firmware's statement for inv[k] (it writes them in the order 0, 4, 8, 12, 1, ...).
    const Term* t = kCofactors[k];
    float sum = 0.0f;
    for (int i = 0; i < 6; ++i) {
      const float product = m[t[i].a] * m[t[i].b] * m[t[i].c];
      sum = i == 0 ? (t[i].sign > 0 ? product : -product) : (t[i].sign > 0 ? sum + product : sum - product);
    }
    inv[k] = sum;
  }
  float det = m[0] * inv[0] + m[1] * inv[4] + m[2] * inv[8] + m[3] * inv[12];
  if (std::fabs(det) < FLT_EPSILON || std::isinf(det)) return false;  // is_zero(det) || isinf(det)
  det = 1.0f / det;
  for (int k = 0; k < 16; ++k) out[k] = inv[k] * det;
  return true;
}

bool inverse_lu(const float* a, float* out, int n) {
  // mat_inverseN: A P = L U with mat_pivot's permutation, inv = U^-1 L^-1 P.
  std::vector<float> p(n * n, 0.0f), l(n * n, 0.0f), u(n * n, 0.0f), l_inv(n * n, 0.0f), u_inv(n * n, 0.0f);
  // mat_pivot: for column i, the row j >= i of the largest |A[j][i]| of the original A (the strict '>' keeps
  // the first), swapped into row i of the permutation built so far.
  for (int i = 0; i < n; ++i) p[i * n + i] = 1.0f;
  for (int i = 0; i < n; ++i) {
    int max_j = i;
    for (int j = i; j < n; ++j) {
      if (std::fabs(a[j * n + i]) > std::fabs(a[max_j * n + i])) max_j = j;
    }
    if (max_j != i) {
      for (int k = 0; k < n; ++k) std::swap(p[i * n + k], p[max_j * n + k]);
    }
  }
  std::vector<float> ap(n * n);
  multiply(p.data(), a, ap.data(), n);
  for (int i = 0; i < n; ++i) l[i * n + i] = 1.0f;
  // mat_LU_decompose (Doolittle, column by column; the diagonal of L is recomputed as x / x).
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      if (j <= i) {
        float v = ap[j * n + i];
        for (int k = 0; k < j; ++k) v -= l[j * n + k] * u[k * n + i];
        u[j * n + i] = v;
      }
      if (j >= i) {
        float v = ap[j * n + i];
        for (int k = 0; k < i; ++k) v -= l[j * n + k] * u[k * n + i];
        l[j * n + i] = v / u[i * n + i];
      }
    }
  }
  // mat_forward_sub: L Y = I, column by column.
  for (int i = 0; i < n; ++i) {
    l_inv[i * n + i] = 1.0f / l[i * n + i];
    for (int j = i + 1; j < n; ++j) {
      float v = l_inv[j * n + i];
      for (int k = i; k < j; ++k) v -= l[j * n + k] * l_inv[k * n + i];
      l_inv[j * n + i] = v / l[j * n + j];
    }
  }
  // mat_back_sub: U Y = I, from the last column.
  for (int i = n - 1; i >= 0; --i) {
    u_inv[i * n + i] = 1.0f / u[i * n + i];
    for (int j = i - 1; j >= 0; --j) {
      float v = u_inv[j * n + i];
      for (int k = i; k > j; --k) v -= u[j * n + k] * u_inv[k * n + i];
      u_inv[j * n + i] = v / u[j * n + j];
    }
  }
  std::vector<float> unpivoted(n * n);
  multiply(u_inv.data(), l_inv.data(), unpivoted.data(), n);
  multiply(unpivoted.data(), p.data(), out, n);
  bool finite = true;
  for (int k = 0; k < n * n; ++k) finite = finite && std::isfinite(out[k]);
  return finite;
}

}  // namespace magbench::ardupilot
