#include "magbench/solvers/options.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <charconv>
#include <cmath>
#include <set>
#include <stdexcept>

#include "magbench/models/types.hpp"
#include "magbench/models/units.hpp"
#include "magbench/solvers/solver.hpp"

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

std::string option_refusal(const OptionSpec& spec, const std::string& value) {
  const std::string problem = check_value(spec, value);
  return problem.empty() ? problem : fmt::format("--opt {}: {}", spec.key, problem);
}

std::string option_text(double value) { return fmt::format("{}", value); }

double option_number(const std::string& text) {
  double x = 0.0;
  if (!parse_number(text, x)) throw std::logic_error("option text '" + text + "' is not a number");
  return x;
}

// The ranges of iterative's tolerance and max_iterations keys (iterative.cpp), for every stopping test.
std::string tolerance_refusal(const std::string& name, double tolerance) {
  const OptionSpec spec{name, OptionSpec::Kind::kReal, {}, {}, {}, 0, 1, ""};
  const std::string problem = check_value(spec, option_text(tolerance));
  return problem.empty() ? problem : fmt::format("{}: {}", name, problem);
}

std::string max_iterations_refusal(const std::string& name, int max_iterations) {
  const OptionSpec spec{name, OptionSpec::Kind::kInteger, {}, {}, {}, 1, 1e9, ""};
  const std::string problem = check_value(spec, std::to_string(max_iterations));
  return problem.empty() ? problem : fmt::format("{}: {}", name, problem);
}

bool SolverOptions::IsValid(std::string* why) const {
  std::string problem;
  // The reference field's messages are solve()'s (solver.cpp, run_in_own_units).
  if (field_norm && !(std::isfinite(*field_norm) && *field_norm > 0.0)) {
    problem = fmt::format("the reference field must be a positive number, not {}", *field_norm);
  } else if (field_norm && !(*field_norm >= kSmallestField && *field_norm <= kLargestField)) {
    problem = fmt::format(
        "the reference field {:g} is outside {:g} .. {:g}, the range the calibration's "
        "arithmetic represents: give it in another unit (and --scale the readings alike)",
        *field_norm, kSmallestField, kLargestField);
  } else if (!data_units.empty()) {
    try {
      nanotesla_per_unit(data_units);
    } catch (const InputError& e) {
      problem = e.what();
    }
  }
  if (problem.empty()) {
    const OptionSpec ratio{"degeneracy_ratio", OptionSpec::Kind::kReal, {}, {}, {}, 0, 1, ""};
    if (std::string bad = check_value(ratio, option_text(degeneracy_ratio)); !bad.empty()) {
      problem = "degeneracy_ratio: " + bad;
    }
  }
  if (problem.empty()) problem = tolerance_refusal("tolerance", tolerance);
  if (problem.empty()) problem = max_iterations_refusal("max_iterations", max_iterations);
  if (problem.empty()) {
    const OptionSpec spec{"threads", OptionSpec::Kind::kInteger, {}, {}, {}, 1, kMaxThreads, ""};
    if (std::string bad = check_value(spec, std::to_string(threads)); !bad.empty()) problem = "threads: " + bad;
  }
  if (!problem.empty() && why != nullptr) *why = problem;
  return problem.empty();
}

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
    if (std::string problem = option_refusal(*spec, value); !problem.empty()) throw InputError(problem);
    values.values_[key] = value;
  }
  return values;
}

const std::string& OptionValues::text(const std::string& key) const {
  const auto it = values_.find(key);
  if (it == values_.end()) throw std::logic_error("undeclared solver option '" + key + "'");
  return it->second;
}

double OptionValues::real(const std::string& key) const { return option_number(text(key)); }

int OptionValues::integer(const std::string& key) const { return static_cast<int>(real(key)); }

}  // namespace magbench
