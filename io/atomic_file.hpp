// Outputs are written to a temporary file beside the target and renamed over it, so an interrupted run
// leaves either the old file or the new one, never half of one.
#pragma once

#include <string>
#include <string_view>

namespace magbench {

// Throws InputError naming the path when the file cannot be written.
void write_file_atomically(const std::string& path, std::string_view content);

}  // namespace magbench
