// Helpers shared by the tests: a scratch folder per test, running the magbench program and what a refusal is.
#pragma once

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace magbench::testing {

// The source tree and what tests read from it: the scenarios and the shared real recordings (tests/data).
inline const std::string kSource = MAGBENCH_SOURCE_DIR;
inline const std::string kScenarios = kSource + "/simulate/scenarios/";
inline const std::string kQmc = kSource + "/tests/data/qmc5883l-tumble/filtered_raw_data.csv";
inline const std::string kAccMag = kSource + "/tests/data/accmag-tumble/acc_mag_log.csv";

inline bool contains(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

inline std::string read_text(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

inline void write_text(const std::filesystem::path& path, const std::string& text) {
  std::ofstream(path, std::ios::binary) << text;
}

// The number written after `label` in `text` (a report line's value); a missing label fails the test, naming it.
inline double number_after(const std::string& text, const std::string& label) {
  const std::size_t at = text.find(label);
  if (at == std::string::npos) throw std::logic_error("no \"" + label + "\" in\n" + text);
  return std::stod(text.substr(at + label.size()));
}

// The names in a folder, sorted.
inline std::vector<std::string> names_in(const std::filesystem::path& dir) {
  std::vector<std::string> names;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) names.push_back(entry.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

// A fresh folder for the running test, removed afterwards.
class ScratchDir {
 public:
  ScratchDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    std::string name = std::string(info->test_suite_name()) + "_" + info->name();
    for (char& c : name) {
      if (c == '/') c = '_';
    }
    path_ = std::filesystem::temp_directory_path() / ("magbench_" + std::to_string(::getpid()) + "_" + name);
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~ScratchDir() { std::filesystem::remove_all(path_); }
  std::filesystem::path operator/(const std::string& name) const { return path_ / name; }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

// A path as one shell word, for the command lines of run_magbench.
inline std::string shell_quoted(const std::filesystem::path& p) {
  std::string q(1, '\'');
  q += p.string();
  q += '\'';
  return q;
}

struct RunResult {
  int exit_code = -1;
  std::string out;
  std::string err;
};

// Runs `magbench ARGS` through the shell, capturing stdout and stderr.
inline RunResult run_magbench(const ScratchDir& dir, const std::string& args) {
  const auto out = dir / "stdout.txt";
  const auto err = dir / "stderr.txt";
  const std::string command =
      std::string("'") + MAGBENCH_EXE + "' " + args + " >'" + out.string() + "' 2>'" + err.string() + "'";
  const int status = std::system(command.c_str());
  RunResult result;
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  result.out = read_text(out);
  result.err = read_text(err);
  std::filesystem::remove(out);
  std::filesystem::remove(err);
  return result;
}

// Whether one of the findings of inspect or recommend (--json) has `text` in its `key` ("problem", "advice").
inline bool any_finding(const nlohmann::json& findings, const std::string& key, const std::string& text) {
  for (const auto& f : findings) {
    if (contains(f[key].get<std::string>(), text)) return true;
  }
  return false;
}

// A small experiment (compare/experiment.hpp): a full distortion under noise sigma, 500 samples, uniform and
// on a cap, every solver, `trials` trials.
inline nlohmann::json experiment_doc(double sigma, int trials) {
  return {{"description", "test"},
          {"scenario",
           {{"field", {{"magnitude", 50.0}}},
            {"sensor",
             {{"scale_factors", {1.08, 0.95, 1.03}},
              {"nonorthogonality_deg", {1.5, -1.0, 2.0}},
              {"hard_iron", {12.0, -8.0, 20.0}}}},
            {"noise", {{"sigma", sigma}}},
            {"sampling", {{"samples", 500}}}}},
          {"grid", {{{"path", "sampling.pattern"}, {"values", {"uniform", "cap"}}}}},
          {"solvers", "all"},
          {"trials", trials}};
}

// A refusal as the command line defines it (docs/cli.md): exit 2, one message naming the problem (here: one
// that contains `message_part`) on stderr, which is not an internal error, and nothing on stdout. `what`
// names the case in a failure.
inline void expect_refused(const RunResult& r, const std::string& message_part, const std::string& what = "") {
  EXPECT_EQ(r.exit_code, 2) << what << "\n" << r.err;
  EXPECT_TRUE(contains(r.err, message_part)) << what << ": expected '" << message_part << "' in: " << r.err;
  EXPECT_FALSE(contains(r.err, "internal error")) << what << "\n" << r.err;
  EXPECT_EQ(r.out, "") << what;
}

}  // namespace magbench::testing
