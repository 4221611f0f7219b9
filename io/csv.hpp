// Reading and writing sample tables as CSV. Errors name the file, line and column (file:line:column:).
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

namespace magbench {

struct SampleTable {
  std::vector<std::string> columns;  // the requested columns, in the requested order
  Eigen::MatrixXd values;            // one row per requested column, one column per sample
  int header_line = 0;               // 1-based line number of the header
};

// Reads the named columns of a CSV file with a header row. Blank lines and lines starting with '#' are
// skipped anywhere; lines before the header (the first line naming every requested column) are a
// preamble and skipped too. Throws InputError for an unreadable or binary file, no header, no data rows,
// a ragged row, or a field that is not a finite number.
SampleTable read_csv_columns(const std::string& path, const std::vector<std::string>& columns);

// CSV text with a header row; numbers in their shortest exact (round-trip) form.
std::string format_csv(const std::vector<std::string>& header, const Eigen::MatrixXd& rows_by_column);

}  // namespace magbench
