// Scenarios (simulate/scenario.cpp): unknown and bad fields refused, the resolved form parses back to the
// same scenario, and overrides follow dotted paths.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <string>

#include "magbench/models/types.hpp"
#include "magbench/simulate/scenario.hpp"

namespace magbench {
namespace {

Scenario scenario(const nlohmann::json& document) { return scenario_from_json(document, "test"); }

TEST(Scenario, RejectsUnknownAndBadFields) {
  const auto message = [](const nlohmann::json& doc) {
    try {
      scenario_from_json(doc, "s.json");
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message({{"sensor", {{"hardiron", {1, 2, 3}}}}}).find("s.json: sensor.hardiron: unknown field"),
            std::string::npos);
  EXPECT_NE(message({{"noies", {}}}).find("noies: unknown field"), std::string::npos);
  EXPECT_NE(message({{"sensor", {{"hard_iron", {1, 2}}}}}).find("sensor.hard_iron: expected an array of 3 numbers"),
            std::string::npos);
  EXPECT_NE(message({{"sampling", {{"pattern", "spiral"}}}}).find("expected one of uniform, cap, planar, tumble"),
            std::string::npos);
  EXPECT_NE(message({{"noise", {{"sigma", -1}}}}).find("noise.sigma: -1 is out of range"), std::string::npos);
  EXPECT_NE(message({{"sampling", {{"samples", 10.5}}}}).find("expected a whole number"), std::string::npos);
  EXPECT_NE(message({{"field", {{"vector", {1, 0, 0}}, {"magnitude", 2}}}}).find("not both"), std::string::npos);
  EXPECT_NE(message({{"sensor", {{"soft_iron", {{-1, 0, 0}, {0, 0, 0}, {0, 0, 0}}}}}}).find("singular"),
            std::string::npos);
}

TEST(Scenario, ResolvedFormParsesBackToTheSameScenario) {
  const Scenario s =
      scenario({{"sensor", {{"hard_iron", {1, 2, 3}}}}, {"disturbance", {{"object", "B"}, {"distance_cm", 5}}}});
  const Scenario again = scenario_from_json(scenario_to_json(s), "resolved");
  EXPECT_EQ(scenario_to_json(again), scenario_to_json(s));
}

TEST(Scenario, OverridesFollowDottedPaths) {
  nlohmann::json doc = {{"sampling", {{"samples", 10}}}};
  apply_override(doc, "sampling.pattern=cap");
  apply_override(doc, "noise.sigma=0.5");
  apply_override(doc, "sensor.hard_iron=[1,2,3]");
  const Scenario s = scenario(doc);
  EXPECT_EQ(s.pattern, SamplingPattern::kCap);
  EXPECT_EQ(s.noise_sigma, 0.5);
  EXPECT_EQ(s.sensor.hard_iron, Vector3(1, 2, 3));
  EXPECT_THROW(apply_override(doc, "novalue"), InputError);
}

}  // namespace
}  // namespace magbench
