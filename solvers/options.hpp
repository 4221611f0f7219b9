// Solver-specific options: each solver declares the keys it accepts, with a default, the allowed values
// or range, and a description. Values arrive as "key=value" strings (the command line's --opt) and are
// checked against the declaration before any solver runs.
#pragma once

#include <map>
#include <string>
#include <vector>

namespace magbench {

struct OptionSpec {
  enum class Kind { kChoice, kReal, kInteger };
  std::string key;
  Kind kind = Kind::kChoice;
  std::string default_value;
  std::string description;
  std::vector<std::string> choices;  // kChoice
  double minimum = 0.0;              // kReal, kInteger (inclusive)
  double maximum = 0.0;
  std::string special;  // kReal, kInteger: a word accepted besides numbers ("estimate", "auto")

  // "one of a, b, c" or "a number in [lo, hi]".
  std::string allowed() const;
};

// Checked option values: every declared key has a value (its default unless given).
class OptionValues {
 public:
  OptionValues() = default;
  // Parses "key=value" assignments against the declarations. Throws InputError naming the bad key or
  // value and what is allowed.
  static OptionValues parse(const std::vector<OptionSpec>& specs, const std::vector<std::string>& assignments,
                            const std::string& solver_name);

  const std::string& text(const std::string& key) const;
  double real(const std::string& key) const;
  bool is_special(const std::string& key, const OptionSpec& spec) const { return text(key) == spec.special; }
  int integer(const std::string& key) const;
  const std::map<std::string, std::string>& all() const { return values_; }

 private:
  std::map<std::string, std::string> values_;
};

}  // namespace magbench
