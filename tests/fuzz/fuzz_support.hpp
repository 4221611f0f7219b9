// What every libFuzzer target here checks: a parser either accepts its input or refuses it with an
// InputError (the CLI's exit 2 with a message). Any other exception would reach the user as "internal
// error", which the project counts as a defect: the target aborts with its message, so libFuzzer keeps the
// input as a crash.
#pragma once

#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>
#include <string_view>

#include "magbench/models/types.hpp"

namespace magbench::fuzz {

template <class Parse>
void accept_or_refuse(Parse&& parse) {
  try {
    parse();
  } catch (const InputError&) {
  } catch (const std::exception& e) {
    std::fprintf(stderr, "not an InputError: %s\n", e.what());
    std::abort();
  }
}

// A finding that is not an exception: an accepted input whose result breaks a promise.
inline void require(bool promise, const char* what) {
  if (promise) return;
  std::fprintf(stderr, "broken promise: %s\n", what);
  std::abort();
}

inline std::string_view text_of(const unsigned char* data, std::size_t size) {
  return {reinterpret_cast<const char*>(data), size};
}

}  // namespace magbench::fuzz
