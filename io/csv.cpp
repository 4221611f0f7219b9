#include "io/csv.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <string_view>

#include "models/types.hpp"

namespace magbench {
namespace {

struct Field {
  std::string_view text;
  std::size_t column;  // 1-based character column where the field's text starts
};

std::string_view trim(std::string_view s, std::size_t& offset) {
  std::size_t begin = 0;
  while (begin < s.size() && (s[begin] == ' ' || s[begin] == '\t')) ++begin;
  std::size_t end = s.size();
  while (end > begin && (s[end - 1] == ' ' || s[end - 1] == '\t' || s[end - 1] == '\r')) --end;
  offset += begin;
  return s.substr(begin, end - begin);
}

std::vector<Field> split(std::string_view line) {
  std::vector<Field> fields;
  std::size_t start = 0;
  for (;;) {
    const std::size_t comma = line.find(',', start);
    const std::size_t stop = comma == std::string_view::npos ? line.size() : comma;
    std::size_t offset = start;
    const std::string_view text = trim(line.substr(start, stop - start), offset);
    fields.push_back({text, offset + 1});
    if (comma == std::string_view::npos) return fields;
    start = comma + 1;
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

}  // namespace

SampleTable read_csv_columns(const std::string& path, const std::vector<std::string>& columns) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(fmt::format("{}: cannot open the file", path));
  const std::string wanted = fmt::format("{}", fmt::join(columns, ", "));

  SampleTable table;
  table.columns = columns;
  std::vector<std::size_t> index;  // field index of each requested column
  std::size_t header_fields = 0;
  int first_content_line = 0;
  std::string first_content;
  std::vector<double> values;
  std::string line;
  int line_number = 0;
  while (std::getline(in, line)) {
    ++line_number;
    if (line.find('\0') != std::string::npos) {
      throw InputError(fmt::format("{}:{}: the file is binary (it contains NUL bytes), expected CSV text", path, line_number));
    }
    if (is_skipped(line)) continue;
    const std::vector<Field> fields = split(line);
    if (table.header_line == 0) {
      if (first_content_line == 0) {
        first_content_line = line_number;
        first_content = line;
      }
      index.clear();
      for (const auto& name : columns) {
        std::size_t found = fields.size();
        for (std::size_t f = 0; f < fields.size(); ++f) {
          if (unquote(fields[f].text) != name) continue;
          if (found != fields.size()) {
            throw InputError(fmt::format("{}:{}:{}: column '{}' appears twice in the header", path, line_number,
                                         fields[f].column, name));
          }
          found = f;
        }
        if (found == fields.size()) break;
        index.push_back(found);
      }
      if (index.size() == columns.size()) {
        table.header_line = line_number;
        header_fields = fields.size();
      }
      continue;
    }
    if (fields.size() != header_fields) {
      throw InputError(fmt::format("{}:{}: {} fields, but the header on line {} has {}", path, line_number, fields.size(),
                                   table.header_line, header_fields));
    }
    for (std::size_t c = 0; c < columns.size(); ++c) {
      const Field& field = fields[index[c]];
      std::string_view text = field.text;
      if (!text.empty() && text.front() == '+') text.remove_prefix(1);
      double x = 0.0;
      const auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), x);
      if (text.empty() || ec != std::errc() || ptr != text.data() + text.size()) {
        if (ec == std::errc::result_out_of_range) {
          throw InputError(fmt::format("{}:{}:{}: the number '{}' in column '{}' is out of range", path, line_number,
                                       field.column, field.text, columns[c]));
        }
        throw InputError(fmt::format("{}:{}:{}: expected a number in column '{}', found {}", path, line_number,
                                     field.column, columns[c],
                                     field.text.empty() ? std::string("an empty field") : fmt::format("'{}'", field.text)));
      }
      if (!std::isfinite(x)) {
        throw InputError(fmt::format("{}:{}:{}: column '{}' holds '{}', expected a finite number", path, line_number,
                                     field.column, columns[c], field.text));
      }
      values.push_back(x);
    }
  }
  if (in.bad()) throw InputError(fmt::format("{}: read error", path));
  if (first_content_line == 0) {
    throw InputError(fmt::format("{}: the file is empty: expected a header line naming the columns {}", path, wanted));
  }
  if (table.header_line == 0) {
    std::vector<std::string> found;
    for (const auto& f : split(first_content)) found.emplace_back(f.text);
    throw InputError(fmt::format("{}:{}: no header line names the columns {}; the first line has: {} (choose columns "
                                 "with --columns)",
                                 path, first_content_line, wanted, fmt::join(found, ", ")));
  }
  const auto rows = static_cast<Eigen::Index>(values.size() / columns.size());
  if (rows == 0) {
    throw InputError(fmt::format("{}:{}: the header is not followed by any data rows", path, table.header_line));
  }
  table.values = Eigen::Map<const Eigen::MatrixXd>(values.data(), static_cast<Eigen::Index>(columns.size()), rows);
  return table;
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
