// A portable random source: xoshiro256** seeded through splitmix64, with our own uniform and normal
// transforms. The standard library's distributions differ between implementations, so the simulator
// never uses them: the same seed gives the same numbers with any compiler and standard library.
#pragma once

#include <array>
#include <cstdint>

#include "magbench/models/types.hpp"

namespace magbench {

class Random {
 public:
  explicit Random(std::uint64_t seed);

  std::uint64_t next_u64();
  // Uniform in [0, 1), 53 random bits.
  double uniform();
  double uniform(double low, double high) { return low + (high - low) * uniform(); }
  // Uniform integer in [0, bound), without modulo bias.
  std::uint64_t below(std::uint64_t bound);
  // Standard normal (Marsaglia's polar method; the spare value is kept).
  double normal();
  // Uniform on the unit sphere.
  Vector3 unit_vector();

 private:
  std::array<std::uint64_t, 4> state_{};
  double spare_normal_ = 0.0;
  bool has_spare_ = false;
};

}  // namespace magbench
