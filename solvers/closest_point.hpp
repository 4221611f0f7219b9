// A sample's closest point on an ellipsoid, the inner problem of `ml` (docs/algorithms.md#ml, (A.41)), in the
// ellipsoid's singular frame: with C = U diag(sigma) V^T and d = U^T (y - o), the ellipsoid is
// {diag(sigma) w : |w| = 1} and its point closest to d is w_k = sigma_k d_k / (sigma_k^2 - mu), mu < sigma_min^2
// the root of f(mu) = sum_k (sigma_k d_k / (sigma_k^2 - mu))^2 - 1.
//
// Two solvers of (A.41) that reach the same root: closest_point, one sample by Newton's method from the
// bracket's upper end (the reference, and the fallback), and closest_points, a batch of samples side by side
// (structure of arrays, the same arithmetic in every lane, so that the compiler vectorises it) started where
// the caller says (mu = 0, or the sample's root at a nearby ellipsoid). A lane the batch does not bring to
// the root within its iteration cap, or whose root does not exist (a sample inside, on the shortest axis'
// plane), is handed to closest_point, so the batch answers every sample as the reference does.
#pragma once

#include "magbench/models/types.hpp"

namespace magbench {

// Samples per batch (the normal-equation pass's, solvers/normal_equations.hpp kNormalBatch).
inline constexpr int kClosestPointBatch = 64;

// One sample's answer, in the singular frame.
template <int Dim>
struct ClosestPoint {
  Vector<Dim> normal = Vector<Dim>::Zero();  // m: the outward normal there, unnormalised (m_k = d_k / (sigma_k^2 - mu))
  Vector<Dim> offset = Vector<Dim>::Zero();  // e = d - diag(sigma) w: the sample minus its closest point
  double distance = 0.0;                     // signed |e|, positive outside
  double mu = 0.0;                           // the root of (A.41) (undefined for the off-plane case)
};

// The reference: Newton's method on f from the bracket's upper end min_k (sigma_k^2 - sigma_k |d_k|), where
// f >= 0, closing in monotonically (f is convex and increasing below sigma_min^2), clamped at the lower end
// min_k (sigma_k^2 - sqrt(Dim) sigma_k |d_k|); stops when a step is below 1e-15 max(|mu|, sigma_min^2). A
// sample inside on the shortest axis' plane (no root: f < 0 at the upper end) takes its closest point off
// that plane. sigma in descending order (as an SVD gives it). False where undefined (a sample at the centre).
template <int Dim>
bool closest_point(const Vector<Dim>& sigma, const Vector<Dim>& d, ClosestPoint<Dim>& out);

// A batch in structure-of-arrays form: row k of each array is coordinate k across the samples.
template <int Dim>
struct ClosestPointBatch {
  alignas(64) double d[Dim][kClosestPointBatch];       // in: U^T (y - o)
  alignas(64) double mu[kClosestPointBatch];           // in: where Newton starts; out: the root
  alignas(64) double normal[Dim][kClosestPointBatch];  // out: m
  alignas(64) double offset[Dim][kClosestPointBatch];  // out: e
  alignas(64) double distance[kClosestPointBatch];     // out: signed |e|
};

// Every lane of the batch to its closest point (the same root as closest_point, to its tolerance). Each lane's
// start is clamped into its bracket; the iteration is Newton's method on the equivalent
// psi(mu) = (f(mu) + 1)^{-1/2} - 1 (linear in mu on a sphere, so nearly so on a mildly eccentric ellipsoid),
// and a lane stops once the Newton step on f from its point, (f / f'), leaves an error (f'' / 2 f') step^2
// below 1e-16 max(|mu|, sigma_min^2) (quadratic convergence), that step taken. Lanes not stopped after
// kClosestPointIterations, or whose arithmetic is not finite, go to closest_point. Returns false where a lane
// is undefined; `fallbacks`, when given, counts the lanes handed to closest_point.
inline constexpr int kClosestPointIterations = 8;
template <int Dim>
bool closest_points(const Vector<Dim>& sigma, ClosestPointBatch<Dim>& batch, int* fallbacks = nullptr);

}  // namespace magbench
