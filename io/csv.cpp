#include "magbench/io/csv.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>

#include "magbench/io/atomic_file.hpp"
#include "magbench/models/types.hpp"

namespace magbench {
namespace {

struct Field {
  std::string_view text;
  std::size_t column;  // 1-based character column where the field's text starts
};

bool is_blank(char c) { return c == ' ' || c == '\t' || c == '\r'; }

std::string_view trim(std::string_view s, std::size_t& offset) {
  std::size_t begin = 0;
  while (begin < s.size() && is_blank(s[begin])) ++begin;
  std::size_t end = s.size();
  while (end > begin && is_blank(s[end - 1])) --end;
  offset += begin;
  return s.substr(begin, end - begin);
}

void split_commas(std::string_view line, std::vector<Field>& fields) {
  fields.clear();
  std::size_t start = 0;
  for (;;) {
    const std::size_t comma = line.find(',', start);
    const std::size_t stop = comma == std::string_view::npos ? line.size() : comma;
    std::size_t offset = start;
    const std::string_view text = trim(line.substr(start, stop - start), offset);
    fields.push_back({text, offset + 1});
    if (comma == std::string_view::npos) return;
    start = comma + 1;
  }
}

void split_blanks(std::string_view line, std::vector<Field>& fields) {
  fields.clear();
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && is_blank(line[i])) ++i;
    if (i == line.size()) return;
    const std::size_t begin = i;
    while (i < line.size() && !is_blank(line[i])) ++i;
    fields.push_back({line.substr(begin, i - begin), begin + 1});
  }
}

std::string_view unquote(std::string_view s) {
  return s.size() >= 2 && s.front() == '"' && s.back() == '"' ? s.substr(1, s.size() - 2) : s;
}

bool is_skipped(std::string_view line) {
  std::size_t offset = 0;
  const std::string_view t = trim(line, offset);
  return t.empty() || t.front() == '#';
}

// A positive column number, or 0 when the text is not one.
std::size_t column_number(const std::string& text) {
  std::size_t n = 0;
  const auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), n);
  return ec == std::errc() && ptr == text.data() + text.size() && !text.empty() ? n : 0;
}

enum class NumberStatus { kOk, kNotANumber, kOutOfRange, kNotFinite };

NumberStatus parse_number(std::string_view text, double& x) {
  if (!text.empty() && text.front() == '+') {
    text.remove_prefix(1);
    if (!text.empty() && (text.front() == '-' || text.front() == '+')) return NumberStatus::kNotANumber;  // "+-1"
  }
  const auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), x);
  if (text.empty() || ptr != text.data() + text.size()) return NumberStatus::kNotANumber;
  if (ec == std::errc::result_out_of_range) return NumberStatus::kOutOfRange;
  if (ec != std::errc()) return NumberStatus::kNotANumber;
  return std::isfinite(x) ? NumberStatus::kOk : NumberStatus::kNotFinite;
}

// Values are kept in blocks that grow to 64 Ki rows, so that growing never copies what was already read.
class ValueStore {
 public:
  explicit ValueStore(std::size_t row_size) : row_size_(row_size) {}
  double* new_row() {
    if (blocks_.empty() || used_ == blocks_.back().rows * row_size_) {
      const std::size_t rows = blocks_.empty() ? kFirstBlockRows : std::min(2 * blocks_.back().rows, kMaxBlockRows);
      blocks_.push_back({std::make_unique_for_overwrite<double[]>(rows * row_size_), rows});
      used_ = 0;
    }
    double* row = blocks_.back().values.get() + used_;
    used_ += row_size_;
    ++rows_;
    return row;
  }
  void drop_last_row() {
    used_ -= row_size_;
    --rows_;
  }
  std::size_t rows() const { return rows_; }
  Eigen::MatrixXd to_matrix() const {
    Eigen::MatrixXd m(static_cast<Eigen::Index>(row_size_), static_cast<Eigen::Index>(rows_));
    std::size_t copied = 0;
    for (const auto& block : blocks_) {
      const std::size_t n = std::min(block.rows, rows_ - copied);
      if (n > 0) std::memcpy(m.data() + copied * row_size_, block.values.get(), n * row_size_ * sizeof(double));
      copied += n;
    }
    return m;
  }

 private:
  static constexpr std::size_t kFirstBlockRows = 256;
  static constexpr std::size_t kMaxBlockRows = 1 << 16;
  struct Block {
    std::unique_ptr<double[]> values;
    std::size_t rows;
  };
  std::size_t row_size_;
  std::vector<Block> blocks_;
  std::size_t used_ = 0;
  std::size_t rows_ = 0;
};

class TableParser {
 public:
  TableParser(const ReadOptions& options, std::string source)
      : options_(options), source_(std::move(source)), store_(options.columns.size()) {
    if (options.columns.empty()) throw InputError(fmt::format("{}: no columns requested", source_));
    if (!std::isfinite(options.scale) || options.scale == 0.0) {
      throw InputError(fmt::format("--scale {}: expected a finite, non-zero factor", options.scale));
    }
    const std::size_t numbered = static_cast<std::size_t>(std::count_if(
        options.columns.begin(), options.columns.end(), [](const auto& c) { return column_number(c) > 0; }));
    if (numbered != 0 && numbered != options.columns.size()) {
      throw InputError(fmt::format("--columns {}: give every column by name or every column by number (from 1)",
                                   fmt::join(options.columns, ",")));
    }
    by_number_ = numbered != 0;
    for (auto c = options.columns.begin(); c != options.columns.end(); ++c) {
      const bool twice = by_number_ ? std::any_of(options.columns.begin(), c,
                                                  [&](const auto& d) { return column_number(d) == column_number(*c); })
                                    : std::find(options.columns.begin(), c, *c) != c;
      if (twice) {
        throw InputError(fmt::format("--columns {}: column '{}' is requested twice: name each sensor axis once",
                                     fmt::join(options.columns, ","), *c));
      }
    }
    if (by_number_) {
      for (const auto& c : options.columns) index_.push_back(column_number(c) - 1);
    }
    if (!options.alternative_columns.empty() &&
        (by_number_ || options.alternative_columns.size() != options.columns.size())) {
      throw InputError(fmt::format("{}: alternative column names need named columns of the same count", source_));
    }
    table_.columns = options.columns;
    wanted_ = fmt::format("{}", fmt::join(options.columns, ", "));
    if (!options.alternative_columns.empty())
      wanted_ += fmt::format(" (or {})", fmt::join(options.alternative_columns, ", "));
  }

  void line(std::string_view text, std::int64_t number) {
    constexpr std::string_view kByteOrderMark = "\xEF\xBB\xBF";  // UTF-8's, written by some spreadsheet programs
    if (number == 1 && text.substr(0, kByteOrderMark.size()) == kByteOrderMark)
      text.remove_prefix(kByteOrderMark.size());
    if (std::memchr(text.data(), '\0', text.size()) != nullptr) {
      throw InputError(
          fmt::format("{}: the file is binary (it contains NUL bytes), expected text with one sample per line",
                      line_location(source_, number)));
    }
    if (is_skipped(text)) return;
    if (first_content_line_ == 0) {
      first_content_line_ = number;
      first_content_ = std::string(text.substr(0, 200));
      table_.whitespace_separated = text.find(',') == std::string_view::npos;
    }
    split(text, fields_);
    // Numbered columns: rows start at the first row with numbers in them. Named: after the header.
    if (by_number_) {
      if (table_.first_data_line == 0 && !try_first_numbered_row(number)) return;
    } else if (table_.header_line == 0) {
      found_header(number);
      return;
    }
    data_row(number);
  }

  SampleTable finish() {
    if (first_content_line_ == 0) {
      throw InputError(fmt::format("{}: the file is empty: expected {} naming the columns {}", source_,
                                   by_number_ ? "rows of numbers" : "a header line", wanted_));
    }
    if (!by_number_ && table_.header_line == 0) {
      std::vector<Field> first;
      split(first_content_, first);
      std::vector<std::string> found;
      for (const auto& f : first) found.emplace_back(f.text);
      throw InputError(
          fmt::format("{}: no header line names the columns {}; the first line has: {} (choose columns "
                      "with --columns, by name or by number)",
                      line_location(source_, first_content_line_), wanted_, fmt::join(found, ", ")));
    }
    if (table_.data_rows == 0) {
      if (by_number_) {
        throw InputError(fmt::format("{}: no line has numbers in columns {}; the first line has: {}", source_, wanted_,
                                     first_content_));
      }
      throw InputError(
          fmt::format("{}: the header is not followed by any data rows", line_location(source_, table_.header_line)));
    }
    table_.values = store_.to_matrix();
    if (options_.keep_other_fields) table_.requested_fields = index_;
    return std::move(table_);
  }

 private:
  void split(std::string_view text, std::vector<Field>& fields) const {
    if (table_.whitespace_separated) {
      split_blanks(text, fields);
    } else {
      split_commas(text, fields);
    }
  }

  // Named columns: is this the header line (naming the columns, or else their alternative)?
  bool found_header(std::int64_t number) {
    for (const auto* names : {&options_.columns, &options_.alternative_columns}) {
      if (names->empty() || !names_columns(*names, number)) continue;
      table_.columns = *names;
      table_.header_line = number;
      row_fields_ = fields_.size();
      row_fields_line_ = number;
      keep_header_fields();
      return true;
    }
    return false;
  }

  void keep_header_fields() {
    if (!options_.keep_other_fields) return;
    table_.header_fields.clear();
    for (const auto& f : fields_) table_.header_fields.emplace_back(unquote(f.text));
  }

  // Sets index_ when the current line names every one of `names`.
  bool names_columns(const std::vector<std::string>& names, std::int64_t number) {
    index_.clear();
    for (const auto& name : names) {
      std::size_t found = fields_.size();
      for (std::size_t f = 0; f < fields_.size(); ++f) {
        if (unquote(fields_[f].text) != name) continue;
        if (found != fields_.size()) {
          throw InputError(fmt::format("{}: column '{}' appears twice in the header",
                                       line_location(source_, number, fields_[f].column), name));
        }
        found = f;
      }
      if (found == fields_.size()) return false;
      index_.push_back(found);
    }
    return true;
  }

  // Numbered columns: is this the first data row (numbers in every requested column)? If not, it is
  // a header (its names are kept when it has enough fields) or a preamble line.
  bool try_first_numbered_row(std::int64_t number) {
    const bool enough = std::all_of(index_.begin(), index_.end(), [&](std::size_t i) { return i < fields_.size(); });
    double x = 0.0;
    if (enough && std::all_of(index_.begin(), index_.end(),
                              [&](std::size_t i) { return parse_number(fields_[i].text, x) == NumberStatus::kOk; })) {
      table_.first_data_line = number;
      row_fields_ = fields_.size();
      row_fields_line_ = number;
      return true;
    }
    if (enough) {
      table_.header_line = number;
      for (std::size_t c = 0; c < index_.size(); ++c) table_.columns[c] = std::string(unquote(fields_[index_[c]].text));
      keep_header_fields();
    }
    return false;
  }

  void data_row(std::int64_t number) {
    if (table_.first_data_line == 0) table_.first_data_line = number;
    if (fields_.size() != row_fields_) {
      throw InputError(fmt::format("{}: {} fields, but the {} on line {} has {}", line_location(source_, number),
                                   fields_.size(), by_number_ ? "first data row" : "header", row_fields_line_,
                                   row_fields_));
    }
    double* row = store_.new_row();
    for (std::size_t c = 0; c < index_.size(); ++c) {
      const Field& field = fields_[index_[c]];
      double x = 0.0;
      switch (parse_number(field.text, x)) {
        case NumberStatus::kOk:
          break;
        case NumberStatus::kOutOfRange:
          throw InputError(fmt::format("{}: the number '{}' in column '{}' is out of range",
                                       line_location(source_, number, field.column), field.text, table_.columns[c]));
        case NumberStatus::kNotFinite:
          throw InputError(fmt::format("{}: column '{}' holds '{}', expected a finite number",
                                       line_location(source_, number, field.column), table_.columns[c], field.text));
        case NumberStatus::kNotANumber:
          throw InputError(fmt::format(
              "{}: expected a number in column '{}', found {}", line_location(source_, number, field.column),
              table_.columns[c], field.text.empty() ? std::string("an empty field") : fmt::format("'{}'", field.text)));
      }
      row[c] = x * options_.scale;
      if (!std::isfinite(row[c])) {
        throw InputError(fmt::format("{}: '{}' times --scale {} is out of range",
                                     line_location(source_, number, field.column), field.text, options_.scale));
      }
    }
    if (options_.keep_other_fields) keep_other_fields();
    ++table_.data_rows;
    const std::size_t n = index_.size();
    if (!previous_.empty() && std::equal(row, row + n, previous_.begin())) {
      ++table_.repeated_rows;
      if (options_.collapse_repeats && !options_.keep_other_fields) {
        store_.drop_last_row();
        return;
      }
    }
    previous_.assign(row, row + n);
  }

  // Every field not requested, in file order (apply passes them on; rows are never collapsed there).
  void keep_other_fields() {
    table_.other_field_count = fields_.size() - index_.size();
    for (std::size_t f = 0; f < fields_.size(); ++f) {
      if (std::find(index_.begin(), index_.end(), f) != index_.end()) continue;
      table_.other_fields.append(fields_[f].text);
      table_.other_fields.push_back('\n');
    }
  }

  const ReadOptions& options_;
  std::string source_;
  ValueStore store_;
  SampleTable table_;
  std::string wanted_;
  bool by_number_ = false;
  std::vector<std::size_t> index_;  // field index of each requested column
  std::vector<Field> fields_;
  std::vector<double> previous_;
  std::size_t row_fields_ = 0;
  std::int64_t row_fields_line_ = 0;
  std::int64_t first_content_line_ = 0;
  std::string first_content_;
};

constexpr std::size_t kBufferBytes = 1 << 20;

}  // namespace

std::string line_location(const std::string& source, std::int64_t line, std::size_t column) {
  return column == 0 ? fmt::format("{}:{}", source, line) : fmt::format("{}:{}:{}", source, line, column);
}

SampleTable parse_samples(std::string_view text, const ReadOptions& options, const std::string& source) {
  TableParser parser(options, source);
  std::int64_t number = 0;
  while (!text.empty()) {
    const std::size_t end = text.find('\n');
    parser.line(text.substr(0, end), ++number);
    if (end == std::string_view::npos) break;
    text.remove_prefix(end + 1);
  }
  return parser.finish();
}

SampleTable read_samples(const std::string& path_or_dash, const ReadOptions& options) {
  const bool standard_input = path_or_dash == "-";
  const std::string path = standard_input ? kStandardInputName : path_or_dash;
  std::unique_ptr<std::FILE, int (*)(std::FILE*)> file(standard_input ? stdin : std::fopen(path.c_str(), "rb"),
                                                       standard_input ? +[](std::FILE*) { return 0; } : &std::fclose);
  if (!standard_input) check_input_file(path);
  if (!file) throw InputError(fmt::format("{}: cannot open the file", path));
  TableParser parser(options, path);
  const auto buffer = std::make_unique<char[]>(kBufferBytes);
  std::size_t kept = 0;  // bytes of an unfinished line at the start of the buffer
  std::int64_t number = 0;
  for (;;) {
    const std::size_t got = std::fread(buffer.get() + kept, 1, kBufferBytes - kept, file.get());
    if (got == 0 && std::ferror(file.get())) throw InputError(fmt::format("{}: read error", path));
    const std::size_t size = kept + got;
    std::string_view text(buffer.get(), size);
    std::size_t start = 0;
    for (;;) {
      const void* nl = std::memchr(text.data() + start, '\n', size - start);
      if (nl == nullptr) break;
      const std::size_t end = static_cast<std::size_t>(static_cast<const char*>(nl) - text.data());
      parser.line(text.substr(start, end - start), ++number);
      start = end + 1;
    }
    kept = size - start;
    if (got == 0) {
      if (kept > 0) parser.line(text.substr(start, kept), ++number);  // a last line without a newline
      break;
    }
    if (kept == kBufferBytes) {
      throw InputError(fmt::format("{}: the line is longer than {} bytes: expected text with one sample per line",
                                   line_location(path, number + 1), kBufferBytes));
    }
    std::memmove(buffer.get(), buffer.get() + start, kept);
  }
  return parser.finish();
}

std::string format_csv(const std::vector<std::string>& header, const Eigen::MatrixXd& rows_by_column) {
  std::string out = fmt::format("{}\n", fmt::join(header, ","));
  for (Eigen::Index i = 0; i < rows_by_column.cols(); ++i) {
    for (Eigen::Index j = 0; j < rows_by_column.rows(); ++j) {
      if (j > 0) out.push_back(',');
      fmt::format_to(std::back_inserter(out), "{}", rows_by_column(j, i));
    }
    out.push_back('\n');
  }
  return out;
}

}  // namespace magbench
