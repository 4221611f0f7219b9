// The vector moment pass (moment_pass.hpp; the order it fixes: docs/algorithms.md#moment-pass-order).
//
// Why this shape. The pass is compute-bound: ~37 multiplies and 34 adds per sample against ~0.5 ns per sample
// to read it. 34 accumulators of 8 lanes do not fit in the registers of any x86 CPU (AVX-512 has 32), so a
// block of kBlockSamples samples is first de-interleaved from the recording's x,y,z,x,y,z... layout, normalised
// and extended by its six products xx .. zz into nine arrays of structure-of-arrays form in L1 (9 x 2 KB), and
// the 34 terms are then summed over the block in groups small enough for the registers of the variant at hand
// (every accumulator is independent, so the grouping does not change any sum). The file is compiled with
// -ffp-contract=off (CMakeLists.txt) so that no variant fuses a term's multiply into its add.
#include "magbench/solvers/moment_pass.hpp"

#include <algorithm>
#include <atomic>
#include <cstring>
#include <functional>
#include <memory>
#include <system_error>
#include <thread>
#include <utility>
#include <vector>

#if (defined(__x86_64__) || defined(__i386__)) && (defined(__GNUC__) || defined(__clang__))
#define MAGBENCH_X86_VARIANTS 1
#else
#define MAGBENCH_X86_VARIANTS 0
#endif

#define MAGBENCH_ALWAYS_INLINE inline __attribute__((always_inline))

namespace magbench {
namespace {

// Eight logical lanes as one value: GCC's and clang's generic vectors, which every target lowers to its own
// registers (one zmm, two ymm, four xmm) with the same per-lane IEEE operations.
typedef double Lanes __attribute__((vector_size(kMomentLanes * sizeof(double))));

constexpr int kBlockSamples = 256;
constexpr int kBlockVectors = kBlockSamples / kMomentLanes;
static_assert(kMomentChunkSamples % kBlockSamples == 0, "a block never straddles two chunks");

// The block's values, by index: x, y, z, xx, xy, xz, yy, yz, zz.
using Basis = Lanes[9][kBlockVectors];

// Term k of the 34 is basis[kFactor[k][0]] (degrees 1 and 2) or basis[kFactor[k][0]] * basis[kFactor[k][1]]:
// the same products as the sequential kernel (xx * x, xx * y, ..., zz * zz).
constexpr int kFactor[kMonomialSums][2] = {
    {0, -1}, {1, -1}, {2, -1}, {3, -1}, {4, -1}, {5, -1}, {6, -1}, {7, -1}, {8, -1},          // x .. zz
    {3, 0},  {3, 1},  {3, 2},  {4, 1},  {4, 2},  {5, 2},  {6, 1},  {6, 2},  {7, 2},  {8, 2},  // degree 3
    {3, 3},  {3, 4},  {3, 5},  {3, 6},  {3, 7},  {3, 8},  {4, 6},  {4, 7},  {4, 8},  {5, 8},  // degree 4
    {6, 6},  {6, 7},  {6, 8},  {7, 8},  {8, 8}};

template <int K>
MAGBENCH_ALWAYS_INLINE void add_term(Lanes& sum, const Basis& basis, int v) {
  if constexpr (kFactor[K][1] < 0) {
    sum += basis[kFactor[K][0]][v];
  } else {
    sum += basis[kFactor[K][0]][v] * basis[kFactor[K][1]][v];
  }
}

// Terms First, First + 1, ... over the block's vectors, their accumulators held in registers.
template <int First, int... T>
MAGBENCH_ALWAYS_INLINE void accumulate_group(const Basis& basis, int vectors, Lanes* accumulators,
                                             std::integer_sequence<int, T...>) {
  Lanes sums[] = {accumulators[First + T]...};
  for (int v = 0; v < vectors; ++v) (add_term<First + T>(sums[T], basis, v), ...);
  ((accumulators[First + T] = sums[T]), ...);
}

// Terms First .. kMonomialSums - 1 in groups of Group.
template <int Group, int First = 0>
MAGBENCH_ALWAYS_INLINE void accumulate_groups(const Basis& basis, int vectors, Lanes* accumulators) {
  if constexpr (First < kMonomialSums) {
    constexpr int count = std::min(Group, kMonomialSums - First);
    accumulate_group<First>(basis, vectors, accumulators, std::make_integer_sequence<int, count>{});
    accumulate_groups<Group, First + count>(basis, vectors, accumulators);
  }
}

MAGBENCH_ALWAYS_INLINE void load_lanes(Lanes& out, const double* p) { std::memcpy(&out, p, sizeof(Lanes)); }

// `count` (1 .. kBlockSamples) interleaved samples at p into the lane accumulators; sample i of the block is in
// lane i mod 8 (the block starts at a multiple of 8 samples from its chunk's start).
template <int Group>
MAGBENCH_ALWAYS_INLINE void accumulate_block(const double* p, int count, const double* centre, double inverse_scale,
                                             Lanes* accumulators) {
  Basis basis;
  const Lanes cx = Lanes{} + centre[0], cy = Lanes{} + centre[1], cz = Lanes{} + centre[2];
  const Lanes inv = Lanes{} + inverse_scale;
  const int whole = count / kMomentLanes;
  for (int v = 0; v < whole; ++v) {
    // 8 samples: a = x0 y0 z0 x1 y1 z1 x2 y2, b = z2 x3 y3 z3 x4 y4 z4 x5, c = y5 z5 x6 y6 z6 x7 y7 z7.
    Lanes a, b, c;
    load_lanes(a, p + 24 * v);
    load_lanes(b, p + 24 * v + 8);
    load_lanes(c, p + 24 * v + 16);
    const Lanes xab = __builtin_shufflevector(a, b, 0, 3, 6, 9, 12, 15, 0, 0);
    const Lanes yab = __builtin_shufflevector(a, b, 1, 4, 7, 10, 13, 0, 0, 0);
    const Lanes zab = __builtin_shufflevector(a, b, 2, 5, 8, 11, 14, 0, 0, 0);
    const Lanes x = __builtin_shufflevector(xab, c, 0, 1, 2, 3, 4, 5, 10, 13);
    const Lanes y = __builtin_shufflevector(yab, c, 0, 1, 2, 3, 4, 8, 11, 14);
    const Lanes z = __builtin_shufflevector(zab, c, 0, 1, 2, 3, 4, 9, 12, 15);
    basis[0][v] = (x - cx) * inv;
    basis[1][v] = (y - cy) * inv;
    basis[2][v] = (z - cz) * inv;
  }
  int vectors = whole;
  if (const int rest = count - whole * kMomentLanes; rest > 0) {
    // The last samples, with zeros in the lanes beyond them: every term of a zero is +0, which leaves a sum
    // as it is.
    double u[3][kMomentLanes] = {};
    const double* q = p + 24 * whole;
    for (int i = 0; i < rest; ++i) {
      for (int j = 0; j < 3; ++j) u[j][i] = (q[3 * i + j] - centre[j]) * inverse_scale;
    }
    for (int j = 0; j < 3; ++j) load_lanes(basis[j][whole], u[j]);
    ++vectors;
  }
  for (int v = 0; v < vectors; ++v) {
    const Lanes x = basis[0][v], y = basis[1][v], z = basis[2][v];
    basis[3][v] = x * x;
    basis[4][v] = x * y;
    basis[5][v] = x * z;
    basis[6][v] = y * y;
    basis[7][v] = y * z;
    basis[8][v] = z * z;
  }
  accumulate_groups<Group>(basis, vectors, accumulators);
}

// One chunk (at most kMomentChunkSamples samples) to its 34 sums.
template <int Group>
MAGBENCH_ALWAYS_INLINE void chunk_sums(const double* p, Eigen::Index count, const double* centre, double inverse_scale,
                                       double* sums) {
  Lanes accumulators[kMonomialSums];
  for (Lanes& a : accumulators) a = Lanes{};
  for (Eigen::Index start = 0; start < count; start += kBlockSamples) {
    accumulate_block<Group>(p + 3 * start, static_cast<int>(std::min<Eigen::Index>(kBlockSamples, count - start)),
                            centre, inverse_scale, accumulators);
  }
  for (int k = 0; k < kMonomialSums; ++k) {
    double l[kMomentLanes];
    std::memcpy(l, &accumulators[k], sizeof(l));
    sums[k] = ((l[0] + l[1]) + (l[2] + l[3])) + ((l[4] + l[5]) + (l[6] + l[7]));
  }
}

using ChunkFunction = void (*)(const double*, Eigen::Index, const double*, double, double*);

// The group sizes suit each variant's registers (measured with bench kernel/moments; they change no bit):
// 128-bit registers hold a term's 8 lanes in 4 of their 16.
void chunk_sums_portable(const double* p, Eigen::Index count, const double* centre, double inverse_scale,
                         double* sums) {
  chunk_sums<3>(p, count, centre, inverse_scale, sums);
}

#if MAGBENCH_X86_VARIANTS
// 256-bit: a term in 2 of 16 registers.
__attribute__((target("avx2"))) void chunk_sums_avx2(const double* p, Eigen::Index count, const double* centre,
                                                     double inverse_scale, double* sums) {
  chunk_sums<6>(p, count, centre, inverse_scale, sums);
}
// 512-bit: a term in 1 of 32 registers.
__attribute__((target("avx512f"))) void chunk_sums_avx512(const double* p, Eigen::Index count, const double* centre,
                                                          double inverse_scale, double* sums) {
  chunk_sums<17>(p, count, centre, inverse_scale, sums);
}
#endif

// One chunk's sums, in a cache line of its own (or more), so that two threads never write the same line.
struct alignas(64) ChunkSlot {
  double sums[kMonomialSums];
};

// A threaded pass, shared (std::shared_ptr) by the calling thread and its helpers. A helper enters it only while
// it is open, and the caller closes it when every chunk has been taken and waits for the helpers inside: a helper
// that the scheduler starts only after that (on a loaded machine, milliseconds later) finds it closed and leaves
// without touching the caller's samples or slots, so the caller need not wait for it to start (a join would).
class SharedPass {
 public:
  std::function<void(Eigen::Index)> run_chunk;  // valid while the pass is open or a helper is inside
  Eigen::Index chunks = 0;

  // The chunks one at a time, until none is left.
  void take_chunks() {
    // Relaxed: the counter only hands out indices; the helpers' count below orders the slots' writes.
    for (Eigen::Index chunk = next_chunk_.fetch_add(1, std::memory_order_relaxed); chunk < chunks;
         chunk = next_chunk_.fetch_add(1, std::memory_order_relaxed)) {
      run_chunk(chunk);
    }
  }

  // A helper thread's work: enter if still open, take chunks, leave.
  void help() {
    int state = state_.load();
    do {
      if (state & kClosed) return;
    } while (!state_.compare_exchange_weak(state, state + 1));
    take_chunks();
    state_.fetch_sub(1);  // after the slots' writes (sequentially consistent): the caller sees them
    state_.notify_all();
  }

  // The caller, once it found no chunk left: no helper enters from now on; returns when those inside have left.
  void close() {
    int state = state_.fetch_or(kClosed) | kClosed;
    while (state != kClosed) {
      state_.wait(state);
      state = state_.load();
    }
  }

 private:
  static constexpr int kClosed = 1 << 30;
  std::atomic<Eigen::Index> next_chunk_{0};
  std::atomic<int> state_{0};  // the helpers inside, plus kClosed once closed
};

ChunkFunction chunk_function(MomentPassIsa isa) {
#if MAGBENCH_X86_VARIANTS
  if (isa == MomentPassIsa::kAvx512) return chunk_sums_avx512;
  if (isa == MomentPassIsa::kAvx2) return chunk_sums_avx2;
#endif
  (void)isa;
  return chunk_sums_portable;
}

}  // namespace

const char* moment_pass_isa_name(MomentPassIsa isa) {
  switch (isa) {
    case MomentPassIsa::kAvx512:
      return "avx512f";
    case MomentPassIsa::kAvx2:
      return "avx2";
    case MomentPassIsa::kPortable:
      break;
  }
  return "portable";
}

bool moment_pass_isa_supported(MomentPassIsa isa) {
  if (isa == MomentPassIsa::kPortable) return true;
#if MAGBENCH_X86_VARIANTS
  __builtin_cpu_init();  // idempotent; needed when called before the runtime's own initialisation
  if (isa == MomentPassIsa::kAvx2) return __builtin_cpu_supports("avx2");
  if (isa == MomentPassIsa::kAvx512) return __builtin_cpu_supports("avx512f");
#endif
  return false;
}

MomentPassIsa moment_pass_dispatched_isa() {
  // The CPU does not change while the program runs: asked once.
  static const MomentPassIsa isa = [] {
    for (const MomentPassIsa candidate : {MomentPassIsa::kAvx512, MomentPassIsa::kAvx2}) {
      if (moment_pass_isa_supported(candidate)) return candidate;
    }
    return MomentPassIsa::kPortable;
  }();
  return isa;
}

std::array<double, kMonomialSums> sum_monomials(const Samples<3>& samples, const Vector3& centre, double inverse_scale,
                                                int threads) {
  return sum_monomials(samples, centre, inverse_scale, threads, moment_pass_dispatched_isa());
}

std::array<double, kMonomialSums> sum_monomials(const Samples<3>& samples, const Vector3& centre, double inverse_scale,
                                                int threads, MomentPassIsa isa) {
  const ChunkFunction run_chunk = chunk_function(isa);
  const double* data = samples.data();
  const Eigen::Index n = samples.cols();
  const Eigen::Index chunks = (n + kMomentChunkSamples - 1) / kMomentChunkSamples;
  const double c[3] = {centre(0), centre(1), centre(2)};
  const auto sums_of_chunk = [&](Eigen::Index chunk, double* sums) {
    const Eigen::Index start = chunk * kMomentChunkSamples;
    run_chunk(data + 3 * start, std::min(kMomentChunkSamples, n - start), c, inverse_scale, sums);
  };
  std::array<double, kMonomialSums> total{};
  const Eigen::Index workers = std::clamp<Eigen::Index>(threads, 1, std::max<Eigen::Index>(chunks, 1));
  if (workers == 1) {
    // The chunks' sums added as they come: the order of the threaded reduction below, without its storage.
    for (Eigen::Index chunk = 0; chunk < chunks; ++chunk) {
      double sums[kMonomialSums];
      sums_of_chunk(chunk, sums);
      for (int k = 0; k < kMonomialSums; ++k) total[static_cast<std::size_t>(k)] += sums[k];
    }
    return total;
  }
  // The threads take the chunks one at a time from a shared counter, each chunk's sums into its own slot, and the
  // slots are added in chunk order at the end: which thread summed a chunk changes no bit. Handed out one at a
  // time rather than as one fixed run per thread, the chunks balance themselves on a shared machine: a thread
  // that starts late (a std::thread takes 30-40 us to start on the 2-core machine of the benchmarks, two chunks'
  // worth) or loses its core to another process leaves its chunks to the others instead of making them wait.
  std::vector<ChunkSlot> slots(static_cast<std::size_t>(chunks));
  const auto job = std::make_shared<SharedPass>();
  job->run_chunk = [&](Eigen::Index chunk) { sums_of_chunk(chunk, slots[static_cast<std::size_t>(chunk)].sums); };
  job->chunks = chunks;
  std::vector<std::thread> helpers;
  helpers.reserve(static_cast<std::size_t>(workers - 1));
  for (Eigen::Index worker = 1; worker < workers; ++worker) {
    try {
      helpers.emplace_back([job] { job->help(); });
    } catch (const std::system_error&) {
      break;  // no thread to be had: the threads started so far (and this one) take every chunk
    }
  }
  job->take_chunks();
  job->close();
  // A helper still inside the pass has finished its chunk (close waited for it); one that has not started yet
  // will find the pass closed and touch nothing of this call's, so none is waited for.
  for (std::thread& helper : helpers) helper.detach();
  for (const ChunkSlot& slot : slots) {
    for (int k = 0; k < kMonomialSums; ++k) total[static_cast<std::size_t>(k)] += slot.sums[k];
  }
  return total;
}

}  // namespace magbench
