// No heap allocation on the solve path of the single-pass solvers (issue 17, target 3): this executable
// replaces the global operator new and delete with ones that count, on the test's thread, what a solve with
// default options allocates and frees, and asserts that a default solve (and a solve on checked moments)
// allocates nothing at all: the summary keeps its history and diagnostics inside itself (InlineVector,
// solvers/solver.hpp), and no solver takes temporary storage from the heap. It has its own executable
// because the replacement is global. Under AddressSanitizer, which replaces operator new itself, the
// counting is compiled out and the tests skip.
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

const char* const kSinglePass[] = {"sphere", "merayo", "ellipsoid", "als", "iterative", "twostep"};

class SolveAllocations : public ::testing::TestWithParam<int> {
 protected:
  void SetUp() override {
#if defined(MAGBENCH_UNDER_ASAN)
    GTEST_SKIP() << "AddressSanitizer replaces operator new itself: the counting replacement is compiled out";
#endif
  }
};

TEST_P(SolveAllocations, DefaultSolveAllocatesNothing) {
  const Samples<3> samples = timing_samples(GetParam());
  const SolverOptions options;
  for (const char* name : kSinglePass) {
    SCOPED_TRACE(name);
    const Solver& solver = find_solver(name);
    ASSERT_TRUE(solver.solve(samples, options).converged());  // the first solve reads the declarations once
    SolverSummary<3> summary;
    const Count count = counted([&] { summary = solver.solve(samples, options); });
    ASSERT_TRUE(summary.converged()) << summary.message;
    EXPECT_EQ(count.allocations, 0) << "a solve allocated";
    EXPECT_EQ(count.deallocations, 0) << "a solve freed temporary storage";
    EXPECT_FALSE(summary.history.on_heap());
    EXPECT_FALSE(summary.diagnostics.on_heap());
  }
}

TEST_P(SolveAllocations, SolveOnCheckedMomentsAllocatesNothing) {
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
    EXPECT_EQ(count.allocations, 0) << "a solve allocated";
    EXPECT_EQ(count.deallocations, 0) << "a solve freed temporary storage";
    EXPECT_FALSE(summary.history.on_heap());
    EXPECT_FALSE(summary.diagnostics.on_heap());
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

// The summary's inline storage itself: nothing allocated up to its capacity, one block when an element
// goes beyond it (the count sees it), the elements kept in order across the move and across copies.
TEST(InlineStorage, AllocatesOnlyBeyondItsCapacity) {
#if defined(MAGBENCH_UNDER_ASAN)
  GTEST_SKIP() << "AddressSanitizer replaces operator new itself: the counting replacement is compiled out";
#endif
  InlineVector<IterationRecord, 4> records;
  const Count within = counted([&] {
    for (int k = 0; k < 4; ++k) records.push_back({static_cast<double>(k), 0.0});
  });
  EXPECT_EQ(within.allocations, 0);
  EXPECT_FALSE(records.on_heap());
  const Count beyond = counted([&] { records.push_back({4.0, 0.0}); });
  EXPECT_EQ(beyond.allocations, 1);
  EXPECT_EQ(beyond.deallocations, 0);
  ASSERT_TRUE(records.on_heap());
  ASSERT_EQ(records.size(), 5u);
  const InlineVector<IterationRecord, 4> copy = records;
  for (int k = 0; k < 5; ++k) {
    EXPECT_EQ(records[static_cast<std::size_t>(k)].increment_norm, k);
    EXPECT_EQ(copy[static_cast<std::size_t>(k)].increment_norm, k);
  }
}

INSTANTIATE_TEST_SUITE_P(Samples, SolveAllocations, ::testing::Values(100, 1000));

}  // namespace
}  // namespace magbench
