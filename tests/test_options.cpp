// Solver options (solvers/options.cpp): "key=value" assignments parsed against a solver's declaration,
// with its defaults, and refused with the accepted keys, choices or range.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "magbench/solvers/options.hpp"
#include "tests/solver_support.hpp"

namespace magbench {
namespace {

TEST(Options, ParsedAgainstTheDeclaration) {
  const std::vector<OptionSpec> specs = {
      {"update", OptionSpec::Kind::kChoice, "consistent", "offset update", {"consistent", "literal"}, 0, 0, ""},
      {"window", OptionSpec::Kind::kInteger, "10", "window size", {}, 10, 1000, ""},
      {"scale", OptionSpec::Kind::kReal, "1.5", "loss scale", {}, 0, 1e9, "auto"}};
  const OptionValues defaults = OptionValues::parse(specs, {}, "m");
  EXPECT_EQ(defaults.text("update"), "consistent");
  EXPECT_EQ(defaults.integer("window"), 10);
  const OptionValues given = OptionValues::parse(specs, {"update=literal", "window=20", "scale=0.25"}, "m");
  EXPECT_EQ(given.text("update"), "literal");
  EXPECT_EQ(given.integer("window"), 20);
  EXPECT_EQ(given.real("scale"), 0.25);
  EXPECT_TRUE(OptionValues::parse(specs, {"scale=auto"}, "m").is_special("scale", specs[2]));
  const auto message = [&](const std::string& assignment) {
    try {
      OptionValues::parse(specs, {assignment}, "m");
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_TRUE(contains(message("nope=1"), "method 'm' has no option 'nope'; its options: update, window, scale"));
  EXPECT_TRUE(contains(message("update=both"), "expected one of consistent, literal"));
  EXPECT_TRUE(contains(message("window=9"), "a whole number in [10, 1000]"));
  EXPECT_TRUE(contains(message("window=12.5"), "a whole number"));
  EXPECT_TRUE(contains(message("scale=abc"), "a number in [0, 1000000000] or auto"));
  EXPECT_TRUE(contains(message("update"), "expected update=VALUE"));
  EXPECT_TRUE(contains(message("x=1"), "method 'm' has no option 'x'"));
}

}  // namespace
}  // namespace magbench
