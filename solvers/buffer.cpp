#include "magbench/solvers/buffer.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <numeric>

#include "magbench/models/units.hpp"
#include "magbench/solvers/ardupilot.hpp"
#include "magbench/solvers/motioncal.hpp"

namespace magbench {
namespace {

// The samples of `indices`, in file order (the fit reads them as a recording).
template <int Dim>
Samples<Dim> columns_in_file_order(const Samples<Dim>& samples, std::vector<Eigen::Index> indices) {
  std::sort(indices.begin(), indices.end());
  Samples<Dim> out(Dim, static_cast<Eigen::Index>(indices.size()));
  for (std::size_t k = 0; k < indices.size(); ++k) out.col(static_cast<Eigen::Index>(k)) = samples.col(indices[k]);
  return out;
}

// Each firmware's selection runs in its own units, as its calibrator does.
Samples<3> in_units(const Samples<3>& samples, const std::string& data_units, const char* units, const char* policy) {
  if (data_units.empty()) {
    throw InputError(
        fmt::format("--opt buffer_policy={}: the firmware's buffer works in {}: give the data's units "
                    "(--units nT, uT, mG or G)",
                    policy, units));
  }
  return samples_in_units(samples, data_units, units);
}

Samples<3> motioncal_selection(const Samples<3>& samples, int capacity, const std::string& data_units) {
  return columns_in_file_order(samples, motioncal_buffer(in_units(samples, data_units, "uT", "motioncal"), capacity));
}

Samples<3> ardupilot_selection(const Samples<3>& samples, int capacity, const std::string& data_units) {
  if (capacity != ardupilot::kNumSamples) {
    throw InputError(
        fmt::format("--opt buffer_policy=ardupilot: ArduPilot's buffer holds {} samples "
                    "(COMPASS_CAL_NUM_SAMPLES), not {}: give buffer={}",
                    ardupilot::kNumSamples, capacity, ardupilot::kNumSamples));
  }
  return columns_in_file_order(samples, ardupilot_buffer(in_units(samples, data_units, "mG", "ardupilot")));
}

// The firmware selections, by name.
struct FirmwareBufferPolicy {
  const char* name;
  FirmwareBufferSelection select;
};

constexpr FirmwareBufferPolicy kFirmwareBufferPolicies[] = {
    {"motioncal", motioncal_selection},
    {"ardupilot", ardupilot_selection},
};

const FirmwareBufferPolicy* firmware_policy(const std::string& policy) {
  for (const auto& entry : kFirmwareBufferPolicies) {
    if (policy == entry.name) return &entry;
  }
  return nullptr;
}

// SplitMix64 (Steele, Lea & Flood 2014): a tiny generator whose sequence is fixed by its seed on every
// platform, unlike std::uniform_int_distribution's.
class SplitMix64 {
 public:
  explicit SplitMix64(std::uint64_t seed) : state_(seed) {}
  std::uint64_t next() {
    std::uint64_t z = (state_ += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
  }
  // Uniform in [0, bound) without modulo bias: draws below 2^64 mod bound are rejected.
  std::uint64_t below(std::uint64_t bound) {
    const std::uint64_t reject_below = (0 - bound) % bound;
    for (;;) {
      const std::uint64_t x = next();
      if (x >= reject_below) return x % bound;
    }
  }

 private:
  std::uint64_t state_;
};

}  // namespace

OptionTable<EmbeddedOptions> EmbeddedOptions::table() {
  using O = EmbeddedOptions;
  OptionTable<O> table;
  table
      .choice("precision", &O::precision, {"double", "float"},
              "embedded: float rounds the samples to float and accumulates the moments in float (what stays double: "
              "`methods --verbose`)")
      .integer("buffer", &O::buffer, 1, 1e9,
               "embedded: fit only the samples a buffer of this many keeps (all when it holds every sample)", "all")
      .choice("buffer_policy", &O::buffer_policy, {"first", "reservoir", "motioncal", "ardupilot"},
              "embedded: which samples the buffer keeps: the first K, a seeded uniform reservoir, or a firmware's own "
              "rule");
  return table;
}

namespace {

std::string policy_without_buffer(const std::string& policy) {
  return fmt::format("--opt buffer_policy={}: a policy selects samples only for a buffer; give --opt buffer=K too",
                     policy);
}

}  // namespace

bool EmbeddedOptions::IsValid(std::string* why) const {
  const OptionTable<EmbeddedOptions> t = table();
  if (!t.valid(*this, why)) return false;
  if (!buffer && buffer_policy != BufferPolicy::kFirst) {
    for (const OptionSpec& spec : t.specs()) {
      if (spec.key == "buffer_policy" && why != nullptr) {
        *why = policy_without_buffer(spec.choices[static_cast<std::size_t>(buffer_policy)]);
      }
    }
    return false;
  }
  return true;
}

std::vector<OptionSpec> embedded_option_specs() { return EmbeddedOptions::table().specs(); }

std::vector<std::string> mcu_constraint_options() {
  return {"precision=float", fmt::format("buffer={}", kMcuBufferSamples),
          fmt::format("buffer_policy={}", kMcuBufferPolicy)};
}

std::string mcu_constraint_description() {
  // kMcuBufferPolicy is "reservoir" (buffer.hpp says why).
  return fmt::format(
      "precision=float, buffer={} samples, buffer_policy={} (a uniform sample of the recording, fixed "
      "seed {:#x}; MotionCal's own selection, which needs the data's units, is buffer_policy=motioncal)",
      kMcuBufferSamples, kMcuBufferPolicy, kReservoirSeed);
}

EmbeddedSettings embedded_settings(const OptionValues& values, const std::vector<std::string>& assignments) {
  const EmbeddedOptions typed = constant_option_table<EmbeddedOptions>().read(values);
  EmbeddedSettings settings;
  settings.precision = typed.precision;
  settings.buffer_policy = values.text("buffer_policy");
  const bool policy_given = std::any_of(assignments.begin(), assignments.end(),
                                        [](const std::string& a) { return a.rfind("buffer_policy=", 0) == 0; });
  if (!typed.buffer) {
    if (policy_given) throw InputError(policy_without_buffer(settings.buffer_policy));
    return settings;
  }
  settings.buffer_samples = *typed.buffer;
  return settings;
}

std::vector<Eigen::Index> first_buffer(Eigen::Index count, int capacity) {
  std::vector<Eigen::Index> kept(static_cast<std::size_t>(std::min<Eigen::Index>(count, capacity)));
  std::iota(kept.begin(), kept.end(), Eigen::Index{0});
  return kept;
}

std::vector<Eigen::Index> reservoir_buffer(Eigen::Index count, int capacity, std::uint64_t seed) {
  std::vector<Eigen::Index> kept = first_buffer(count, capacity);
  // Algorithm R (Vitter 1985): sample i (0-based, i >= K) replaces slot j, drawn uniformly from [0, i], when
  // j < K; every sample is then kept with probability K / N.
  SplitMix64 generator(seed);
  for (Eigen::Index i = capacity; i < count; ++i) {
    const auto j = static_cast<Eigen::Index>(generator.below(static_cast<std::uint64_t>(i) + 1));
    if (j < capacity) kept[static_cast<std::size_t>(j)] = i;
  }
  std::sort(kept.begin(), kept.end());  // in file order: the fit reads them as a recording
  return kept;
}

template <int Dim>
Samples<Dim> buffered_samples(const Samples<Dim>& samples, const EmbeddedSettings& settings,
                              const std::string& data_units) {
  const int capacity = settings.buffer_samples;
  if (const FirmwareBufferPolicy* entry = firmware_policy(settings.buffer_policy); entry != nullptr) {
    if constexpr (Dim == 3) {
      return entry->select(samples, capacity, data_units);
    } else {
      throw InputError(
          fmt::format("--opt buffer_policy={}: the firmware's buffer takes 3-D samples, not planar ones", entry->name));
    }
  }
  if (capacity <= 0 || samples.cols() <= capacity) return samples;
  return columns_in_file_order(samples, settings.buffer_policy == "reservoir"
                                            ? reservoir_buffer(samples.cols(), capacity)
                                            : first_buffer(samples.cols(), capacity));
}

template Samples<2> buffered_samples<2>(const Samples<2>&, const EmbeddedSettings&, const std::string&);
template Samples<3> buffered_samples<3>(const Samples<3>&, const EmbeddedSettings&, const std::string&);

}  // namespace magbench
