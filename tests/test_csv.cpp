#include <gtest/gtest.h>

#include "io/csv.hpp"
#include "models/types.hpp"
#include "test_support.hpp"

namespace magbench {
namespace {

using testing::ScratchDir;
using testing::write_text;

std::string error_of(const std::string& path, const std::vector<std::string>& columns = {"x", "y", "z"}) {
  try {
    read_csv_columns(path, columns);
  } catch (const InputError& e) {
    return e.what();
  }
  return "no error";
}

TEST(Csv, ReadsColumnsByNameSkippingPreambleCommentsAndBlanks) {
  ScratchDir dir;
  const auto path = (dir / "r.csv").string();
  write_text(path, "Fs,50.00\nInitialization time,60\n# a comment\n t , \"mx\" ,my,mz\r\n\n1,2.5,-3,4e2\r\n# mid\n2, +5 ,6,7\n");
  const SampleTable t = read_csv_columns(path, {"mx", "my", "mz"});
  EXPECT_EQ(t.header_line, 4);
  ASSERT_EQ(t.values.cols(), 2);
  ASSERT_EQ(t.values.rows(), 3);
  EXPECT_EQ(t.values(0, 0), 2.5);
  EXPECT_EQ(t.values(2, 0), 400.0);
  EXPECT_EQ(t.values(0, 1), 5.0);
  // Order follows the request, not the file.
  const SampleTable swapped = read_csv_columns(path, {"mz", "t"});
  EXPECT_EQ(swapped.values(0, 0), 400.0);
  EXPECT_EQ(swapped.values(1, 1), 2.0);
}

TEST(Csv, RoundTripsExactly) {
  ScratchDir dir;
  Eigen::MatrixXd m(3, 4);
  m << 0.1, 1e-300, -2.5e17, 3.0, 1.0 / 3.0, -0.0, 123456789.123456789, 7, 2.0 / 3.0, 5e-324, 1.7976931348623157e308, -1;
  write_text(dir / "m.csv", format_csv({"x", "y", "z"}, m));
  EXPECT_EQ(read_csv_columns((dir / "m.csv").string(), {"x", "y", "z"}).values, m);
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
        Malformed{"MissingColumn", "x,y\n1,2\n", ":1: no header line names the columns x, y, z; the first line has: x, y"},
        Malformed{"RaggedRow", "x,y,z\n1,2,3\n4,5\n", ":3: 2 fields, but the header on line 1 has 3"},
        Malformed{"LongRow", "x,y,z\n1,2,3,4\n", ":2: 4 fields, but the header on line 1 has 3"},
        Malformed{"DuplicateColumn", "x,y,z,x\n1,2,3,4\n", ":1:7: column 'x' appears twice in the header"},
        Malformed{"Binary", std::string("x,y,z\n1,2\0,3\n", 13), ":2: the file is binary"}),
    [](const ::testing::TestParamInfo<Malformed>& info) { return info.param.name; });

TEST(Csv, MissingFileIsNamed) {
  EXPECT_NE(error_of("/nonexistent/r.csv").find("/nonexistent/r.csv: cannot open the file"), std::string::npos);
}

}  // namespace
}  // namespace magbench
