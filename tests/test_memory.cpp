// The memory figures the README states (section "Command line", the reader), measured: the peak resident
// set of a magbench run at two sizes, the difference over the difference in samples (the fixed part,
// program and libraries, cancels). Skipped under AddressSanitizer, whose shadow memory and quarantine are
// not what a user runs.
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <gtest/gtest.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <fcntl.h>
#include <unistd.h>

#include <cmath>
#include <string>
#include <vector>

#include "sanitizer.hpp"
#include "test_support.hpp"

namespace magbench {
namespace {

// Peak resident set (bytes) of `magbench ARGS`, its output discarded; fails the test on a non-zero exit.
double peak_resident_bytes(const std::vector<std::string>& args) {
  std::vector<char*> argv = {const_cast<char*>(MAGBENCH_EXE)};
  for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid == 0) {
    const int null = ::open("/dev/null", O_WRONLY);
    ::dup2(null, 1);
    ::dup2(null, 2);
    ::execv(MAGBENCH_EXE, argv.data());
    ::_exit(127);
  }
  int status = 0;
  rusage usage{};
  EXPECT_EQ(::wait4(pid, &status, 0, &usage), pid);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "magbench " << args.front();
  return 1024.0 * static_cast<double>(usage.ru_maxrss);  // Linux reports kibibytes
}

// n samples of a distorted sphere, as `calibrate` and `apply` read them.
void write_recording(const std::filesystem::path& path, int n) {
  std::string text = "x,y,z\n";
  text.reserve(40 * static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    const double z = 1.0 - 2.0 * (i + 0.5) / n, r = std::sqrt(1.0 - z * z), phi = 2.399963229728653 * i;
    text += fmt::format("{:.4f},{:.4f},{:.4f}\n", 12.0 + 52.0 * r * std::cos(phi), -8.0 + 47.0 * r * std::sin(phi),
                        20.0 + 50.0 * z);
  }
  testing::write_text(path, text);
}

TEST(Memory, PeakBytesPerSampleAreTheReadmesFigures) {
#if defined(MAGBENCH_UNDER_ASAN)
  GTEST_SKIP() << "AddressSanitizer's memory is not the program's";
#endif
  testing::ScratchDir dir;
  constexpr int kSmall = 100000, kLarge = 600000;
  const std::string small = (dir / "small.csv").string(), large = (dir / "large.csv").string();
  write_recording(small, kSmall);
  write_recording(large, kLarge);
  const std::string calibration = (dir / "cal.json").string();
  ASSERT_EQ(testing::run_magbench(dir, "calibrate --method ellipsoid " + small + " -o " + calibration).exit_code, 0);
  struct Case {
    std::vector<std::string> args;  // the recording goes last
    double readme_bytes_per_sample;
    bool exact;  // linear in N: the figure holds to 2 B both ways; else it is an upper limit
  };
  // README ("Command line", the reader): 48 B per 3-D sample while reading (a block list, then the matrix
  // it is copied into), which is the peak of calibrate with every solver (they read the samples once);
  // inspect keeps per-sample diagnostics (128 B); apply formats all corrected rows into one string, whose
  // capacity doubles as it grows, so its figure depends on N (179 B at 1.1e6 rows, 230 at 6e5): at most
  // 48 + 24 + 3 x 57 B of text (the old and the doubled buffer at the copy) = 243 B.
  const std::vector<Case> cases = {{{"calibrate", "--method", "ellipsoid"}, 48.0, true},
                                   {{"calibrate", "--method", "ceres"}, 48.0, true},
                                   {{"calibrate", "--method", "ml"}, 48.0, true},
                                   {{"inspect"}, 128.0, true},
                                   {{"apply", calibration}, 250.0, false}};
  for (const Case& c : cases) {
    std::vector<std::string> at_small = c.args, at_large = c.args;
    at_small.push_back(small);
    at_large.push_back(large);
    const double per_sample = (peak_resident_bytes(at_large) - peak_resident_bytes(at_small)) / (kLarge - kSmall);
    const std::string what =
        fmt::format("{}", fmt::join(c.args.begin(), c.args.begin() + (c.args[0] == "apply" ? 1 : c.args.size()), " "));
    std::cout << fmt::format("{}: {:.1f} bytes per sample (README: {:g})\n", what, per_sample,
                             c.readme_bytes_per_sample);
    // Page and allocator granularity move the peak by well under 1 B per sample at half a million samples.
    EXPECT_LT(per_sample, c.readme_bytes_per_sample + 2.0) << what;
    if (c.exact) {
      EXPECT_GT(per_sample, c.readme_bytes_per_sample - 2.0) << what << ": better than the README says";
    }
  }
}

}  // namespace
}  // namespace magbench
