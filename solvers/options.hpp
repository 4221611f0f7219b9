// Solver-specific options: each solver declares the keys it accepts, with a default, the allowed values
// or range, and a description. Values arrive as "key=value" strings (the command line's --opt) and are
// checked against the declaration before any solver runs.
//
// For C++ users each solver also has a typed options struct (IterativeOptions, AlsOptions, ...; the list in
// docs/options.md) whose OptionTable binds its members to those keys: the key, the allowed values and the
// description are written once, in the table, and the default is the member's own initialiser. The
// solver's option_specs() is the table's specs(), so what `magbench methods --verbose` prints, what --opt
// is checked against and what the struct holds cannot drift apart.
#pragma once

#include <cstddef>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <type_traits>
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

// Empty when `value` fits the declaration, otherwise the message OptionValues::parse throws for
// --opt key=value ("--opt key: 'value' is not allowed: expected ...").
std::string option_refusal(const OptionSpec& spec, const std::string& value);
// A number as an option's text: the shortest that reads back to the same double ("16", "0.2", "1e-10").
std::string option_text(double value);
// The number of a checked option text. Throws std::logic_error when it is not one.
double option_number(const std::string& text);

// The typed options struct T's binding to its --opt keys. A field is a member of T (or of a base of T):
//   choice   an enum whose values 0, 1, ... are the choices in their order; a bool (the choices "on" and
//            "off", in either order); or a std::string (choices known only at run time, as a refinement's
//            start)
//   real     a double; or a std::optional<double> whose nullopt is the word `special` ("estimate", "auto")
//   integer  an int; or a std::optional<int> whose nullopt is `special` ("all", "default")
// The fields appear in the order they are added, which is the order `methods --verbose` lists them.
// A solver whose stopping test travels in SolverOptions::tolerance / max_iterations rather than in a key
// (twostep, ceres, ml) names the members that own it with common_stopping_test.
template <class T>
class OptionTable {
 public:
  template <class C, class M>
  OptionTable& choice(std::string key, M C::*member, std::vector<std::string> choices, std::string description);
  template <class C, class M>
  OptionTable& real(std::string key, M C::*member, double minimum, double maximum, std::string description,
                    std::string special = {});
  template <class C, class M>
  OptionTable& integer(std::string key, M C::*member, double minimum, double maximum, std::string description,
                       std::string special = {});
  // The members named in messages as their names: "step_tolerance", "max_iterations".
  OptionTable& common_stopping_test(double T::*tolerance, std::string tolerance_name, int T::*max_iterations,
                                    std::string max_iterations_name) {
    tolerance_ = tolerance;
    max_iterations_ = max_iterations;
    tolerance_name_ = std::move(tolerance_name);
    max_iterations_name_ = std::move(max_iterations_name);
    return *this;
  }

  // The declarations, each default the text of a default-constructed T.
  std::vector<OptionSpec> specs() const;
  // "key=value" for every field whose value differs from its default, in table order.
  std::vector<std::string> assignments(const T& options) const;
  // `method_options` with every assignment to one of these keys removed and assignments(options) appended.
  void replace_assignments(std::vector<std::string>& method_options, const T& options) const;
  // T from values checked against specs() (OptionValues::parse; extra keys, such as the embedded ones,
  // are ignored). The common stopping test keeps its default: read_common fills it.
  T read(const OptionValues& values) const;
  // False, with *why (when not null) the message --opt would give, when a field holds a value the
  // declaration refuses; the common stopping test checked as SolverOptions::IsValid checks it.
  bool valid(const T& options, std::string* why) const;

  // The common stopping test, between T and a SolverOptions (a template so that this header need not
  // know it): write sets common.tolerance and common.max_iterations, read_common the reverse.
  template <class Common>
  void write_common(const T& options, Common& common) const {
    if (tolerance_ != nullptr) common.tolerance = options.*tolerance_;
    if (max_iterations_ != nullptr) common.max_iterations = options.*max_iterations_;
  }
  template <class Common>
  void read_common(const Common& common, T& options) const {
    if (tolerance_ != nullptr) options.*tolerance_ = common.tolerance;
    if (max_iterations_ != nullptr) options.*max_iterations_ = common.max_iterations;
  }

 private:
  struct Field {
    OptionSpec spec;  // default_value left empty: specs() fills it from T{}
    std::function<std::string(const T&)> text;
    std::function<void(T&, const std::string&)> assign;  // from a checked text
  };
  OptionTable& add(OptionSpec spec, std::function<std::string(const T&)> text,
                   std::function<void(T&, const std::string&)> assign) {
    fields_.push_back({std::move(spec), std::move(text), std::move(assign)});
    return *this;
  }

  std::vector<Field> fields_;
  double T::*tolerance_ = nullptr;
  int T::*max_iterations_ = nullptr;
  std::string tolerance_name_, max_iterations_name_;
};

// T::table() made once, for an options struct whose table depends on nothing at run time (every solver's but
// the refinements', whose init lists the registry): what a solve reads its options through without building
// the table's strings and functions again (a solve without --opt allocates nothing).
template <class T>
const OptionTable<T>& constant_option_table() {
  static const OptionTable<T> table = T::table();
  return table;
}

// The checks of SolverOptions::IsValid on a stopping test (shared with the typed structs that own one):
// empty, or "<name>: 'value' is not allowed: expected ..." for a tolerance outside [0, 1] or an iteration
// cap outside [1, 1e9], the ranges iterative's tolerance and max_iterations keys accept.
std::string tolerance_refusal(const std::string& name, double tolerance);
std::string max_iterations_refusal(const std::string& name, int max_iterations);

template <class T>
template <class C, class M>
OptionTable<T>& OptionTable<T>::choice(std::string key, M C::*member, std::vector<std::string> choices,
                                       std::string description) {
  static_assert(std::is_base_of_v<C, T>, "a member of the options struct or of a base of it");
  static_assert(std::is_enum_v<M> || std::is_same_v<M, bool> || std::is_same_v<M, std::string>,
                "a choice is an enum, a bool (on/off) or a std::string");
  OptionSpec spec{std::move(key), OptionSpec::Kind::kChoice, {}, std::move(description), choices, 0, 0, ""};
  if constexpr (std::is_same_v<M, bool>) {
    return add(
        std::move(spec), [member](const T& o) { return std::string(o.*member ? "on" : "off"); },
        [member](T& o, const std::string& text) { o.*member = text == "on"; });
  } else if constexpr (std::is_same_v<M, std::string>) {
    return add(
        std::move(spec), [member](const T& o) { return o.*member; },
        [member](T& o, const std::string& text) { o.*member = text; });
  } else {
    // An enum value outside the list reads as its number, which the check then refuses.
    return add(
        std::move(spec),
        [member, choices](const T& o) {
          const auto index = static_cast<std::size_t>(o.*member);
          return index < choices.size() ? choices[index] : std::to_string(static_cast<long long>(o.*member));
        },
        [member, choices](T& o, const std::string& text) {
          for (std::size_t i = 0; i < choices.size(); ++i) {
            if (choices[i] == text) o.*member = static_cast<M>(i);
          }
        });
  }
}

template <class T>
template <class C, class M>
OptionTable<T>& OptionTable<T>::real(std::string key, M C::*member, double minimum, double maximum,
                                     std::string description, std::string special) {
  static_assert(std::is_base_of_v<C, T>, "a member of the options struct or of a base of it");
  static_assert(std::is_same_v<M, double> || std::is_same_v<M, std::optional<double>>,
                "a real option is a double, or a std::optional<double> for one with a special word");
  OptionSpec spec{std::move(key), OptionSpec::Kind::kReal, {}, std::move(description), {}, minimum, maximum, special};
  if constexpr (std::is_same_v<M, double>) {
    return add(
        std::move(spec), [member](const T& o) { return option_text(o.*member); },
        [member](T& o, const std::string& text) { o.*member = option_number(text); });
  } else {
    return add(
        std::move(spec), [member, special](const T& o) { return o.*member ? option_text(*(o.*member)) : special; },
        [member, special](T& o, const std::string& text) {
          o.*member = text == special ? std::nullopt : std::optional<double>(option_number(text));
        });
  }
}

template <class T>
template <class C, class M>
OptionTable<T>& OptionTable<T>::integer(std::string key, M C::*member, double minimum, double maximum,
                                        std::string description, std::string special) {
  static_assert(std::is_base_of_v<C, T>, "a member of the options struct or of a base of it");
  static_assert(std::is_same_v<M, int> || std::is_same_v<M, std::optional<int>>,
                "an integer option is an int, or a std::optional<int> for one with a special word");
  OptionSpec spec{std::move(key), OptionSpec::Kind::kInteger, {}, std::move(description), {}, minimum, maximum,
                  special};
  if constexpr (std::is_same_v<M, int>) {
    return add(
        std::move(spec), [member](const T& o) { return std::to_string(o.*member); },
        [member](T& o, const std::string& text) { o.*member = static_cast<int>(option_number(text)); });
  } else {
    return add(
        std::move(spec), [member, special](const T& o) { return o.*member ? std::to_string(*(o.*member)) : special; },
        [member, special](T& o, const std::string& text) {
          o.*member = text == special ? std::nullopt : std::optional<int>(static_cast<int>(option_number(text)));
        });
  }
}

template <class T>
std::vector<OptionSpec> OptionTable<T>::specs() const {
  const T defaults{};
  std::vector<OptionSpec> specs;
  specs.reserve(fields_.size());
  for (const Field& field : fields_) {
    specs.push_back(field.spec);
    specs.back().default_value = field.text(defaults);
  }
  return specs;
}

template <class T>
std::vector<std::string> OptionTable<T>::assignments(const T& options) const {
  const T defaults{};
  std::vector<std::string> list;
  for (const Field& field : fields_) {
    if (std::string value = field.text(options); value != field.text(defaults)) {
      list.push_back(field.spec.key + "=" + value);
    }
  }
  return list;
}

template <class T>
void OptionTable<T>::replace_assignments(std::vector<std::string>& method_options, const T& options) const {
  std::erase_if(method_options, [this](const std::string& assignment) {
    const std::string key = assignment.substr(0, assignment.find('='));
    for (const Field& field : fields_) {
      if (field.spec.key == key) return true;
    }
    return false;
  });
  for (std::string& assignment : assignments(options)) method_options.push_back(std::move(assignment));
}

template <class T>
T OptionTable<T>::read(const OptionValues& values) const {
  T options{};
  for (const Field& field : fields_) field.assign(options, values.text(field.spec.key));
  return options;
}

template <class T>
bool OptionTable<T>::valid(const T& options, std::string* why) const {
  std::string problem;
  for (const Field& field : fields_) {
    if (problem = option_refusal(field.spec, field.text(options)); !problem.empty()) break;
  }
  if (problem.empty() && tolerance_ != nullptr) problem = tolerance_refusal(tolerance_name_, options.*tolerance_);
  if (problem.empty() && max_iterations_ != nullptr) {
    problem = max_iterations_refusal(max_iterations_name_, options.*max_iterations_);
  }
  if (!problem.empty() && why != nullptr) *why = problem;
  return problem.empty();
}

}  // namespace magbench
