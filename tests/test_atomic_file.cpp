// Writing files (io/atomic_file.cpp): a set of outputs that replaces every old file or none. The command
// line's use of it (temporaries, modes, links, signals) is tested through the program: tests/test_cli_outputs.cpp.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "magbench/io/atomic_file.hpp"
#include "magbench/models/types.hpp"
#include "test_support.hpp"

namespace magbench {
namespace {

using testing::names_in;
using testing::read_text;
using testing::ScratchDir;
using testing::write_text;

TEST(AtomicFile, OutputSetFailingBeforeTheRenamesLeavesEveryOldFile) {
  ScratchDir dir;
  write_text(dir / "a.txt", "old a");
  write_text(dir / "b.txt", "old b");
  OutputSet outputs;
  outputs.add((dir / "a.txt").string(), "new a");
  outputs.add((dir / "b.txt").string(), "new b");
  outputs.add((dir / "gone" / "c.txt").string(), "new c");
  outputs.add_directory((dir / "made" / "here").string());
  EXPECT_THROW(outputs.commit(), InputError);
  EXPECT_EQ(read_text(dir / "a.txt"), "old a");
  EXPECT_EQ(read_text(dir / "b.txt"), "old b");
  EXPECT_EQ(names_in(dir.path()), (std::vector<std::string>{"a.txt", "b.txt"}));  // no temporaries, no folders
}

}  // namespace
}  // namespace magbench
