// libFuzzer target of `magbench compare EXPERIMENT`'s parsing: the experiment JSON (with every cell's
// scenario, which experiment_from_json checks before any trial runs). Relative scenario paths resolve
// against bench/experiments/, as for the committed experiments.
#include <cstddef>
#include <cstdint>

#include "magbench/compare/experiment.hpp"
#include "magbench/io/json_io.hpp"
#include "tests/fuzz/fuzz_support.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(magbench::fuzz::text_of(data, size));
  magbench::fuzz::accept_or_refuse([&] {
    const magbench::Experiment e = magbench::experiment_from_json(
        magbench::parse_json_text(text, "fuzz.json"), "fuzz.json", MAGBENCH_SOURCE_DIR "/bench/experiments");
    magbench::fuzz::require(e.trials > 0 && !e.solvers.empty(), "an accepted experiment has trials and solvers");
  });
  return 0;
}
