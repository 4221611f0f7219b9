// normal_sums.hpp. Compiled with -ffp-contract=off (CMakeLists.txt), like the moment pass (moment_pass.cpp,
// whose lane scheme this follows), so that no variant fuses a product into its sum.
#include "magbench/solvers/normal_sums.hpp"

#include <cstring>

#include "magbench/solvers/moment_pass.hpp"  // moment_pass_isa_supported: the one CPU query

#if (defined(__x86_64__) || defined(__i386__)) && (defined(__GNUC__) || defined(__clang__))
#define MAGBENCH_NORMAL_SUMS_X86 1
#else
#define MAGBENCH_NORMAL_SUMS_X86 0
#endif

namespace magbench {
namespace {

// Eight lanes as one value (GCC's and clang's generic vectors): two ymm registers on AVX2, four xmm on SSE2,
// the same per-lane IEEE operations.
typedef double Lanes __attribute__((vector_size(kNormalSumsLanes * sizeof(double))));
constexpr int kVectors = kNormalSumsBatch / kNormalSumsLanes;

// By reference: a 64-byte vector returned by value would change the ABI between the variants.
inline __attribute__((always_inline)) void load(Lanes& out, const double* p) { std::memcpy(&out, p, sizeof(out)); }

// Row a (a < P: gradient row a, a = P: the residuals) times row b, for b >= a, into products k = 0, 1, ...
template <int P>
inline __attribute__((always_inline)) void add_rows(double (*lanes)[kNormalSumsLanes], const double* gradients,
                                                    const double* residuals) {
  const auto row = [&](int a) { return a < P ? gradients + a * kNormalSumsBatch : residuals; };
  int k = 0;
  for (int a = 0; a <= P; ++a) {
    const double* ra = row(a);
    Lanes va[kVectors];
    for (int v = 0; v < kVectors; ++v) load(va[v], ra + kNormalSumsLanes * v);
    for (int b = a; b <= P; ++b, ++k) {
      const double* rb = row(b);
      Lanes sum, vb;
      load(sum, lanes[k]);
      for (int v = 0; v < kVectors; ++v) {
        load(vb, rb + kNormalSumsLanes * v);
        sum += va[v] * vb;
      }
      std::memcpy(lanes[k], &sum, sizeof(sum));
    }
  }
}

template <int P>
void add_portable(double (*lanes)[kNormalSumsLanes], const double* gradients, const double* residuals) {
  add_rows<P>(lanes, gradients, residuals);
}

#if MAGBENCH_NORMAL_SUMS_X86
template <int P>
__attribute__((target("avx2"))) void add_avx2(double (*lanes)[kNormalSumsLanes], const double* gradients,
                                              const double* residuals) {
  add_rows<P>(lanes, gradients, residuals);
}
#endif

template <int P>
using AddFunction = void (*)(double (*)[kNormalSumsLanes], const double*, const double*);

template <int P>
AddFunction<P> dispatched() {
#if MAGBENCH_NORMAL_SUMS_X86
  if (moment_pass_isa_supported(MomentPassIsa::kAvx2)) return add_avx2<P>;
#endif
  return add_portable<P>;
}

}  // namespace

template <int P>
void NormalSums<P>::add(const double* gradients, const double* residuals) {
  static const AddFunction<P> function = dispatched<P>();
  function(lanes_, gradients, residuals);
}

template <int P>
void NormalSums<P>::finish(Eigen::Matrix<double, P, P>& hessian, Eigen::Matrix<double, P, 1>& gradient,
                           double& sum_sq) const {
  int k = 0;
  for (int a = 0; a <= P; ++a) {
    for (int b = a; b <= P; ++b, ++k) {
      const double* l = lanes_[k];
      const double sum = ((l[0] + l[1]) + (l[2] + l[3])) + ((l[4] + l[5]) + (l[6] + l[7]));
      if (b < P) {
        hessian(a, b) = hessian(b, a) = sum;
      } else if (a < P) {
        gradient(a) = sum;
      } else {
        sum_sq = sum;
      }
    }
  }
}

template class NormalSums<0>;
template class NormalSums<5>;
template class NormalSums<9>;

}  // namespace magbench
