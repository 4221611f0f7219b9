#include "magbench/solvers/ellipsoid.hpp"

#include <fmt/format.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <cmath>

#include "magbench/solvers/algebraic.hpp"

namespace magbench {
namespace {

constexpr double kLargestK = 1e6;

// The ellipse/ellipsoid-specific constraint on the quadratic coefficients [A_jj..., A_jl...].
template <int Dim>
SmallMatrix specific_constraint(double k) {
  constexpr int q = Dim * (Dim + 1) / 2;
  SmallMatrix c = SmallMatrix::Zero(q, q);
  if constexpr (Dim == 2) {
    c(0, 1) = c(1, 0) = 0.5;  // Fitzgibbon: A11 A22 - A12^2 = 1
    c(2, 2) = -1.0;
  } else {
    // Li & Griffiths: k J - I^2 = 1, I = trace A, J = sum of the principal 2x2 minors.
    c.topLeftCorner<3, 3>().setConstant(k / 2.0 - 1.0);
    c.topLeftCorner<3, 3>().diagonal().setConstant(-1.0);
    c.bottomRightCorner<3, 3>().diagonal().setConstant(-k);
  }
  return c;
}

// min theta^T S theta subject to v^T C v = 1 on the quadratic part v (Li & Griffiths' reduction).
template <int Dim>
bool specific_fit(const QuadricMatrix<Dim>& s, const SmallMatrix& c, QuadricVector<Dim>& theta) {
  constexpr int q = Dim * (Dim + 1) / 2, r = Dim + 1;
  const SmallMatrix s11 = s.template topLeftCorner<q, q>(), s12 = s.template topRightCorner<q, r>();
  const Eigen::LDLT<SmallMatrix> s22(s.template bottomRightCorner<r, r>());
  if (s22.info() != Eigen::Success || !s22.isPositive()) return false;
  const SmallMatrix reduced = s11 - s12 * s22.solve(s12.transpose());
  const Eigen::EigenSolver<SmallMatrix> eig(c.fullPivLu().solve(reduced));
  if (eig.info() != Eigen::Success) return false;
  int best = -1;
  for (int i = 0; i < q; ++i) {
    const SmallVector v = eig.eigenvectors().col(i).real();
    if (std::abs(eig.eigenvalues()(i).imag()) > 1e-9 * (1.0 + std::abs(eig.eigenvalues()(i).real()))) continue;
    if (v.dot(c * v) <= 0.0) continue;
    if (best < 0 || eig.eigenvalues()(i).real() < eig.eigenvalues()(best).real()) best = i;
  }
  if (best < 0) return false;
  const SmallVector v = eig.eigenvectors().col(best).real();
  theta.template head<q>() = v;
  theta.template tail<r>() = -s22.solve(s12.transpose() * v);
  return true;
}

template <int Dim>
SolverSummary<Dim> fit_li(const Moments<Dim>& moments, const QuadricMatrix<Dim>& s, const EllipsoidOptions& opts) {
  const auto attempt = [&](double k, SolverSummary<Dim>& out) {
    QuadricVector<Dim> theta;
    if (!specific_fit<Dim>(s, specific_constraint<Dim>(k), theta)) return false;
    out = summary_from_quadric<Dim>(theta, moments);
    return out.converged();
  };
  const double k0 = opts.li_k;
  SolverSummary<Dim> best;
  if (!attempt(k0, best)) {
    return best.message.empty()
               ? SolverSummary<Dim>::Failure(SolverStatus::kNumericalFailure,
                                             "the ellipse-specific eigenproblem has no admissible solution")
               : best;
  }
  double chosen = k0;
  if (Dim == 3 && opts.li_search) {
    // A larger k admits more elongated ellipsoids (axis ratio up to about sqrt(k/4)... and beyond) but no
    // longer guarantees an ellipsoid: take the largest k in [k0, 1e6] whose fit is still one (bisection
    // on log k).
    SolverSummary<Dim> trial;
    if (attempt(kLargestK, trial)) {
      best = trial;
      chosen = kLargestK;
    } else {
      double lo = std::log(k0), hi = std::log(kLargestK);
      for (int step = 0; step < 40; ++step) {
        const double mid = 0.5 * (lo + hi);
        if (attempt(std::exp(mid), trial)) {
          best = trial;
          chosen = std::exp(mid);
          lo = mid;
        } else {
          hi = mid;
        }
      }
    }
  }
  if (Dim == 3) best.diagnostics.emplace_back("li_k", chosen);
  return best;
}

template <int Dim>
SolverSummary<Dim> fit_ellipsoid(const Moments<Dim>& moments, const EllipsoidOptions& opts, FitKind kind) {
  const QuadricMatrix<Dim> s = quadric_scatter<Dim>(moments);
  if (opts.variant == EllipsoidOptions::Variant::kLi) {
    if (kind != FitKind::kFull) {
      SolverSummary<Dim> refused;
      refused.message = "variant li fits only 'full': its constraint is on the whole quadratic part";
      return refused;
    }
    return fit_li<Dim>(moments, s, opts);
  }
  if (opts.variant == EllipsoidOptions::Variant::kSvd) {
    const SmallMatrix basis = fit_basis<Dim>(kind);
    return summary_from_quadric<Dim>(basis * smallest_eigenvector(basis.transpose() * s * basis), moments);
  }
  return trace_normalised_fit<Dim>(moments, s, kind);
}

}  // namespace

OptionTable<EllipsoidOptions> EllipsoidOptions::table() {
  using O = EllipsoidOptions;
  OptionTable<O> table;
  table.choice("variant", &O::variant, {"svd", "pylvanainen", "li"}, "normalisation of the algebraic fit")
      .real("li_k", &O::li_k, 4, 1e6, "li: the constraint's k (4 guarantees an ellipsoid)")
      .choice("li_search", &O::li_search, {"on", "off"}, "li: raise k to the largest that still gives an ellipsoid");
  return table;
}

SolverSummary<3> EllipsoidSolver::solve_spatial(const SolverInput<3>& input) const {
  return fit_ellipsoid<3>(
      input.moments, typed_options(constant_option_table<EllipsoidOptions>(), input.values, input.options), input.kind);
}

SolverSummary<2> EllipsoidSolver::solve_planar(const SolverInput<2>& input) const {
  return fit_ellipsoid<2>(
      input.moments, typed_options(constant_option_table<EllipsoidOptions>(), input.values, input.options), input.kind);
}

}  // namespace magbench
