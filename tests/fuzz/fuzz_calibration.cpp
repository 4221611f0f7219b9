// libFuzzer target of what `magbench apply CALIBRATION` reads: the format detected from the content, then a
// calibration JSON (3-D or planar) or any export format read back. An accepted calibration is finite.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <variant>

#include "magbench/firmware/exports.hpp"
#include "tests/fuzz/fuzz_support.hpp"

namespace {

template <int Dim>
bool finite(const magbench::Calibration<Dim>& c) {
  return c.compensation_matrix.allFinite() && c.offset.allFinite() && std::isfinite(c.field_norm);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text = magbench::fuzz::text_of(data, size);
  magbench::fuzz::accept_or_refuse([&] {
    const magbench::ExportFormat format = magbench::detect_export_format(text, "fuzz.cal");
    const magbench::ImportedCalibration imported = magbench::import_calibration(text, format, "fuzz.cal");
    const magbench::AnyCalibration& calibration = imported.calibration;
    magbench::fuzz::require(std::visit([](const auto& c) { return finite(c); }, calibration),
                            "an accepted calibration is finite");
  });
  return 0;
}
