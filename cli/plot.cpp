#include "cli/plot.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <iostream>

#include "magbench/io/csv.hpp"

extern char** environ;

namespace magbench::cli {
namespace {

namespace fs = std::filesystem;

struct Finished {
  int status = 0;
  std::string output;  // the program's stdout and stderr, interleaved
};

// Runs argv[0] (searched in PATH when it has no slash) with the arguments as they are: no shell. Its stdin is
// /dev/null; its stdout and stderr are captured, so that nothing of it reaches magbench's stdout.
Finished run_program(const std::vector<std::string>& args) {
  int pipe_ends[2];
  if (::pipe2(pipe_ends, O_CLOEXEC) != 0)
    throw ToolError(fmt::format("--plot: cannot make a pipe: {}", std::strerror(errno)));
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_adddup2(&actions, pipe_ends[1], 1);
  posix_spawn_file_actions_adddup2(&actions, pipe_ends[1], 2);
  std::vector<std::string> storage = args;
  std::vector<char*> argv;
  for (std::string& a : storage) argv.push_back(a.data());
  argv.push_back(nullptr);
  pid_t pid = -1;
  const int spawned = ::posix_spawnp(&pid, argv[0], &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  ::close(pipe_ends[1]);
  if (spawned != 0) {
    ::close(pipe_ends[0]);
    throw ToolError(fmt::format("--plot: cannot run {}: {} (MAGBENCH_PYTHON names a python3 with numpy and matplotlib)",
                                args[0], std::strerror(spawned)));
  }
  Finished finished;
  char buffer[4096];
  for (;;) {
    const ssize_t got = ::read(pipe_ends[0], buffer, sizeof buffer);
    if (got < 0 && errno == EINTR) continue;
    if (got <= 0) break;
    finished.output.append(buffer, static_cast<std::size_t>(got));
  }
  ::close(pipe_ends[0]);
  while (::waitpid(pid, &finished.status, 0) < 0) {
    if (errno != EINTR) throw ToolError(fmt::format("--plot: waiting for {}: {}", args[0], std::strerror(errno)));
  }
  return finished;
}

std::string last_line(std::string text) {
  while (!text.empty() && (text.back() == '\n' || text.back() == '\r')) text.pop_back();
  const std::size_t start = text.rfind('\n');
  return start == std::string::npos ? text : text.substr(start + 1);
}

}  // namespace

std::vector<std::string> plot_outputs(const std::string& prefix) {
  return {prefix + ".csv", prefix + ".png", prefix + ".svg"};
}

std::string find_plot_script() {
  std::vector<fs::path> places;
  if (const char* dir = std::getenv("MAGBENCH_SCRIPTS"); dir != nullptr) {
    places.push_back(fs::path(dir) / "report.py");
  } else {
    std::error_code error;
    const fs::path program = fs::read_symlink("/proc/self/exe", error);
    if (error) throw ToolError(fmt::format("--plot: cannot find the program's own folder: {}", error.message()));
    places.push_back((program.parent_path() / ".." / "share" / "magbench" / "report.py").lexically_normal());
    places.push_back(program.parent_path() / "share" / "magbench" / "report.py");
  }
  std::vector<std::string> tried;
  for (const fs::path& place : places) {
    std::error_code error;
    if (fs::is_regular_file(place, error)) return place.string();
    tried.push_back(place.string());
  }
  throw ToolError(
      fmt::format("--plot: the plotting script is not installed: no {} (install magbench with `cmake --install`, "
                  "or set MAGBENCH_SCRIPTS to the folder holding report.py)",
                  fmt::join(tried, " nor ")));
}

void add_plot(OutputSet& outputs, const std::string& prefix, const Eigen::MatrixXd& raw,
              const Eigen::MatrixXd& corrected) {
  const std::vector<std::string> names = {"x", "y", "z"};
  std::vector<std::string> header(names.begin(), names.begin() + raw.rows());
  for (Eigen::Index i = 0; i < raw.rows(); ++i) header.push_back("c" + names[static_cast<std::size_t>(i)]);
  Eigen::MatrixXd rows(2 * raw.rows(), raw.cols());
  rows << raw, corrected;
  const std::vector<std::string> files = plot_outputs(prefix);
  outputs.add_external(files[0], format_csv(header, rows));  // the script reads it
  outputs.add_external(files[1]);
  outputs.add_external(files[2]);
}

void draw_plot(const OutputSet& outputs, const std::string& script, const std::string& mode, const std::string& prefix,
               const std::vector<std::string>& args) {
  const char* python = std::getenv("MAGBENCH_PYTHON");
  const std::vector<std::string> files = plot_outputs(prefix);
  std::vector<std::string> command = {python != nullptr && *python != '\0' ? python : "/usr/bin/python3", script, mode};
  for (const std::string& file : files) command.push_back(outputs.temporary_of(file));
  command.insert(command.end(), args.begin(), args.end());
  const Finished finished = run_program(command);
  if (WIFEXITED(finished.status) && WEXITSTATUS(finished.status) == 0) {
    std::cerr << finished.output;  // warnings, if any
    return;
  }
  const std::string how = WIFEXITED(finished.status) ? fmt::format("exit {}", WEXITSTATUS(finished.status))
                                                     : fmt::format("signal {}", WTERMSIG(finished.status));
  const std::string said = last_line(finished.output);
  throw ToolError(fmt::format("--plot: {} {} failed ({}){}; it needs numpy and matplotlib (Debian: python3-matplotlib)",
                              command[0], script, how, said.empty() ? "" : ": " + said));
}

}  // namespace magbench::cli
