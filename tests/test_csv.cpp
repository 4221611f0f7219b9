#include <gtest/gtest.h>

#include <fmt/format.h>

#include "magbench/io/csv.hpp"
#include "magbench/models/types.hpp"
#include "test_support.hpp"

namespace magbench {
namespace {

using testing::ScratchDir;
using testing::write_text;

std::string error_of(const std::string& path, const std::vector<std::string>& columns = {"x", "y", "z"}) {
  try {
    read_samples(path, {columns});
  } catch (const InputError& e) {
    return e.what();
  }
  return "no error";
}

TEST(Csv, ReadsColumnsByNameSkippingPreambleCommentsAndBlanks) {
  ScratchDir dir;
  const auto path = (dir / "r.csv").string();
  write_text(
      path,
      "Fs,50.00\nInitialization time,60\n# a comment\n t , \"mx\" ,my,mz\r\n\n1,2.5,-3,4e2\r\n# mid\n2, +5 ,6,7\n");
  const SampleTable t = read_samples(path, {{"mx", "my", "mz"}});
  EXPECT_EQ(t.header_line, 4);
  ASSERT_EQ(t.values.cols(), 2);
  ASSERT_EQ(t.values.rows(), 3);
  EXPECT_EQ(t.values(0, 0), 2.5);
  EXPECT_EQ(t.values(2, 0), 400.0);
  EXPECT_EQ(t.values(0, 1), 5.0);
  // Order follows the request, not the file.
  const SampleTable swapped = read_samples(path, {{"mz", "t"}});
  EXPECT_EQ(swapped.values(0, 0), 400.0);
  EXPECT_EQ(swapped.values(1, 1), 2.0);
}

TEST(Csv, RoundTripsExactly) {
  ScratchDir dir;
  Eigen::MatrixXd m(3, 4);
  m << 0.1, 1e-300, -2.5e17, 3.0, 1.0 / 3.0, -0.0, 123456789.123456789, 7, 2.0 / 3.0, 5e-324, 1.7976931348623157e308,
      -1;
  write_text(dir / "m.csv", format_csv({"x", "y", "z"}, m));
  EXPECT_EQ(read_samples((dir / "m.csv").string(), {{"x", "y", "z"}}).values, m);
}

struct Malformed {
  std::string name;
  std::string content;
  std::string message;  // the part of the message that must be there, file and line included
};

class MalformedCsv : public ::testing::TestWithParam<Malformed> {};

TEST_P(MalformedCsv, NamesFileLineAndProblem) {
  ScratchDir dir;
  const auto path = (dir / "bad.csv").string();
  write_text(path, GetParam().content);
  const std::string message = error_of(path);
  EXPECT_NE(message.find(path + GetParam().message), std::string::npos) << message;
}

INSTANTIATE_TEST_SUITE_P(
    Files, MalformedCsv,
    ::testing::Values(
        Malformed{"Empty", "", ": the file is empty: expected a header line naming the columns x, y, z"},
        Malformed{"OnlyComments", "# nothing\n\n", ": the file is empty"},
        Malformed{"HeaderOnly", "x,y,z\n", ":1: the header is not followed by any data rows"},
        Malformed{"TextInNumber", "x,y,z\n1,2,3\n4,abc,6\n", ":3:3: expected a number in column 'y', found 'abc'"},
        Malformed{"TrailingGarbage", "x,y,z\n1,2,3x\n", ":2:5: expected a number in column 'z', found '3x'"},
        Malformed{"EmptyField", "x,y,z\n1,,3\n", ":2:3: expected a number in column 'y', found an empty field"},
        Malformed{"NaN", "x,y,z\n1,2,3\nnan,2,3\n", ":3:1: column 'x' holds 'nan', expected a finite number"},
        Malformed{"Inf", "x,y,z\n1,2,-inf\n", ":2:5: column 'z' holds '-inf', expected a finite number"},
        Malformed{"OutOfRange", "x,y,z\n1,2,1e999\n", ":2:5: the number '1e999' in column 'z' is out of range"},
        Malformed{"MissingColumn", "x,y\n1,2\n",
                  ":1: no header line names the columns x, y, z; the first line has: x, y"},
        Malformed{"RaggedRow", "x,y,z\n1,2,3\n4,5\n", ":3: 2 fields, but the header on line 1 has 3"},
        Malformed{"LongRow", "x,y,z\n1,2,3,4\n", ":2: 4 fields, but the header on line 1 has 3"},
        Malformed{"DuplicateColumn", "x,y,z,x\n1,2,3,4\n", ":1:7: column 'x' appears twice in the header"},
        Malformed{"Binary", std::string("x,y,z\n1,2\0,3\n", 13), ":2: the file is binary"}),
    [](const ::testing::TestParamInfo<Malformed>& info) { return info.param.name; });

TEST(Csv, ReadsWhitespaceSeparatedTextWithNumberedColumns) {
  // No header, tabs and runs of spaces, a comment: columns 2 and 4, in that order.
  const SampleTable t = parse_samples("# t bx by bz\n0\t1.5   2  3\n  1 4 5\t6\n", {{"4", "2"}}, "r.txt");
  EXPECT_TRUE(t.whitespace_separated);
  EXPECT_EQ(t.header_line, 0);
  EXPECT_EQ(t.first_data_line, 2);
  ASSERT_EQ(t.values.cols(), 2);
  EXPECT_EQ(t.values(0, 0), 3.0);
  EXPECT_EQ(t.values(1, 0), 1.5);
  EXPECT_EQ(t.values(0, 1), 6.0);
  // A header before numbered columns names them; a preamble with too few fields is skipped.
  const SampleTable named = parse_samples("Fs,50\nt,mx,my,mz\n0,1,2,3\n", {{"2", "3", "4"}}, "r.csv");
  EXPECT_EQ(named.header_line, 2);
  EXPECT_EQ(named.columns, (std::vector<std::string>{"mx", "my", "mz"}));
  EXPECT_EQ(named.values.col(0), Eigen::Vector3d(1, 2, 3));
}

TEST(Csv, ScalesValuesAndCollapsesRepeatedRows) {
  const std::string text = "x y z\n1 2 3\n1 2 3\n1 2 3\n4 5 6\n1 2 3\n";
  ReadOptions options{{"x", "y", "z"}, 0.5, true};
  const SampleTable collapsed = parse_samples(text, options, "r.txt");
  EXPECT_EQ(collapsed.data_rows, 5u);
  EXPECT_EQ(collapsed.repeated_rows, 2u);  // only rows equal to the row just before
  ASSERT_EQ(collapsed.values.cols(), 3);
  EXPECT_EQ(collapsed.values.col(0), Eigen::Vector3d(0.5, 1, 1.5));
  EXPECT_EQ(collapsed.values.col(1), Eigen::Vector3d(2, 2.5, 3));
  EXPECT_EQ(collapsed.values.col(2), Eigen::Vector3d(0.5, 1, 1.5));
  options.collapse_repeats = false;
  const SampleTable kept = parse_samples(text, options, "r.txt");
  EXPECT_EQ(kept.repeated_rows, 2u);
  EXPECT_EQ(kept.values.cols(), 5);
}

TEST(Csv, StreamsFilesLargerThanItsBufferWithTheSameResultAsInMemory) {
  // 3 MiB of text: lines cross the 1 MiB buffer's boundaries, the last line has no newline.
  std::string text = "x,y,z\n";
  for (int i = 0; text.size() < (3u << 20); ++i) text += fmt::format("{},{},{}\n", i * 0.25, -i, 1e-3 * i);
  text += "7,8,9";
  ScratchDir dir;
  write_text(dir / "big.csv", text);
  const SampleTable streamed = read_samples((dir / "big.csv").string(), {{"x", "y", "z"}});
  const SampleTable in_memory = parse_samples(text, {{"x", "y", "z"}}, "big.csv");
  EXPECT_EQ(streamed.values, in_memory.values);
  EXPECT_EQ(streamed.values.col(streamed.values.cols() - 1), Eigen::Vector3d(7, 8, 9));
}

TEST(Csv, RefusesMixedOrZeroColumnNumbersAndAZeroScale) {
  auto message = [](const ReadOptions& options) {
    try {
      parse_samples("1,2,3\n", options, "r.csv");
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message({{"1", "y", "3"}}).find("by name or every column by number"), std::string::npos);
  EXPECT_NE(message({{"x", "y", "z"}, 0.0}).find("--scale 0: expected a finite, non-zero factor"), std::string::npos);
  EXPECT_NE(message({{"5", "6", "7"}}).find("r.csv: no line has numbers in columns 5, 6, 7"), std::string::npos);
  EXPECT_NE(message({{"1", "2", "3"}, 1e308}).find("r.csv:1:3: '2' times --scale 1e+308 is out of range"),
            std::string::npos)
      << message({{"1", "2", "3"}, 1e308});
}

TEST(Csv, AlternativeNamesServeWhenTheColumnsAreNotInTheHeader) {
  ReadOptions options{{"x", "y", "z"}};
  options.alternative_columns = {"mx", "my", "mz"};
  const SampleTable t = parse_samples("t,mx,my,mz\n0,1,2,3\n", options, "r.csv");
  EXPECT_EQ(t.columns, (std::vector<std::string>{"mx", "my", "mz"}));
  EXPECT_EQ(t.values.col(0), Eigen::Vector3d(1, 2, 3));
  // A line with the columns themselves wins, and the message names both when neither is there.
  EXPECT_EQ(parse_samples("mx,my,mz,x,y,z\n1,2,3,4,5,6\n", options, "r.csv").values.col(0), Eigen::Vector3d(4, 5, 6));
  try {
    parse_samples("a,b,c\n1,2,3\n", options, "r.csv");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("r.csv:1: no header line names the columns x, y, z (or mx, my, mz)"),
              std::string::npos)
        << e.what();
  }
}

TEST(Csv, MissingFileIsNamed) {
  EXPECT_NE(error_of("/nonexistent/r.csv").find("/nonexistent/r.csv: cannot open the file"), std::string::npos);
}

}  // namespace
}  // namespace magbench
