// libFuzzer target for the recording reader: any bytes either parse or give an InputError; never a crash,
// a hang, a sanitizer report, or a value that is not finite.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "magbench/io/csv.hpp"
#include "magbench/models/types.hpp"

namespace {

void read_with(std::string_view text, const magbench::ReadOptions& options) {
  try {
    const magbench::SampleTable table = magbench::parse_samples(text, options, "fuzz");
    if (!table.values.allFinite() || table.values.cols() == 0 ||
        table.values.rows() != static_cast<Eigen::Index>(options.columns.size())) {
      std::abort();  // the reader promised finite values, at least one row, one row per column
    }
  } catch (const magbench::InputError&) {
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  read_with(text, {{"x", "y", "z"}});
  read_with(text, {{"mx", "my", "mz"}, 0.15, false});
  read_with(text, {{"4", "5", "6"}});
  read_with(text, {{"2", "1"}, 1e300});
  return 0;
}
