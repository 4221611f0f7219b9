// The one pass over 3-D samples in double (docs/design.md "The one-pass moments"): the sums of the 34 monomials
// of degree 1 to 4 of u = (y - centre) * inverse_scale, in vector code chosen for the CPU at run time and on
// any number of threads, with the same bits whatever either choice (docs/algorithms.md#moment-pass-order).
//
// The summation order is fixed by the data alone:
//   - the samples are cut into chunks of kMomentChunkSamples (the last one shorter);
//   - within a chunk, sample i (counted from the chunk's start) goes to logical lane i mod kMomentLanes, and
//     each lane sums its samples in order (one multiply and one add per term, no fused multiply-add);
//   - a chunk's lanes are added in a fixed tree, ((l0 + l1) + (l2 + l3)) + ((l4 + l5) + (l6 + l7));
//   - the chunks' sums are added in chunk order, from zero.
// Every instruction set computes the 8 lanes (one 512-bit register, two 256-bit ones, or 128-bit pairs) with
// the same operations, and a thread computes whole chunks, so neither the CPU nor the thread count moves a bit.
// Each term is the product of today's and the streaming moments' order (xy * y, not x * yy): only the order of
// the additions differs from a sequential loop.
//
// An internal header (not installed): quadric.cpp's accumulate_moments is the interface.
#pragma once

#include <array>

#include "magbench/models/types.hpp"

namespace magbench {

inline constexpr int kMomentLanes = 8;
inline constexpr Eigen::Index kMomentChunkSamples = 8192;
inline constexpr int kMonomialSums = 34;

// The kernel's variants. kPortable is plain C++ (the compiler's generic vectors, SSE2 on x86-64); the others are
// compiled for their instruction set with a target attribute and picked only where the CPU has it.
enum class MomentPassIsa { kPortable, kAvx2, kAvx512 };
const char* moment_pass_isa_name(MomentPassIsa isa);
// Whether this CPU (and this build) can run the variant.
bool moment_pass_isa_supported(MomentPassIsa isa);
// The variant the dispatcher runs on this CPU: the widest supported.
MomentPassIsa moment_pass_dispatched_isa();

// sums[k] = sum over the samples of monomial k of u, in the order of quadric.cpp's kernel: x, y, z, xx, xy, xz,
// yy, yz, zz, then degree 3 (xx x, xx y, xx z, xy y, xy z, xz z, yy y, yy z, yz z, zz z), then degree 4 (xx xx,
// xx xy, xx xz, xx yy, xx yz, xx zz, xy yy, xy yz, xy zz, xz zz, yy yy, yy yz, yy zz, yz zz, zz zz).
// `threads` (>= 1; more than the chunks are not used) threads take the chunks one at a time, whichever is free
// first; the caller's thread is one of them. No helper thread touches the samples after the call returns.
std::array<double, kMonomialSums> sum_monomials(const Samples<3>& samples, const Vector3& centre, double inverse_scale,
                                                int threads);
// The same with a given variant (tests: every variant gives the same bits). The variant must be supported.
std::array<double, kMonomialSums> sum_monomials(const Samples<3>& samples, const Vector3& centre, double inverse_scale,
                                                int threads, MomentPassIsa isa);

}  // namespace magbench
