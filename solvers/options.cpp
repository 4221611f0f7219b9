#include "magbench/solvers/options.hpp"

#include <fmt/format.h>

#include <set>
#include <fmt/ranges.h>

#include <charconv>
#include <cmath>
#include <stdexcept>

#include "magbench/models/types.hpp"

namespace magbench {
namespace {

bool parse_number(const std::string& text, double& value) {
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(text.data(), end, value);
  return ec == std::errc() && ptr == end && std::isfinite(value);
}

// Empty when the value fits the declaration, otherwise what is wrong with it.
std::string check_value(const OptionSpec& spec, const std::string& value) {
  if (spec.kind == OptionSpec::Kind::kChoice) {
    for (const auto& choice : spec.choices) {
      if (value == choice) return {};
    }
    return fmt::format("'{}' is not allowed: expected {}", value, spec.allowed());
  }
  if (!spec.special.empty() && value == spec.special) return {};
  double x = 0.0;
  if (!parse_number(value, x) || (spec.kind == OptionSpec::Kind::kInteger && std::floor(x) != x) || x < spec.minimum ||
      x > spec.maximum) {
    return fmt::format("'{}' is not allowed: expected {}", value, spec.allowed());
  }
  return {};
}

}  // namespace

std::string OptionSpec::allowed() const {
  switch (kind) {
    case Kind::kChoice:
      return fmt::format("one of {}", fmt::join(choices, ", "));
    case Kind::kReal:
      return fmt::format("a number in [{}, {}]{}", minimum, maximum, special.empty() ? "" : " or " + special);
    case Kind::kInteger:
      return fmt::format("a whole number in [{}, {}]{}", minimum, maximum, special.empty() ? "" : " or " + special);
  }
  return {};
}

OptionValues OptionValues::parse(const std::vector<OptionSpec>& specs, const std::vector<std::string>& assignments,
                                 const std::string& solver_name) {
  OptionValues values;
  for (const auto& spec : specs) values.values_[spec.key] = spec.default_value;
  std::set<std::string> given;
  for (const auto& assignment : assignments) {
    const auto equals = assignment.find('=');
    const std::string key = assignment.substr(0, equals);
    const OptionSpec* spec = nullptr;
    for (const auto& candidate : specs) {
      if (candidate.key == key) spec = &candidate;
    }
    if (spec == nullptr) {
      std::vector<std::string> keys;
      for (const auto& candidate : specs) keys.push_back(candidate.key);
      throw InputError(fmt::format("--opt '{}': method '{}' has no option '{}'; its options: {}", assignment,
                                   solver_name, key, keys.empty() ? "none" : fmt::format("{}", fmt::join(keys, ", "))));
    }
    if (equals == std::string::npos) {
      throw InputError(fmt::format("--opt '{}': expected {}=VALUE with VALUE {}", assignment, key, spec->allowed()));
    }
    const std::string value = assignment.substr(equals + 1);
    if (!given.insert(key).second) {
      throw InputError(fmt::format("--opt {}: given twice for method '{}' (which one was meant?)", key, solver_name));
    }
    if (const std::string problem = check_value(*spec, value); !problem.empty()) {
      throw InputError(fmt::format("--opt {}: {}", key, problem));
    }
    values.values_[key] = value;
  }
  return values;
}

const std::string& OptionValues::text(const std::string& key) const {
  const auto it = values_.find(key);
  if (it == values_.end()) throw std::logic_error("undeclared solver option '" + key + "'");
  return it->second;
}

double OptionValues::real(const std::string& key) const {
  double x = 0.0;
  if (!parse_number(text(key), x)) throw std::logic_error("solver option '" + key + "' is not a number");
  return x;
}

int OptionValues::integer(const std::string& key) const { return static_cast<int>(real(key)); }

}  // namespace magbench
