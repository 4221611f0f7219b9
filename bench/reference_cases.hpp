// The reference kernels (bench/reference_moments.cpp, kept byte for byte as ../shared/bench/ gives it, the
// yardstick of the speed targets) registered by magbench_bench next to its own cases of the same size, so that
// a ratio compares runs made moments apart. reference_cases.cpp includes the file with its BENCHMARK and
// BENCHMARK_MAIN macros redirected here: it registers nothing itself.
#pragma once

#include <benchmark/benchmark.h>

#include <cstdint>
#include <string>
#include <vector>

namespace magbench {

struct ReferenceCase {
  std::string name;  // the reference's own: BM_Moments, BM_Read
  void (*function)(benchmark::State&) = nullptr;
  std::vector<std::int64_t> sizes;  // its Arg()s
  ReferenceCase* Arg(std::int64_t size) {
    sizes.push_back(size);
    return this;
  }
};

// BM_Moments and BM_Read with the sizes the reference file gives them.
const std::vector<ReferenceCase*>& reference_cases();

}  // namespace magbench
