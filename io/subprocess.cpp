#include "magbench/io/subprocess.hpp"

#include <fcntl.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <thread>

extern char** environ;

namespace magbench {
namespace {

using Clock = std::chrono::steady_clock;

// A file descriptor closed when it goes out of scope.
class Fd {
 public:
  Fd() = default;
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
  ~Fd() { reset(); }
  int get() const { return fd_; }
  bool open() const { return fd_ >= 0; }
  void reset(int fd = -1) {
    if (fd_ >= 0) ::close(fd_);
    fd_ = fd;
  }

 private:
  int fd_ = -1;
};

// Both ends close-on-exec: a program another thread starts meanwhile must not inherit them (it would hold
// the write end of our child's stdin open, and the child would never see its end).
bool make_pipe(Fd& read_end, Fd& write_end) {
  int fds[2];
  if (::pipe2(fds, O_CLOEXEC) != 0) return false;
  read_end.reset(fds[0]);
  write_end.reset(fds[1]);
  return true;
}

void set_non_blocking(int fd) { ::fcntl(fd, F_SETFL, ::fcntl(fd, F_GETFL) | O_NONBLOCK); }

// SIGPIPE blocked for this thread while it writes to a program that may have exited: the write then fails
// with EPIPE instead of killing the whole process. A SIGPIPE our writes raised is taken off the thread's
// pending set before the mask is restored (the technique of git's and curl's sigpipe_ignore).
class SigpipeGuard {
 public:
  SigpipeGuard() {
    sigset_t pipe_only;
    sigemptyset(&pipe_only);
    sigaddset(&pipe_only, SIGPIPE);
    sigset_t pending;
    sigpending(&pending);
    was_pending_ = sigismember(&pending, SIGPIPE) == 1;
    pthread_sigmask(SIG_BLOCK, &pipe_only, &old_mask_);
  }
  SigpipeGuard(const SigpipeGuard&) = delete;
  SigpipeGuard& operator=(const SigpipeGuard&) = delete;
  ~SigpipeGuard() {
    if (!was_pending_) {
      sigset_t pipe_only;
      sigemptyset(&pipe_only);
      sigaddset(&pipe_only, SIGPIPE);
      const timespec zero{0, 0};
      while (sigtimedwait(&pipe_only, nullptr, &zero) == SIGPIPE) {
      }
    }
    pthread_sigmask(SIG_SETMASK, &old_mask_, nullptr);
  }

 private:
  sigset_t old_mask_{};
  bool was_pending_ = false;
};

// Appends what can be read now; false at end of file or on an error (the descriptor is done).
bool drain(int fd, std::string& into, std::size_t keep_bytes, bool& overflow) {
  char buffer[65536];
  while (true) {
    const ssize_t n = ::read(fd, buffer, sizeof buffer);
    if (n > 0) {
      const std::size_t room = keep_bytes > into.size() ? keep_bytes - into.size() : 0;
      into.append(buffer, std::min(room, static_cast<std::size_t>(n)));
      if (static_cast<std::size_t>(n) > room) overflow = true;
      continue;
    }
    if (n < 0 && errno == EINTR) continue;
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) return true;
    return false;
  }
}

void kill_and_reap(pid_t pid, int& status) {
  ::kill(-pid, SIGKILL);  // its process group: what it started too
  ::kill(pid, SIGKILL);
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
}

}  // namespace

SubprocessResult run_subprocess(const std::string& program, const std::vector<std::string>& arguments,
                                const std::string& input, const SubprocessOptions& options) {
  SubprocessResult result;
  Fd in_read, in_write, out_read, out_write, err_read, err_write;
  if (!make_pipe(in_read, in_write) || !make_pipe(out_read, out_write) || !make_pipe(err_read, err_write)) {
    result.spawn_error = std::strerror(errno);
    return result;
  }
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_adddup2(&actions, in_read.get(), STDIN_FILENO);
  posix_spawn_file_actions_adddup2(&actions, out_write.get(), STDOUT_FILENO);
  posix_spawn_file_actions_adddup2(&actions, err_write.get(), STDERR_FILENO);
  posix_spawnattr_t attributes;
  posix_spawnattr_init(&attributes);
  // Its own process group (killed as one at the limit), no signal blocked and SIGPIPE at its default, whatever
  // this thread has.
  posix_spawnattr_setflags(&attributes, POSIX_SPAWN_SETPGROUP | POSIX_SPAWN_SETSIGMASK | POSIX_SPAWN_SETSIGDEF);
  posix_spawnattr_setpgroup(&attributes, 0);
  sigset_t none, defaults;
  sigemptyset(&none);
  posix_spawnattr_setsigmask(&attributes, &none);
  sigemptyset(&defaults);
  sigaddset(&defaults, SIGPIPE);
  posix_spawnattr_setsigdefault(&attributes, &defaults);

  std::vector<std::string> words;
  words.push_back(program);
  words.insert(words.end(), arguments.begin(), arguments.end());
  std::vector<char*> argv;
  for (std::string& w : words) argv.push_back(w.data());
  argv.push_back(nullptr);

  const SigpipeGuard sigpipe_guard;
  const auto start = Clock::now();
  pid_t pid = -1;
  const int spawned = ::posix_spawn(&pid, program.c_str(), &actions, &attributes, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  posix_spawnattr_destroy(&attributes);
  if (spawned != 0) {
    result.spawn_error = std::strerror(spawned);
    return result;
  }
  in_read.reset();
  out_write.reset();
  err_write.reset();
  set_non_blocking(in_write.get());
  set_non_blocking(out_read.get());
  set_non_blocking(err_read.get());

  const auto deadline =
      start + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(options.timeout_s));
  std::size_t written = 0;
  if (input.empty()) in_write.reset();
  bool stderr_overflow = false;
  int status = 0;
  bool reaped = false;
  while (out_read.open() || err_read.open()) {
    const auto now = Clock::now();
    if (now >= deadline) {
      result.timed_out = true;
      break;
    }
    pollfd fds[3];
    nfds_t count = 0;
    if (in_write.open()) fds[count++] = {in_write.get(), POLLOUT, 0};
    if (out_read.open()) fds[count++] = {out_read.get(), POLLIN, 0};
    if (err_read.open()) fds[count++] = {err_read.get(), POLLIN, 0};
    const double left_ms = std::chrono::duration<double, std::milli>(deadline - now).count();
    const int ready = ::poll(fds, count, static_cast<int>(std::min(std::ceil(left_ms), 3.6e6)));
    if (ready < 0 && errno != EINTR) break;
    if (ready <= 0) continue;
    for (nfds_t k = 0; k < count; ++k) {
      if (fds[k].revents == 0) continue;
      if (fds[k].fd == in_write.get()) {
        const ssize_t n = ::write(in_write.get(), input.data() + written, input.size() - written);
        if (n > 0) written += static_cast<std::size_t>(n);
        // EPIPE: it stopped reading (exited, or closed its input); what it writes still counts.
        if ((n < 0 && errno != EAGAIN && errno != EINTR) || written == input.size()) in_write.reset();
      } else if (fds[k].fd == out_read.get()) {
        if (!drain(out_read.get(), result.standard_output, options.max_stdout_bytes, result.stdout_overflow))
          out_read.reset();
      } else if (!drain(err_read.get(), result.standard_error, options.max_stderr_bytes, stderr_overflow)) {
        err_read.reset();
      }
    }
    if (result.stdout_overflow) break;
  }
  in_write.reset();
  if (!result.timed_out && !result.stdout_overflow) {
    // Its outputs are closed; it may still run (it closed them itself, or a process it started holds them
    // no more): wait for it up to the limit.
    while (true) {
      const pid_t done = ::waitpid(pid, &status, WNOHANG);
      if (done == pid || (done < 0 && errno != EINTR)) {
        reaped = true;
        break;
      }
      if (Clock::now() >= deadline) {
        result.timed_out = true;
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
  }
  if (!reaped) kill_and_reap(pid, status);
  result.wall_time_s = std::chrono::duration<double>(Clock::now() - start).count();
  if (WIFEXITED(status)) {
    result.exited = true;
    result.exit_code = WEXITSTATUS(status);
  } else if (WIFSIGNALED(status)) {
    result.signal = WTERMSIG(status);
  }
  return result;
}

}  // namespace magbench
