#include "magbench/solvers/nonlinear.hpp"

#include <cmath>
#include <cstring>

#if (defined(__x86_64__) || defined(__i386__)) && (defined(__GNUC__) || defined(__clang__))
#define MAGBENCH_NONLINEAR_X86 1
#else
#define MAGBENCH_NONLINEAR_X86 0
#endif

#include "magbench/solvers/moment_pass.hpp"  // moment_pass_isa_supported: the one CPU query
#include "magbench/solvers/normal_equations.hpp"
#include "magbench/solvers/registry.hpp"  // the typed struct's default choices for init: the registry's solvers

namespace magbench {
namespace {

// Eight samples as one value (GCC's and clang's generic vectors, as solvers/moment_pass.cpp): two ymm registers
// with AVX2, four xmm with the baseline's SSE2, the same per-lane IEEE operations (no fused multiply-add is
// available to either variant, and square roots and quotients are correctly rounded), so both give the same bits.
typedef double Lanes __attribute__((vector_size(8 * sizeof(double))));
typedef long long LaneMask __attribute__((vector_size(8 * sizeof(long long))));
constexpr int kLanes = 8;
static_assert(kNormalBatch % kLanes == 0, "a batch is whole vectors");

// By reference: a 64-byte vector passed by value would change the ABI between the variants.
inline __attribute__((always_inline)) void load(Lanes& out, const double* p) { std::memcpy(&out, p, sizeof(out)); }
inline __attribute__((always_inline)) void store(double* p, const Lanes& in) { std::memcpy(p, &in, sizeof(in)); }

// Square roots lane by lane (correctly rounded in every variant): the file is compiled with -fno-math-errno
// (CMakeLists.txt), so that this loop becomes the variant's vector square root.
inline __attribute__((always_inline)) void root(Lanes& out, const Lanes& in) {
  double l[kLanes];
  store(l, in);
  for (double& value : l) value = std::sqrt(value);
  load(out, l);
}

// W u and W^T u for upper-triangular W, the terms in the order of the index summed, and |u|^2.
template <int Dim>
inline __attribute__((always_inline)) void times(const Lanes (&w)[Dim][Dim], const Lanes* in, Lanes* out) {
  for (int a = 0; a < Dim; ++a) {
    out[a] = w[a][a] * in[a];
    for (int b = a + 1; b < Dim; ++b) out[a] += w[a][b] * in[b];
  }
}
template <int Dim>
inline __attribute__((always_inline)) void times_transpose(const Lanes (&w)[Dim][Dim], const Lanes* in, Lanes* out) {
  for (int a = 0; a < Dim; ++a) {
    out[a] = w[0][a] * in[0];
    for (int b = 1; b <= a; ++b) out[a] += w[b][a] * in[b];
  }
}
template <int Dim>
inline __attribute__((always_inline)) void squared_norm(const Lanes* in, Lanes& sum) {
  sum = in[0] * in[0];
  for (int a = 1; a < Dim; ++a) sum += in[a] * in[a];
}

// What the per-sample arithmetic reads: W', o', kappa and the residual's form.
template <int Dim>
struct MagnitudeConstants {
  Matrix<Dim> w;
  Vector<Dim> offset;
  double kappa;
  bool squared, weighted;
};

// Each sample's residual in units of the field (the frame's, refinement.hpp), and its gradient over (upper
// entries of C, offset), for a batch of samples at once, eight at a time.
// With the Sampson weight, r = kappa rho / |v|, v = W^T d rho/dx, kappa = the start's mean gain (a constant,
// so r stays in units of the field). Its derivatives, with x = W (y - o), z = W v / |v| and t = W^T q
// (q = d|v|/dx pulled back):
//   dr/dC = p x^T + q z^T,  dr/do = p,  p = kappa (-v / |v| + rho t / |v|^2),  q = kappa rho v / |v|^2.
// y: Dim rows of kNormalBatch; r: one row; gradients (or nullptr): the P rows. False where a residual is
// undefined (a sample at the centre, or a zero weight).
template <int Dim>
inline __attribute__((always_inline)) bool magnitude_batch(const MagnitudeConstants<Dim>& c, const double* y, double* r,
                                                           double* gradients) {
  constexpr int S = kShapeParameters<Dim>;
  Lanes w[Dim][Dim], offset[Dim];
  for (int a = 0; a < Dim; ++a) {
    offset[a] = Lanes{} + c.offset(a);
    for (int b = 0; b < Dim; ++b) w[a][b] = Lanes{} + c.w(a, b);
  }
  const Lanes one = Lanes{} + 1.0, zero = Lanes{};
  LaneMask undefined = LaneMask{};
  for (int first = 0; first < kNormalBatch; first += kLanes) {
    Lanes x[Dim], g[Dim], v[Dim], p[Dim], q[Dim], z[Dim];
    {
      Lanes centred[Dim];
      for (int a = 0; a < Dim; ++a) {
        load(centred[a], y + a * kNormalBatch + first);
        centred[a] -= offset[a];
      }
      times<Dim>(w, centred, x);
    }
    Lanes n, n2;
    squared_norm<Dim>(x, n2);
    root(n, n2);
    undefined |= !(n > zero);  // a sample at the centre: the residual is not differentiable there
    const Lanes inv_n = one / n;
    const Lanes rho = c.squared ? n * n - one : n - one;
    for (int a = 0; a < Dim; ++a) g[a] = c.squared ? 2.0 * x[a] : x[a] * inv_n;
    times_transpose<Dim>(w, g, v);
    Lanes residual;
    if (c.weighted) {
      Lanes nv, nv2;
      squared_norm<Dim>(v, nv2);
      root(nv, nv2);
      undefined |= !(nv > zero);
      const Lanes inv_nv = one / nv;
      residual = c.kappa * rho * inv_nv;
      store(r + first, residual);
      if (gradients == nullptr) continue;
      Lanes u[Dim], dg[Dim], t[Dim];
      for (int a = 0; a < Dim; ++a) u[a] = v[a] * inv_nv;
      times<Dim>(w, u, z);
      if (c.squared) {
        for (int a = 0; a < Dim; ++a) dg[a] = 2.0 * z[a];
      } else {
        Lanes gz = g[0] * z[0];
        for (int a = 1; a < Dim; ++a) gz += g[a] * z[a];
        for (int a = 0; a < Dim; ++a) dg[a] = (z[a] - g[a] * gz) * inv_n;
      }
      times_transpose<Dim>(w, dg, t);
      const Lanes k = residual * inv_nv;  // kappa rho / |v|^2
      const Lanes kappa_inv_nv = c.kappa * inv_nv;
      for (int a = 0; a < Dim; ++a) {
        p[a] = t[a] * k - v[a] * kappa_inv_nv;
        q[a] = v[a] * k;
      }
    } else {
      const double half = c.squared ? 0.5 : 1.0;  // |x|^2 - 1 ~ 2 (|x| - 1): the same units
      residual = half * rho;
      store(r + first, residual);
      if (gradients == nullptr) continue;
      for (int a = 0; a < Dim; ++a) p[a] = -half * v[a];
    }
    for (int k = 0; k < S; ++k) {
      const int a = upper_row<Dim>(k), b = upper_col<Dim>(k);
      const Lanes row = c.weighted ? p[a] * x[b] + q[a] * z[b] : p[a] * x[b];
      store(gradients + k * kNormalBatch + first, row);
    }
    for (int a = 0; a < Dim; ++a) store(gradients + (S + a) * kNormalBatch + first, p[a]);
  }
  for (int k = 0; k < kLanes; ++k) {
    if (undefined[k] != 0) return false;
  }
  return true;
}

template <int Dim>
bool magnitude_portable(const MagnitudeConstants<Dim>& c, const double* y, double* r, double* gradients) {
  return magnitude_batch<Dim>(c, y, r, gradients);
}
#if MAGBENCH_NONLINEAR_X86
template <int Dim>
__attribute__((target("avx2"))) bool magnitude_avx2(const MagnitudeConstants<Dim>& c, const double* y, double* r,
                                                    double* gradients) {
  return magnitude_batch<Dim>(c, y, r, gradients);
}
#endif

template <int Dim>
using MagnitudeFunction = bool (*)(const MagnitudeConstants<Dim>&, const double*, double*, double*);

// The widest variant the CPU runs (the same bits as the others).
template <int Dim>
MagnitudeFunction<Dim> dispatched_magnitude() {
#if MAGBENCH_NONLINEAR_X86
  if (moment_pass_isa_supported(MomentPassIsa::kAvx2)) return magnitude_avx2<Dim>;
#endif
  return magnitude_portable<Dim>;
}

template <int Dim>
struct MagnitudeModel {
  struct Prepared {
    InstrumentBlock<Dim> block;
    MagnitudeConstants<Dim> constants;
  };

  double kappa = 1.0;
  bool squared = false, weighted = true;

  Prepared prepare(const double* theta) const {
    const InstrumentBlock<Dim> block(theta);
    return {
        block,
        {block.compensation, Eigen::Map<const Vector<Dim>>(theta + kShapeParameters<Dim>), kappa, squared, weighted}};
  }

  bool residuals(const Prepared& prepared, const SampleBatch<Dim>& y, ResidualBatch& r,
                 GradientBatch<Dim>* gradients) const {
    static const MagnitudeFunction<Dim> function = dispatched_magnitude<Dim>();
    return function(prepared.constants, y.data(), r.data(), gradients == nullptr ? nullptr : gradients->data());
  }
};

template <int Dim>
SolverSummary<Dim> refine(const SolverInput<Dim>& input, const Solver* start_solver) {
  MagnitudeModel<Dim> model;
  const CeresOptions typed = typed_options<CeresOptions>(input.values, input.options);
  model.squared = typed.residual == CeresOptions::Residual::kSquared;
  model.weighted = typed.weighting;
  return refine_samples<Dim>(input, start_solver, model);
}

}  // namespace

OptionTable<CeresOptions> CeresOptions::table() { return table(refinement_starts(registered_solvers(), "ceres")); }

OptionTable<CeresOptions> CeresOptions::table(std::vector<std::string> starts) {
  OptionTable<CeresOptions> table;
  add_refinement_options(table, std::move(starts))
      .choice("residual", &CeresOptions::residual, {"magnitude", "squared"},
              "|W (y - o)| - F, or squared: |W (y - o)|^2 - F^2")
      .choice("weighting", &CeresOptions::weighting, {"on", "off"},
              "divide each residual by its first-order standard deviation |W^T u| (sensor-frame noise)");
  return table;
}

SolverSummary<3> NonlinearLeastSquaresSolver::solve_spatial(const SolverInput<3>& input) const {
  return refine<3>(input, start_solver(input.values));
}

SolverSummary<2> NonlinearLeastSquaresSolver::solve_planar(const SolverInput<2>& input) const {
  return refine<2>(input, start_solver(input.values));
}

}  // namespace magbench
