// The embedded constraints every registered solver accepts besides its own options (docs/embedded.md):
//   precision=double|float                   the arithmetic of the solve (solvers/quadric.hpp Precision)
//   buffer=all|K                              fit only the K samples a firmware-sized buffer keeps
//   buffer_policy=first|reservoir|motioncal|ardupilot   which K
// Solver::solve reads them (Solver::accepted_option_specs), selects the buffer, rounds the samples to float
// and accumulates the moments in float before the solver sees the data; the solver's own code is unchanged.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "magbench/models/types.hpp"
#include "magbench/solvers/options.hpp"
#include "magbench/solvers/quadric.hpp"

namespace magbench {

// The reservoir's fixed seed (the bytes of "MagBench" as one word), so that the same file keeps the same
// samples and gives the same bytes.
inline constexpr std::uint64_t kReservoirSeed = 0x4D616742656E6368ULL;

// The buffer and precision of `inspect --mcu` / `recommend --mcu`: MotionCal's 650-sample buffer, in
// float. The policy is named wherever it is used. It is a uniform sample rather than MotionCal's own
// selection, which runs in microtesla and so needs the data's units, which inspect and recommend may not have.
inline constexpr int kMcuBufferSamples = 650;
inline constexpr const char* kMcuBufferPolicy = "reservoir";

// The embedded options, typed (docs/options.md). Every solver accepts them: set them beside the solver's
// own with set_method_options.
struct EmbeddedOptions {
  enum class BufferPolicy { kFirst, kReservoir, kMotionCal, kArduPilot };

  // --opt precision: double, or float: the samples rounded to float and the moments accumulated in float
  // (what stays double: Solver::float_precision_scope).
  Precision precision = Precision::kDouble;
  // --opt buffer: fit only the samples a buffer of this many keeps. nullopt ("all"): every sample.
  std::optional<int> buffer;
  // --opt buffer_policy: which samples the buffer keeps: the first K, a uniform reservoir (seed
  // kReservoirSeed), or a firmware's own rule (MotionCal's, in uT; ArduPilot's, in mG: they need the data's
  // units). A policy other than first needs a buffer.
  BufferPolicy buffer_policy = BufferPolicy::kFirst;

  // The table's checks, and a policy without a buffer (embedded_settings' message).
  bool IsValid(std::string* why) const;
  static OptionTable<EmbeddedOptions> table();
  bool operator==(const EmbeddedOptions&) const = default;
};

std::vector<OptionSpec> embedded_option_specs();
// The --opt assignments of `--mcu`: precision=float, buffer=kMcuBufferSamples, buffer_policy=kMcuBufferPolicy.
std::vector<std::string> mcu_constraint_options();
// One line naming them and what the policy keeps, for the outputs that apply them.
std::string mcu_constraint_description();

struct EmbeddedSettings {
  Precision precision = Precision::kDouble;
  int buffer_samples = 0;  // 0: every sample (buffer=all)
  std::string buffer_policy = "first";
};
// From checked option values. Throws InputError for a buffer_policy given without a buffer.
EmbeddedSettings embedded_settings(const OptionValues& values, const std::vector<std::string>& assignments);

// Indices, ascending, of the samples kept out of `count` by a buffer of `capacity` (< count):
// the first ones, or a uniform sample by Vitter's algorithm R (reservoir) with its own 64-bit generator.
std::vector<Eigen::Index> first_buffer(Eigen::Index count, int capacity);
std::vector<Eigen::Index> reservoir_buffer(Eigen::Index count, int capacity, std::uint64_t seed = kReservoirSeed);

// A firmware's own buffer (which samples it accepts and keeps), fed the samples in file order, in the
// data's units (an empty string when not given; a selection that needs them throws InputError).
using FirmwareBufferSelection = Samples<3> (*)(const Samples<3>& samples, int capacity, const std::string& data_units);

// The samples the buffer keeps (all of them when capacity >= count for first and reservoir; a firmware's
// selection runs whatever the count). Throws InputError (planar data with a firmware policy, an unwired
// policy, a selection's own refusal).
template <int Dim>
Samples<Dim> buffered_samples(const Samples<Dim>& samples, const EmbeddedSettings& settings,
                              const std::string& data_units);

}  // namespace magbench
