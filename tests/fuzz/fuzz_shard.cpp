// libFuzzer target of `magbench merge SHARD...`: a shard's trials.json read, merged alone and, when that is
// complete, with itself (which must be refused), and reduced to the rows merge writes.
#include <cstddef>
#include <cstdint>

#include "magbench/compare/experiment.hpp"
#include "magbench/io/json_io.hpp"
#include "tests/fuzz/fuzz_support.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(magbench::fuzz::text_of(data, size));
  magbench::fuzz::accept_or_refuse([&] {
    const magbench::TrialResults shard =
        magbench::trials_from_json(magbench::parse_json_text(text, "a/trials.json"), "a/trials.json");
    const magbench::TrialResults merged = magbench::merge_trials({shard}, {"a/trials.json"});
    bool twice_refused = false;
    try {
      magbench::merge_trials({shard, shard}, {"a/trials.json", "b/trials.json"});
    } catch (const magbench::InputError&) {
      twice_refused = true;
    }
    magbench::fuzz::require(twice_refused, "a complete shard merged with itself is refused");
    const auto rows = magbench::reduce_trials(merged);
    magbench::comparison_csv(rows);
    magbench::comparison_json(merged.experiment, merged.description, rows).dump();
    magbench::comparison_markdown(merged.experiment, merged.description, rows);
  });
  return 0;
}
