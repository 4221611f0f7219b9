#include "magbench/io/json_document.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <iterator>
#include <set>
#include <string_view>

#include "magbench/io/atomic_file.hpp"
#include "magbench/models/types.hpp"

namespace magbench {

using nlohmann::json;

std::string text_location(std::string_view text, std::size_t offset, const std::string& source) {
  const std::size_t at = std::min(offset, text.size());
  const auto line = 1 + std::count(text.begin(), text.begin() + static_cast<std::ptrdiff_t>(at), '\n');
  const std::size_t last_newline = at == 0 ? std::string_view::npos : text.rfind('\n', at - 1);
  const std::size_t column = last_newline == std::string_view::npos ? at + 1 : at - last_newline;
  return fmt::format("{}:{}:{}", source, line, column);
}

namespace {

// A second pass over a JSON text that nlohmann accepted (or refused only for a number's range): where
// each value starts, by JSON pointer, and the first problem nlohmann's DOM does not report with a place.
class JsonScanner {
 public:
  JsonScanner(std::string_view text, bool record_offsets) : text_(text), record_(record_offsets) {
    if (text_.substr(0, 3) == "\xEF\xBB\xBF") pos_ = 3;  // nlohmann skips a UTF-8 byte-order mark too
  }

  void scan() { value("", 0); }

  std::map<std::string, std::size_t> offsets;
  std::string problem;
  std::size_t problem_at = 0;

 private:
  // Deeper than any MagBench file; also bounds this recursion.
  static constexpr int kMaxDepth = 256;

  char peek() const { return pos_ < text_.size() ? text_[pos_] : '\0'; }
  void skip_space() {
    while (pos_ < text_.size() &&
           (text_[pos_] == ' ' || text_[pos_] == '\t' || text_[pos_] == '\n' || text_[pos_] == '\r'))
      ++pos_;
  }
  bool fail(std::size_t at, std::string what) {
    if (problem.empty()) {
      problem = std::move(what);
      problem_at = at;
    }
    stopped_ = true;
    return false;
  }

  // The decoded string at pos_ (an opening quote), pos_ left after it.
  bool string_token(std::string& decoded) {
    const std::size_t start = pos_++;
    while (pos_ < text_.size() && text_[pos_] != '"') pos_ += text_[pos_] == '\\' ? 2 : 1;
    if (pos_ >= text_.size()) return stopped_ = true, false;
    ++pos_;
    decoded = json::parse(text_.substr(start, pos_ - start), nullptr, false).get<std::string>();
    return true;
  }

  static std::string pointer_token(const std::string& key) {
    std::string escaped;
    for (const char c : key) escaped += c == '~' ? std::string("~0") : c == '/' ? std::string("~1") : std::string(1, c);
    return escaped;
  }

  bool value(const std::string& pointer, int depth) {
    skip_space();
    if (record_) offsets.emplace(pointer, pos_);
    if (depth > kMaxDepth) return fail(pos_, fmt::format("nested deeper than {} levels", kMaxDepth));
    const char c = peek();
    if (c == '{' || c == '[') {
      const bool object = c == '{';
      ++pos_;
      skip_space();
      if (peek() == (object ? '}' : ']')) return ++pos_, true;
      std::set<std::string> keys;
      for (std::size_t index = 0;; ++index) {
        std::string child = fmt::format("{}/{}", pointer, index);
        if (object) {
          skip_space();
          const std::size_t key_at = pos_;
          std::string key;
          if (peek() != '"' || !string_token(key)) return stopped_ = true, false;
          if (!keys.insert(key).second) {
            return fail(key_at, fmt::format("the key \"{}\" appears twice in this object (the reader would keep "
                                            "only the last silently): remove one",
                                            key));
          }
          skip_space();
          if (peek() != ':') return stopped_ = true, false;
          ++pos_;
          child = pointer + "/" + pointer_token(key);
        }
        if (!value(child, depth + 1)) return false;
        skip_space();
        if (peek() == ',') {
          ++pos_;
          continue;
        }
        if (peek() != (object ? '}' : ']')) return stopped_ = true, false;
        ++pos_;
        return true;
      }
    }
    if (c == '"') {
      std::string ignored;
      return string_token(ignored);
    }
    const std::size_t start = pos_;
    while (pos_ < text_.size() &&
           std::string_view("+-.0123456789eEtruefalsn").find(text_[pos_]) != std::string_view::npos)
      ++pos_;
    if (pos_ == start) return stopped_ = true, false;
    if (c == '-' || (c >= '0' && c <= '9')) {
      const std::string number(text_.substr(start, pos_ - start));
      if (!std::isfinite(std::strtod(number.c_str(), nullptr))) {
        return fail(start, fmt::format("the number {} is beyond the range of a double (about 1.8e308)", number));
      }
    }
    return true;
  }

  std::string_view text_;
  bool record_;
  std::size_t pos_ = 0;
  bool stopped_ = false;
};

JsonDocument parse_document(std::string text, const std::string& source, bool record_offsets) {
  JsonDocument doc;
  doc.source = source;
  std::string parse_failure;
  try {
    doc.value = json::parse(text);
  } catch (const json::parse_error& e) {
    // nlohmann counts bytes from 1; the location is of the byte it stopped at.
    throw InputError(
        fmt::format("{}: not valid JSON: {}", text_location(text, e.byte == 0 ? 0 : e.byte - 1, source), e.what()));
  } catch (const json::exception& e) {
    parse_failure = e.what();  // a number out of range (406): the scan below finds where
  }
  JsonScanner scanner(text, record_offsets && parse_failure.empty());
  try {
    scanner.scan();
  } catch (const json::exception&) {
    // Only possible past what nlohmann refused: the text may break off anywhere after it.
  }
  if (!scanner.problem.empty()) {
    throw InputError(fmt::format("{}: {}", text_location(text, scanner.problem_at, source), scanner.problem));
  }
  if (!parse_failure.empty()) throw InputError(fmt::format("{}: not valid JSON: {}", source, parse_failure));
  doc.offsets = std::move(scanner.offsets);
  doc.text = std::move(text);
  return doc;
}

}  // namespace

std::string JsonDocument::where(const std::string& pointer) const {
  const auto it = offsets.find(pointer);
  return it == offsets.end() ? source : text_location(text, it->second, source);
}

json parse_json_text(const std::string& text, const std::string& source) {
  return parse_document(text, source, false).value;
}

JsonDocument read_json_document(const std::string& path) { return parse_document(read_text_file(path), path, true); }

JsonDocument parse_json_document(const std::string& text, const std::string& source) {
  return parse_document(text, source, true);
}

bool is_whole_number(const json& value) {
  return value.is_number_unsigned() || (value.is_number_integer() && value.get<std::int64_t>() >= 0);
}

std::string read_text_file(const std::string& path) {
  check_input_file(path);
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(fmt::format("{}: cannot open the file", path));
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

json read_json_file(const std::string& path) { return parse_json_text(read_text_file(path), path); }

}  // namespace magbench
