// No heap allocation on the solve path of the single-pass solvers (issue 17, target 3): this executable
// replaces the global operator new and delete with ones that count, on the test's thread, what a solve with
// default options allocates and frees, and asserts that nothing is freed before the solve returns (no
// temporary storage) and that every block allocated is one the returned summary owns: none for sphere,
// merayo and ellipsoid; the history's one block for iterative and twostep; for als the diagnostics' block
// and the text of its key noise_estimate_evaluations (longer than a std::string holds in place). It has its
// own executable because the replacement is global. Under AddressSanitizer, which replaces operator new
// itself, the counting is compiled out and the tests skip.
#include <gtest/gtest.h>

#include <cstdlib>
#include <new>
#include <string>

#include "magbench/compare/check.hpp"
#include "magbench/solvers/registry.hpp"
#include "sanitizer.hpp"

namespace {

thread_local bool counting = false;
thread_local long allocations = 0;
thread_local long deallocations = 0;

}  // namespace

#if !defined(MAGBENCH_UNDER_ASAN)
namespace {

void* allocate(std::size_t bytes) {
  if (counting) ++allocations;
  if (void* p = std::malloc(bytes == 0 ? 1 : bytes)) return p;
  throw std::bad_alloc();
}

void* allocate_aligned(std::size_t bytes, std::align_val_t alignment) {
  if (counting) ++allocations;
  const auto align = static_cast<std::size_t>(alignment);
  const std::size_t rounded = (bytes + align - 1) / align * align;
  if (void* p = std::aligned_alloc(align, rounded == 0 ? align : rounded)) return p;
  throw std::bad_alloc();
}

void release(void* p) noexcept {
  if (p == nullptr) return;
  if (counting) ++deallocations;
  std::free(p);
}

}  // namespace

void* operator new(std::size_t bytes) { return allocate(bytes); }
void* operator new[](std::size_t bytes) { return allocate(bytes); }
void* operator new(std::size_t bytes, const std::nothrow_t&) noexcept {
  try {
    return allocate(bytes);
  } catch (const std::bad_alloc&) {
    return nullptr;
  }
}
void* operator new[](std::size_t bytes, const std::nothrow_t& tag) noexcept { return operator new(bytes, tag); }
void* operator new(std::size_t bytes, std::align_val_t alignment) { return allocate_aligned(bytes, alignment); }
void* operator new[](std::size_t bytes, std::align_val_t alignment) { return allocate_aligned(bytes, alignment); }
void operator delete(void* p) noexcept { release(p); }
void operator delete[](void* p) noexcept { release(p); }
void operator delete(void* p, std::size_t) noexcept { release(p); }
void operator delete[](void* p, std::size_t) noexcept { release(p); }
void operator delete(void* p, std::align_val_t) noexcept { release(p); }
void operator delete[](void* p, std::align_val_t) noexcept { release(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { release(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { release(p); }
#endif

namespace magbench {
namespace {

struct Count {
  long allocations = 0;
  long deallocations = 0;
};

// What `run` allocates and frees on this thread.
template <class Run>
Count counted(Run&& run) {
  allocations = deallocations = 0;
  counting = true;
  run();
  counting = false;
  return {allocations, deallocations};
}

bool on_heap(const std::string& text) { return text.capacity() > std::string().capacity(); }

// The heap blocks a summary of these solvers owns: its history's and diagnostics' storage, and the texts
// too long to be held in place.
long owned_blocks(const SolverSummary<3>& summary) {
  long blocks = (summary.history.capacity() > 0 ? 1 : 0) + (summary.diagnostics.capacity() > 0 ? 1 : 0);
  for (const auto& [key, value] : summary.diagnostics) blocks += on_heap(key) ? 1 : 0;
  return blocks + (on_heap(summary.message) ? 1 : 0);
}

// What each single-pass solver's summary holds on the heap after a default solve (the file's comment).
long expected_blocks(const std::string& solver) {
  if (solver == "als") return 2;
  if (solver == "iterative" || solver == "twostep") return 1;
  return 0;
}

const char* const kSinglePass[] = {"sphere", "merayo", "ellipsoid", "als", "iterative", "twostep"};

class SolveAllocations : public ::testing::TestWithParam<int> {
 protected:
  void SetUp() override {
#if defined(MAGBENCH_UNDER_ASAN)
    GTEST_SKIP() << "AddressSanitizer replaces operator new itself: the counting replacement is compiled out";
#endif
  }
};

TEST_P(SolveAllocations, DefaultSolveAllocatesOnlyTheSummarysOwnStorage) {
  const Samples<3> samples = timing_samples(GetParam());
  const SolverOptions options;
  for (const char* name : kSinglePass) {
    SCOPED_TRACE(name);
    const Solver& solver = find_solver(name);
    ASSERT_TRUE(solver.solve(samples, options).converged());  // the first solve reads the declarations once
    SolverSummary<3> summary;
    const Count count = counted([&] { summary = solver.solve(samples, options); });
    ASSERT_TRUE(summary.converged()) << summary.message;
    EXPECT_EQ(count.deallocations, 0) << "a solve freed temporary storage";
    EXPECT_EQ(count.allocations, owned_blocks(summary)) << "a solve allocated what its summary does not hold";
    EXPECT_EQ(owned_blocks(summary), expected_blocks(name));
  }
}

TEST_P(SolveAllocations, SolveOnCheckedMomentsAllocatesOnlyTheSummarysOwnStorage) {
  const Samples<3> samples = timing_samples(GetParam());
  Moments<3> moments;
  ASSERT_TRUE(normalised_moments<3>(samples, moments));
  ASSERT_EQ(check_moments<3>(moments, SolverOptions{}.degeneracy_ratio), "");
  const SolverOptions options;
  // The solvers whose answer is a function of the moments (the others refuse solve_moments).
  for (const char* name : {"merayo", "ellipsoid", "als", "iterative"}) {
    SCOPED_TRACE(name);
    const Solver& solver = find_solver(name);
    ASSERT_TRUE(solver.solve_moments(moments, samples.cols(), options).converged());
    SolverSummary<3> summary;
    const Count count = counted([&] { summary = solver.solve_moments(moments, samples.cols(), options); });
    ASSERT_TRUE(summary.converged()) << summary.message;
    EXPECT_EQ(count.deallocations, 0) << "a solve freed temporary storage";
    EXPECT_EQ(count.allocations, owned_blocks(summary)) << "a solve allocated what its summary does not hold";
    EXPECT_EQ(owned_blocks(summary), expected_blocks(name));
  }
}

// The counting itself: a solve with an --opt parses it, which allocates, and the test sees that.
TEST_P(SolveAllocations, TheCountSeesAParsedOption) {
  const Samples<3> samples = timing_samples(GetParam());
  SolverOptions options;
  options.method_options = {"variant=pylvanainen"};
  const Solver& solver = find_solver("ellipsoid");
  ASSERT_TRUE(solver.solve(samples, options).converged());
  SolverSummary<3> summary;
  const Count count = counted([&] { summary = solver.solve(samples, options); });
  EXPECT_GT(count.allocations, 0);
  EXPECT_GT(count.deallocations, 0);
}

INSTANTIATE_TEST_SUITE_P(Samples, SolveAllocations, ::testing::Values(100, 1000));

}  // namespace
}  // namespace magbench
