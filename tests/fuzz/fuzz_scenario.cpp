// libFuzzer target of `magbench simulate SCENARIO --set PATH=VALUE`: the input's first line is one --set
// assignment (empty: none), the rest the scenario JSON. An accepted scenario of at most 2000 samples is also
// simulated: its readings must be finite (a scenario the simulator cannot represent is to be refused).
#include <cstddef>
#include <cstdint>

#include "magbench/io/json_io.hpp"
#include "magbench/simulate/simulator.hpp"
#include "tests/fuzz/fuzz_support.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view input = magbench::fuzz::text_of(data, size);
  const std::size_t newline = input.find('\n');
  const std::string assignment(input.substr(0, newline == std::string_view::npos ? input.size() : newline));
  const std::string text(newline == std::string_view::npos ? std::string_view() : input.substr(newline + 1));
  magbench::fuzz::accept_or_refuse([&] {
    nlohmann::json document = magbench::parse_json_text(text, "fuzz.json");
    if (!assignment.empty()) magbench::apply_override(document, assignment);
    const magbench::Scenario scenario = magbench::scenario_from_json(document, "fuzz.json");
    if (scenario.samples > 2000) return;
    const magbench::Recording recording = magbench::simulate(scenario);
    magbench::fuzz::require(recording.raw.allFinite(), "simulated readings are finite");
  });
  return 0;
}
