// JSON text as MagBench reads it: parsing that names the file:line:column of a problem, and the positions of
// every value for errors found after parsing. Depends on nothing but nlohmann and models/types.hpp, so that
// the scenario reader and the external-solver protocol can use it below the report layer (io/json_io.hpp).
#pragma once

#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

namespace magbench {

// Parses a JSON file or text; throws InputError with the source, line and column of a syntax error, a
// number beyond double's range (1e400) or a repeated key in an object (which nlohmann would keep the
// last of without a word).
nlohmann::json read_json_file(const std::string& path);
nlohmann::json parse_json_text(const std::string& text, const std::string& source);

// A parsed JSON file that also knows where each of its values starts, for errors found after parsing
// (a wrong type, a value out of range) to name the file:line:column.
struct JsonDocument {
  nlohmann::json value;
  std::string source;
  std::string text;
  std::map<std::string, std::size_t> offsets;  // JSON pointer ("/figures/0/cell") -> byte offset of its value
  // "source:line:column" of the value at the pointer, or the source alone when it has no such value.
  std::string where(const std::string& pointer) const;
};
JsonDocument read_json_document(const std::string& path);
JsonDocument parse_json_document(const std::string& text, const std::string& source);
// A non-negative JSON integer: nlohmann keeps one built in code as signed and one parsed from text as unsigned.
bool is_whole_number(const nlohmann::json& value);
// "source:line:column" (1-based) of a byte offset in a text, for an editor to jump to.
std::string text_location(std::string_view text, std::size_t offset, const std::string& source);
// The whole file as text; throws InputError when it cannot be opened.
std::string read_text_file(const std::string& path);

}  // namespace magbench
