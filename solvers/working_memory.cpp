// The RAM of one solve (Solver::working_memory), counted from what each solver's code keeps at its peak,
// each quantity at the width it is computed in under the precision: the samples and the moment pass in
// the precision's type, the algebra after the pass in double (it stays double under precision=float).
// docs/embedded.md gives the same formulas; n = 10 is the quadric's size (solvers/quadric.hpp).
#include <fmt/format.h>

#include "magbench/solvers/als.hpp"
#include "magbench/solvers/ardupilot.hpp"
#include "magbench/solvers/ellipsoid.hpp"
#include "magbench/solvers/iterative.hpp"
#include "magbench/solvers/merayo.hpp"
#include "magbench/solvers/motioncal.hpp"
#include "magbench/solvers/px4.hpp"
#include "magbench/solvers/refinement.hpp"
#include "magbench/solvers/sphere.hpp"
#include "magbench/solvers/twostep.hpp"

namespace magbench {
namespace {

constexpr std::size_t kDoubleBytes = sizeof(double);
std::size_t scalar_bytes(Precision precision) {
  return precision == Precision::kFloat ? sizeof(float) : sizeof(double);
}

constexpr std::size_t kQuadric = kQuadricSize<3>;     // n = 10 coefficients
constexpr std::size_t kSquare = kQuadric * kQuadric;  // an n x n matrix
// The streaming pass: 34 monomial sums and the count, the first sample it is accumulated about, and the
// normalised centre and scale (quadric.cpp accumulate_moments, normalised_moments).
constexpr std::size_t kMomentPassScalars = 35 + 3 + 4;
// ellipsoid_from_quadric: A, p, its eigenvectors and eigenvalues, the centre b, the metric and W, the offset.
constexpr std::size_t kExtractionDoubles = 9 + 3 + 9 + 3 + 3 + 9 + 9 + 3;
// constrained_minimum on m unknowns: Q of the QR of c (m^2 and m Householder coefficients), the null space
// (m (m - 1)), the LDLT of the reduced matrix ((m - 1)^2 and m - 1), the particular solution and beta.
constexpr std::size_t constrained_minimum_doubles(std::size_t m) {
  return m * m + m + m * (m - 1) + (m - 1) * (m - 1) + (m - 1) + 2 * m;
}
// The scatter S = sum phi phi^T from the moments (n^2), the fit's basis (n^2) and the reduced scatter (n^2).
constexpr std::size_t kScatterDoubles = 3 * kSquare;

WorkingMemory streamed(Precision precision, std::size_t solve_doubles, const char* solve) {
  WorkingMemory memory;
  memory.sample_bytes = 0;
  memory.solve_bytes = kMomentPassScalars * scalar_bytes(precision) + solve_doubles * kDoubleBytes;
  memory.basis = fmt::format(
      "streams its moments (no sample buffer needed, whatever the buffer): {} accumulators "
      "in {}, {} doubles for {}",
      kMomentPassScalars, precision_name(precision), solve_doubles, solve);
  return memory;
}

}  // namespace

std::optional<WorkingMemory> SphereSolver::working_memory(int, Precision precision) const {
  // sum z z^T, sum z |z|^2, its Cholesky factor, the centre.
  return streamed(precision, 9 + 3 + 9 + 3, "the 3x3 normal equations and their Cholesky factor");
}

std::optional<WorkingMemory> MerayoSolver::working_memory(int, Precision precision) const {
  return streamed(precision, kScatterDoubles + constrained_minimum_doubles(kQuadric) + kExtractionDoubles,
                  "the 10x10 scatter, the A11 = 1 constrained solve and the extraction");
}

std::optional<WorkingMemory> EllipsoidSolver::working_memory(int, Precision precision) const {
  // The default variant (pylvanainen, trace-normalised); li adds a q x q generalised eigenproblem (q = 6).
  return streamed(precision, kScatterDoubles + constrained_minimum_doubles(kQuadric) + kExtractionDoubles,
                  "the 10x10 scatter, the trace-constrained solve and the extraction (variant pylvanainen)");
}

std::optional<WorkingMemory> AlsSolver::working_memory(int, Precision precision) const {
  // Psi(s) = P0 + s P1 + s^2 P2 (three n^2), one evaluation of Psi and its eigendecomposition (vectors n^2,
  // values n, tridiagonal workspace n^2), the basis, beta.
  const std::size_t doubles = 3 * kSquare + kSquare + (kSquare + kQuadric + kSquare) + kSquare + kQuadric;
  return streamed(precision, doubles + kExtractionDoubles,
                  "P0, P1, P2, Psi(s) and its 10x10 eigensolver, the extraction");
}

std::optional<WorkingMemory> TwoStepSolver::working_memory(int, Precision precision) const {
  // The start (as ellipsoid), then per Gauss-Newton step: the affine map T and T S T^T (two n^2), the
  // 9 x 10 Jacobian rows, the 9 x 9 normal matrix and its factor, W, G, b and the step.
  const std::size_t start = kScatterDoubles + constrained_minimum_doubles(kQuadric) + kExtractionDoubles;
  const std::size_t step = 2 * kSquare + 9 * kQuadric + 2 * 81 + 9 + 9 + 3 + 9;
  return streamed(precision, kSquare + std::max(start, step),
                  "the scatter, and the larger of its start and a Gauss-Newton step");
}

std::optional<WorkingMemory> IterativeSolver::working_memory(int buffer_samples, Precision precision) const {
  // The default window=all, space=moments: the scatter, per iteration T and T S T^T (two n^2), A^T A
  // (9 x 9) with its LDLT and A^T E, C, b, C_inc. window=stream or space=samples keep the samples instead.
  (void)buffer_samples;
  return streamed(precision, 3 * kSquare + 2 * 81 + 9 + 9 + 3 + 9 + kExtractionDoubles,
                  "the scatter and one iteration's 9x9 least squares (window=all, space=moments; window=stream or "
                  "space=samples keep the buffer too)");
}

std::string IterativeSolver::float_precision_scope() const {
  return "samples rounded to float, the moment pass in float (window=all, space=moments); each iteration's 9x9 "
         "algebra in double; window=stream and space=samples iterate over the float-rounded samples in double";
}

std::string RefinementSolver::float_precision_scope() const {
  return "samples rounded to float and the start's moments accumulated in float; Ceres' iterations (residuals, "
         "Jacobians, the Levenberg-Marquardt steps) run in double";
}

std::optional<WorkingMemory> RefinementSolver::working_memory(int buffer_samples, Precision precision) const {
  // Every iteration passes over the samples: the buffer is stored (3 per sample, in the precision). Ceres'
  // side is double: the normal-equation pass's batch of 64 samples (3 x 64), residuals (64) and gradients
  // (9 x 64), H, the chain and its Cholesky factor (3 x 81), g, theta and the 10 x 9 reduced residuals and
  // Jacobian it hands Ceres; the start's moment pass before it.
  WorkingMemory memory;
  memory.sample_bytes = static_cast<std::size_t>(buffer_samples) * 3 * scalar_bytes(precision);
  const std::size_t ceres_doubles = 3 * 64 + 64 + 9 * 64 + 3 * 81 + 9 + 9 + 10 + 90;
  memory.solve_bytes = kMomentPassScalars * scalar_bytes(precision) + ceres_doubles * kDoubleBytes;
  memory.basis = fmt::format(
      "the buffer stored ({} x 3 in {}), {} doubles of the normal-equation pass; Ceres' own "
      "workspace for the 10 x 9 problem is not counted (ml's schur formulation also "
      "stores 2N + 9 unknowns and per-sample Jacobians)",
      buffer_samples, precision_name(precision), ceres_doubles);
  return memory;
}

// The firmware emulations: what the firmware itself declares, in its own types (its arithmetic is float
// whatever the precision option, which only rounds the input first); the emulation's bookkeeping (which
// input sample sits in which slot) is not firmware state and is not counted.
namespace {
constexpr std::size_t kFloatBytes = sizeof(float);
constexpr std::size_t kInt16Bytes = 2;
}  // namespace

std::string ArduPilotSolver::float_precision_scope() const {
  return "the firmware's arithmetic is float already (samples stored as int16 x 8); precision=float only rounds the "
         "input to float first";
}

std::optional<WorkingMemory> ArduPilotSolver::working_memory(int, Precision) const {
  // CompassCalibrator.h @32c5e6b: COMPASS_CAL_NUM_SAMPLES CompassSamples of three int16 (whatever --opt buffer);
  // run_ellipsoid_fit's JTJ, JTJ2 (9 x 9), JTFI (9) and the fit1/fit2/_params sets (10 floats each), and
  // matrix_alg.cpp's inverse9x9 workspace (P, L, U, L^-1, U^-1, P A and one product: 7 x 81 floats).
  WorkingMemory memory;
  memory.sample_bytes = 300 * 3 * kInt16Bytes;
  memory.solve_bytes = (2 * 81 + 9 + 3 * 10 + 7 * 81) * kFloatBytes;
  memory.basis =
      "the firmware's 300-sample int16 buffer (its size whatever the buffer option), the ellipsoid step's "
      "9x9 normal equations, parameter sets and the 9x9 inverse's workspace, in float";
  return memory;
}

std::string Px4Solver::float_precision_scope() const {
  return "the firmware's arithmetic is float already; precision=float only rounds the input to float first";
}

std::optional<WorkingMemory> Px4Solver::working_memory(int buffer_samples, Precision) const {
  // mag_calibration.cpp: the collected points as float x[], y[], z[]; lm_fit.cpp's ellipsoid iteration: JTJ and
  // its two damped copies (9 x 9), the inverse's L, U and P (9 x 9 each), JTFI (9) and the 9 parameters twice.
  WorkingMemory memory;
  memory.sample_bytes = static_cast<std::size_t>(buffer_samples) * 3 * kFloatBytes;
  memory.solve_bytes = (3 * 81 + 3 * 81 + 9 + 2 * 9) * kFloatBytes;
  memory.basis =
      "the collected points as three float arrays, the ellipsoid step's 9x9 matrices and the inverse's "
      "workspace, in float";
  return memory;
}

std::string MotionCalSolver::float_precision_scope() const {
  return "the firmware's arithmetic is float already (samples stored as int16 counts of 0.1 uT); precision=float "
         "only rounds the input to float first";
}

std::optional<WorkingMemory> MotionCalSolver::working_memory(int buffer_samples, Precision) const {
  // imuread.h @c24740c, MagCalibration_t: BpFast[3][MAGBUFFSIZE] int16 and valid[MAGBUFFSIZE] int8 per slot;
  // 262 floats (V, invW, B, 4B^2, the fit errors, the trial solution, A, invA, matA and matB 10 x 10, vecA,
  // vecB), ValidMagCal (int8) and MagBufferCount (int16).
  WorkingMemory memory;
  memory.sample_bytes = static_cast<std::size_t>(buffer_samples) * (3 * kInt16Bytes + 1);
  memory.solve_bytes = 262 * kFloatBytes + 1 + kInt16Bytes;
  memory.basis =
      "MagCalibration_t: the int16 buffer and its valid flags per slot, the 10x10 scratch matrices and "
      "the current and trial solutions in float";
  return memory;
}

}  // namespace magbench
