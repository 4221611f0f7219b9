#include "reference_cases.hpp"

namespace magbench {
namespace {

std::vector<ReferenceCase*>& cases() {
  static std::vector<ReferenceCase*> all;
  return all;
}

ReferenceCase* add_reference_case(const char* name, void (*function)(benchmark::State&)) {
  cases().push_back(new ReferenceCase{name, function, {}});  // lives as long as the program, as Benchmark's own
  return cases().back();
}

}  // namespace

const std::vector<ReferenceCase*>& reference_cases() { return cases(); }

}  // namespace magbench

// The reference file as it is: its BENCHMARK(f)->Arg(n)... lines record the case here instead of registering it,
// and its main is magbench_bench's.
#undef BENCHMARK
#undef BENCHMARK_MAIN
#define BENCHMARK(function)                                             \
  [[maybe_unused]] static const auto* const reference_case_##function = \
      magbench::add_reference_case(#function, function)
#define BENCHMARK_MAIN() static_assert(true)
#include "reference_moments.cpp"
