// N scalar per-sample residuals presented to Ceres by their normal equations, accumulated in one pass.
//
// With H = sum j_i j_i^T, g = sum j_i r_i and c = sum r_i^2 over the samples (j_i = dr_i/dtheta), the P + 1
// residuals  [L^{-1} g ; sqrt(c - |L^{-1} g|^2)]  with Jacobian [L^T ; 0], H = L L^T, have the same cost,
// gradient and Gauss-Newton matrix as the N residuals, so Ceres' Levenberg-Marquardt, its convergence tests
// and ceres::Covariance take exactly the steps and numbers they would on the full problem, while the N x P
// Jacobian is never stored. A robust loss is applied per sample, as sqrt(loss(r_i^2)) (the cost is then
// exactly 1/2 sum loss(r_i^2)). Only the solvers' .cpp files include this header.
#pragma once

#include <ceres/ceres.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <memory>
#include <vector>

#include "magbench/solvers/normal_sums.hpp"
#include "magbench/solvers/refinement.hpp"

namespace magbench {

// Samples are handed to a model kNormalBatch at a time, one column each, in normalised coordinates, so that
// its arithmetic can run across samples (structure of arrays) and H is updated by a matrix product.
inline constexpr int kNormalBatch = 64;
static_assert(kNormalBatch == kNormalSumsBatch, "normal_sums.hpp sums batches of this size");
// Row-major: a row (one coordinate across the batch) is contiguous, and row operations vectorise.
template <int Dim>
using SampleBatch = Eigen::Matrix<double, Dim, kNormalBatch, Eigen::RowMajor>;
using ResidualBatch = Eigen::Array<double, 1, kNormalBatch>;
template <int Dim>
using GradientBatch = Eigen::Matrix<double, kInstrumentParameters<Dim>, kNormalBatch, Eigen::RowMajor>;

// Model: a class with
//   using Prepared = ...;  Prepared prepare(const double* theta) const;  (holding the InstrumentBlock `block`)
//   bool residuals(const Prepared&, const SampleBatch<Dim>&, ResidualBatch& r, GradientBatch<Dim>* gradients) const;
// (false where a residual is undefined; every column is a valid sample, the batch's tail padded with copies)
// where each gradient is over (the upper entries of C, the offset): the chain to theta through
// dC/d(scales, angles) is applied once to H and g, not once per sample.
template <int Dim, class Model>
class NormalEquationsCost final : public ceres::CostFunction {
 public:
  static constexpr int P = kInstrumentParameters<Dim>;
  using Gradient = Eigen::Matrix<double, P, 1>;

  NormalEquationsCost(const Model& model, const Samples<Dim>& samples, const RefinementFrame<Dim>& frame)
      : model_(model), samples_(samples), shift_(frame.centre / frame.scale), inv_scale_(1.0 / frame.scale) {
    set_num_residuals(P + 1);
    mutable_parameter_block_sizes()->push_back(P);
  }
  void set_loss(std::unique_ptr<ceres::LossFunction> loss) {
    loss_ = std::move(loss);
    cached_.valid = previous_.valid = accepted_.valid = false;
  }

  // Every sample's residual (no loss), e.g. for a robust scale. Returns false where one is undefined.
  bool sample_residuals(const double* theta, std::vector<double>& residuals) const {
    const auto prepared = model_.prepare(theta);
    residuals.resize(static_cast<std::size_t>(samples_.cols()));
    SampleBatch<Dim> batch;
    ResidualBatch r;
    for (Eigen::Index first = 0; first < samples_.cols(); first += kNormalBatch) {
      const int count = fill(batch, first);
      if (!model_.residuals(prepared, batch, r, nullptr)) return false;
      std::copy(r.data(), r.data() + count, residuals.begin() + first);
    }
    return true;
  }

  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    // Ceres asks for the cost of a trial point, then (once accepted) for its Jacobian, and ceres::Covariance
    // again at the final point: each pass over the samples computes everything, and the last point's normal
    // equations are kept, so that each point costs one pass. (Single-threaded use only, as in the solvers.)
    const bool jacobian_asked = jacobians != nullptr && jacobians[0] != nullptr;
    if (!jacobian_asked && final_candidate(parameters[0])) {
      // A trial point Ceres stops at whatever its cost (below): the cost alone, P + 1 residuals of the same
      // sum of squares, from a pass without gradients. Not cached: a Jacobian asked there costs a full pass.
      double sum_sq = 0.0;
      ++passes_;
      if (!sum_of_squares(parameters[0], sum_sq)) return false;
      Eigen::Map<Eigen::Matrix<double, P + 1, 1>> out(residuals);
      out.setZero();
      out(P) = std::sqrt(sum_sq);
      return true;
    }
    if (!evaluate_cached(parameters[0])) return false;
    Eigen::Map<Eigen::Matrix<double, P + 1, 1>> out(residuals);
    out = cached_.residuals;
    if (jacobians != nullptr && jacobians[0] != nullptr) {
      Eigen::Map<Eigen::Matrix<double, P + 1, P, Eigen::RowMajor>>(jacobians[0], P + 1, P) = cached_.jacobian;
      accepted_ = cached_;  // Ceres asks for the Jacobian at accepted points: the solution is the last of them
    }
    return true;
  }

  // The Jacobian of the P + 1 residuals at theta, J^T J the Gauss-Newton matrix of the N residuals (A.39):
  // what ceres::Covariance would evaluate at the solution, read from the last accepted point's (the solution),
  // else from the last two points evaluated, else one more pass. False where undefined.
  bool jacobian_at(const double* theta, Eigen::Matrix<double, P + 1, P>& jacobian) const {
    if (accepted_.valid && Eigen::Map<const ParameterVector<Dim>>(theta) == accepted_.theta) {
      jacobian = accepted_.jacobian;
      return true;
    }
    if (!evaluate_cached(theta)) return false;
    jacobian = cached_.jacobian;
    return true;
  }

  // Passes over the samples so far (one per distinct point evaluated).
  int passes() const { return passes_; }

  // Ceres' parameter test (RefinementOptions::parameter_tolerance): it stops, whatever the trial point's cost,
  // when the step from the current point x (the last one whose Jacobian it asked for) is at most
  // tol (|x| + tol). A trial point that close is the run's last evaluation: its cost alone is computed
  // (one cheaper pass, no gradients). 0 (the default): every pass computes everything.
  void set_parameter_tolerance(double tolerance) { parameter_tolerance_ = tolerance; }

 private:
  // One pass: H, g and c over the samples, then the P + 1 residuals and their Jacobian.
  bool accumulate(const double* theta) const {
    const auto prepared = model_.prepare(theta);
    SampleBatch<Dim> batch;
    ResidualBatch r;
    GradientBatch<Dim> gradients;
    NormalSums<P> sums;
    for (Eigen::Index first = 0; first < samples_.cols(); first += kNormalBatch) {
      const int count = fill(batch, first);
      if (!model_.residuals(prepared, batch, r, &gradients)) return false;
      if (loss_) {
        for (int i = 0; i < count; ++i) {
          double rho[3];
          loss_->Evaluate(r(i) * r(i), rho);
          const double robust = std::copysign(std::sqrt(rho[0]), r(i));
          gradients.col(i) *= robust != 0.0 ? rho[1] * r(i) / robust : std::sqrt(rho[1]);
          r(i) = robust;
        }
      }
      // The padding's columns out, then H, g and q summed lane by lane (normal_sums.hpp: vector code, the
      // same bits on every instruction set; Eigen's general rank update of a P x 64 block cost as much as the
      // residuals themselves).
      for (int i = count; i < kNormalBatch; ++i) {
        r(i) = 0.0;
        gradients.col(i).setZero();
      }
      sums.add(gradients.data(), r.data());
    }
    Eigen::Matrix<double, P, P> hessian;
    Gradient gradient_sum;
    double sum_sq = 0.0;
    sums.finish(hessian, gradient_sum, sum_sq);
    if (!std::isfinite(sum_sq) || !hessian.allFinite()) return false;
    Eigen::Matrix<double, P, P> chain = Eigen::Matrix<double, P, P>::Identity();
    chain.template topLeftCorner<kShapeParameters<Dim>, kShapeParameters<Dim>>() = prepared.block.jacobian;
    hessian = (chain.transpose() * hessian * chain).eval();
    gradient_sum = (chain.transpose() * gradient_sum).eval();
    Point& out = cached_;
    out.residuals.setZero();
    out.jacobian.setZero();
    const Eigen::LLT<Eigen::Matrix<double, P, P>> llt(hessian);
    if (llt.info() == Eigen::Success) {
      out.jacobian.template topRows<P>() = llt.matrixU();
      out.residuals.template head<P>() = llt.matrixL().solve(gradient_sum);
    } else {
      // Semi-definite H (data that do not fix every parameter): the same identities with H = V D V^T.
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, P, P>> eig(hessian);
      const Gradient d = eig.eigenvalues().cwiseMax(0.0);
      const Gradient projected = eig.eigenvectors().transpose() * gradient_sum;
      for (int k = 0; k < P; ++k) {
        const bool kept = d(k) > 1e-14 * d.maxCoeff();
        out.jacobian.row(k) = std::sqrt(kept ? d(k) : 0.0) * eig.eigenvectors().col(k).transpose();
        out.residuals(k) = kept ? projected(k) / std::sqrt(d(k)) : 0.0;
      }
    }
    out.residuals(P) = std::sqrt(std::max(sum_sq - out.residuals.template head<P>().squaredNorm(), 0.0));
    return true;
  }

  // Whether Ceres stops after evaluating the trial point theta (its step test, above), with a margin of 1e-9
  // of the bound for the round-off of the two norms, so that a point at the bound is evaluated in full.
  bool final_candidate(const double* theta_pointer) const {
    if (!(parameter_tolerance_ > 0.0) || !accepted_.valid) return false;
    const ParameterVector<Dim> theta = Eigen::Map<const ParameterVector<Dim>>(theta_pointer);
    if ((cached_.valid && theta == cached_.theta) || (previous_.valid && theta == previous_.theta)) return false;
    const double bound = parameter_tolerance_ * (accepted_.theta.norm() + parameter_tolerance_);
    return (theta - accepted_.theta).norm() <= (1.0 - 1e-9) * bound;
  }

  // The sum of the squared residuals (after the loss, as accumulate sums them) at theta, in one pass.
  bool sum_of_squares(const double* theta, double& sum_sq) const {
    const auto prepared = model_.prepare(theta);
    SampleBatch<Dim> batch;
    ResidualBatch r;
    NormalSums<0> sums;  // q alone, summed as accumulate sums it
    for (Eigen::Index first = 0; first < samples_.cols(); first += kNormalBatch) {
      const int count = fill(batch, first);
      if (!model_.residuals(prepared, batch, r, nullptr)) return false;
      if (loss_) {
        for (int i = 0; i < count; ++i) {
          double rho[3];
          loss_->Evaluate(r(i) * r(i), rho);
          r(i) = std::sqrt(rho[0]);
        }
      }
      for (int i = count; i < kNormalBatch; ++i) r(i) = 0.0;
      sums.add(nullptr, r.data());
    }
    Eigen::Matrix<double, 0, 0> none;
    Eigen::Matrix<double, 0, 1> no_gradient;
    sums.finish(none, no_gradient, sum_sq);
    return std::isfinite(sum_sq);
  }

  // Makes cached_ the point theta: the last or the one before (swapped back), or one new pass.
  bool evaluate_cached(const double* theta_pointer) const {
    const ParameterVector<Dim> theta = Eigen::Map<const ParameterVector<Dim>>(theta_pointer);
    if (cached_.valid && theta == cached_.theta) return true;
    std::swap(cached_, previous_);
    if (cached_.valid && theta == cached_.theta) return true;
    cached_.valid = false;
    ++passes_;
    if (!accumulate(theta_pointer)) return false;
    cached_.theta = theta;
    cached_.valid = true;
    return true;
  }

  // The normalised samples from `first` into the batch, the tail padded with copies; returns how many are real.
  int fill(SampleBatch<Dim>& batch, Eigen::Index first) const {
    const int count = static_cast<int>(std::min<Eigen::Index>(kNormalBatch, samples_.cols() - first));
    batch.leftCols(count) = (samples_.middleCols(first, count) * inv_scale_).colwise() - shift_;
    for (int i = count; i < kNormalBatch; ++i) batch.col(i) = batch.col(0);
    return count;
  }

  const Model& model_;
  const Samples<Dim>& samples_;
  Vector<Dim> shift_;
  double inv_scale_;
  std::unique_ptr<ceres::LossFunction> loss_;
  // An evaluated point: theta, the P + 1 residuals and their Jacobian.
  struct Point {
    bool valid = false;
    ParameterVector<Dim> theta;
    Eigen::Matrix<double, P + 1, 1> residuals;
    Eigen::Matrix<double, P + 1, P> jacobian;
  };
  mutable Point cached_, previous_, accepted_;
  mutable int passes_ = 0;
  double parameter_tolerance_ = 0.0;
};

// The whole refinement of a per-sample model (with a member `kappa`, set here): the start,
// the robust loss, Ceres, and the summary.
template <int Dim, class Model>
SolverSummary<Dim> refine_samples(const SolverInput<Dim>& input, const Solver* start_solver, Model model) {
  RefinementFrame<Dim> frame;
  SolverSummary<Dim> start = initial_calibration<Dim>(input, start_solver, frame);
  if (!start.converged()) return start;
  ParameterVector<Dim> theta = initial_parameters<Dim>(start.calibration, input.kind);
  model.kappa = start_gain<Dim>(start.calibration);
  NormalEquationsCost<Dim, Model> cost(model, input.samples, frame);
  cost.set_parameter_tolerance(refinement_options(input.values, input.options).parameter_tolerance);
  std::vector<double> residuals;  // the start's, for a robust loss's automatic scale only
  if (input.values.text("loss") != "none" && !cost.sample_residuals(theta.data(), residuals)) {
    start.status = SolverStatus::kNumericalFailure;
    start.message = "the start puts a sample at the ellipsoid's centre";
    return start;
  }
  CeresRun run = describe_run<Dim>(input, theta.data());
  cost.set_loss(make_loss(input.values, residuals, frame.field_norm, run.loss_scale));
  ceres::Problem::Options problem_options;
  problem_options.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(problem_options);
  problem.AddResidualBlock(&cost, nullptr, theta.data());
  run.problem = &problem;
  run.jacobian = [&cost](const double* at, Eigen::MatrixXd& jacobian) {
    Eigen::Matrix<double, kInstrumentParameters<Dim> + 1, kInstrumentParameters<Dim>> j;
    if (!cost.jacobian_at(at, j)) return false;
    jacobian = j;
    return true;
  };
  SolverSummary<Dim> summary = run_ceres<Dim>(run, input, frame);
  summary.diagnostics.emplace_back("sample_passes", cost.passes());
  return summary;
}

}  // namespace magbench
