// Running another program without a shell: its standard input fed from a string, its standard output and
// error collected, a wall-clock limit after which it (and every process it started in its process group) is
// killed and reaped. Used by the external solver (solvers/external.hpp). POSIX only.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

namespace magbench {

struct SubprocessOptions {
  double timeout_s = 60.0;                    // wall clock, from the spawn
  std::size_t max_stdout_bytes = 256u << 20;  // more is a failure (the program is killed)
  std::size_t max_stderr_bytes = 64u << 10;   // more is read and dropped (the first bytes are kept)
};

struct SubprocessResult {
  std::string spawn_error;       // non-empty when the program could not be started (then nothing below applies)
  bool timed_out = false;        // killed at the limit
  bool stdout_overflow = false;  // killed for writing more than max_stdout_bytes
  bool exited = false;           // exit_code is valid
  int exit_code = -1;
  int signal = 0;  // the signal that ended it, when not exited
  std::string standard_output;
  std::string standard_error;
  double wall_time_s = 0.0;  // spawn to reaping
};

// Runs `program` (a path: no $PATH search) with argv = {program, arguments...} and the caller's environment,
// writes `input` to its standard input (then closes it; a program that exits without reading it is fine) while
// reading its standard output and error, so that no pipe fills and blocks either side. Returns once the program
// has been reaped: never leaves a zombie. Thread safe (pipes are close-on-exec, so a program started by another
// thread does not inherit them), and SIGPIPE is held off for the calling thread while writing.
SubprocessResult run_subprocess(const std::string& program, const std::vector<std::string>& arguments,
                                const std::string& input, const SubprocessOptions& options);

}  // namespace magbench
