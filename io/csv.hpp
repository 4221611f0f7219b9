// Reading sample tables from recordings (CSV or whitespace-separated text) and writing them as CSV.
// Errors name the file, line and column (file:line:column:) and what was expected.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace magbench {

struct ReadOptions {
  // Column names from a header line, or 1-based column numbers ("4", "5", "6"); all of one kind.
  std::vector<std::string> columns;
  double scale = 1.0;            // multiplies every value: raw counts to field units, e.g. 0.15
  bool collapse_repeats = true;  // a row equal to the row before (sample-and-hold) is kept once
  // Named columns only: another set of names the header may give instead (e.g. mx,my,mz for x,y,z); a line
  // naming `columns` wins over one naming these.
  std::vector<std::string> alternative_columns = {};
  // Keep the text of every field not requested (SampleTable::other_fields), for `apply` to pass them on;
  // rows are then never collapsed.
  bool keep_other_fields = false;
};

struct SampleTable {
  std::vector<std::string> columns;  // the requested columns, in the requested order (names from the header)
  Eigen::MatrixXd values;            // one row per requested column, one column per sample
  std::int64_t header_line = 0;      // 1-based line of the header; 0 when columns are numbered and none is found
  std::int64_t first_data_line = 0;
  bool whitespace_separated = false;  // detected from the first line that is not blank or a comment
  std::size_t data_rows = 0;          // rows read, repeats included
  std::size_t repeated_rows = 0;      // rows equal to the row before them (dropped when collapsing)
  // With keep_other_fields: the field index (0-based, in the file) of each requested column, the header's
  // names of every field (empty without a header line), and the text of the fields not requested, row by row
  // (other_field_count of them per row, each followed by '\n').
  std::vector<std::size_t> requested_fields;
  std::vector<std::string> header_fields;
  std::size_t other_field_count = 0;
  std::string other_fields;
};

// The name standard input goes by in messages, when the file name is "-".
inline constexpr const char* kStandardInputName = "<stdin>";

// "source:line" or "source:line:column" (1-based), the location every message of the reader starts with.
std::string line_location(const std::string& source, std::int64_t line, std::size_t column = 0);

// Reads the requested columns of a recording. The separator is detected from the first line that is not
// blank or a '#' comment: a comma if it has one, otherwise runs of spaces and tabs. Blank and comment
// lines are skipped anywhere. With named columns the header is the first line naming them all; with
// numbered columns, lines before the first row that has numbers in every requested column are a
// header or preamble. Lines before the header are a preamble and skipped. The file is streamed through a
// fixed buffer: memory is the values kept (8 bytes per value) plus 1 MiB. A UTF-8 byte-order mark at the
// start is skipped. The path "-" reads standard input (named kStandardInputName in messages). Throws
// InputError for an unreadable or binary file, no header, no data rows, a ragged row, a field that is not a
// finite number, or a column requested twice.
SampleTable read_samples(const std::string& path, const ReadOptions& options);

// The same for text already in memory; `source` names it in messages.
SampleTable parse_samples(std::string_view text, const ReadOptions& options, const std::string& source);

// CSV text with a header row; numbers in their shortest exact (round-trip) form.
std::string format_csv(const std::vector<std::string>& header, const Eigen::MatrixXd& rows_by_column);

}  // namespace magbench
