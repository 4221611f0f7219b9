#include "magbench/io/atomic_file.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <sys/stat.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <cerrno>
#include <charconv>
#include <csignal>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <limits>
#include <optional>

#include "magbench/models/types.hpp"

namespace magbench {
namespace {

namespace fs = std::filesystem;

// The temporaries that exist right now, for the signal handler: fixed buffers, since a handler may not
// allocate (only async-signal-safe calls: unlink, raise). A path too long for a slot is not listed; a later
// run removes it as stale.
constexpr std::size_t kSlots = 64;
constexpr std::size_t kPathBytes = 4096;
std::array<std::array<char, kPathBytes>, kSlots> temporary_paths;
std::array<std::atomic<bool>, kSlots> slot_in_use;
static_assert(std::atomic<bool>::is_always_lock_free, "the signal handler reads these flags");

extern "C" void remove_temporaries_and_end(int signal_number) {
  for (std::size_t i = 0; i < kSlots; ++i) {
    if (slot_in_use[i].load()) ::unlink(temporary_paths[i].data());
  }
  // SA_RESETHAND restored the default action; the signal is blocked until the handler returns, and then
  // ends the process with the status a caller expects from it.
  ::raise(signal_number);
}

void install_signal_cleanup() {
  static bool installed = false;
  if (installed) return;
  installed = true;
  for (const int signal_number : {SIGINT, SIGTERM, SIGHUP, SIGPIPE}) {
    struct sigaction current {};
    if (::sigaction(signal_number, nullptr, &current) != 0) continue;
    // An ignored signal (nohup) stays ignored; a handler someone else installed stays theirs.
    if ((current.sa_flags & SA_SIGINFO) != 0 || current.sa_handler != SIG_DFL) continue;
    struct sigaction action {};
    action.sa_handler = remove_temporaries_and_end;
    sigemptyset(&action.sa_mask);
    action.sa_flags = SA_RESETHAND;
    ::sigaction(signal_number, &action, nullptr);
  }
}

int list_temporary(const std::string& path) {
  install_signal_cleanup();
  if (path.size() >= kPathBytes) return -1;
  for (std::size_t i = 0; i < kSlots; ++i) {
    if (slot_in_use[i].load()) continue;
    std::memcpy(temporary_paths[i].data(), path.c_str(), path.size() + 1);
    slot_in_use[i].store(true);
    return static_cast<int>(i);
  }
  return -1;
}

void unlist_temporary(int& slot) {
  if (slot >= 0) slot_in_use[static_cast<std::size_t>(slot)].store(false);
  slot = -1;
}

constexpr std::string_view kTemporaryMark = ".magbench-tmp.";

std::string temporary_name(const std::string& name, long long pid) {
  return fmt::format(".{}{}{}", name, kTemporaryMark, pid);
}

// Temporaries of `name` left by a run that is gone (killed by a signal no handler can catch). Conservative:
// only our own naming, a regular file of ours, and a process id that no longer exists.
void remove_stale_temporaries(const fs::path& dir, const std::string& name) {
  const std::string stem = fmt::format(".{}{}", name, kTemporaryMark);
  std::error_code error;
  for (fs::directory_iterator it(dir.empty() ? fs::path(".") : dir, error), end; !error && it != end;
       it.increment(error)) {
    const std::string entry = it->path().filename().string();
    if (entry.size() <= stem.size() || entry.compare(0, stem.size(), stem) != 0) continue;
    const char* digits = entry.data() + stem.size();
    long long pid = 0;
    const auto [rest, failure] = std::from_chars(digits, entry.data() + entry.size(), pid);
    if (failure != std::errc() || rest != entry.data() + entry.size() || pid <= 0 || pid == ::getpid() ||
        pid > std::numeric_limits<pid_t>::max()) {
      continue;
    }
    if (::kill(static_cast<pid_t>(pid), 0) == 0 || errno != ESRCH) continue;  // alive (or not ours to ask)
    struct stat info {};
    if (::lstat(it->path().c_str(), &info) == 0 && S_ISREG(info.st_mode) && info.st_uid == ::geteuid()) {
      ::unlink(it->path().c_str());
    }
  }
}

// The path with every symlink followed to the file it names (which may not exist yet).
fs::path final_target(const std::string& path) {
  fs::path target(path);
  for (int hops = 0; hops < 40; ++hops) {
    std::error_code error;
    if (!fs::is_symlink(fs::symlink_status(target, error))) return target;
    const fs::path link = fs::read_symlink(target, error);
    if (error) throw InputError(fmt::format("{}: cannot follow the symbolic link: {}", path, error.message()));
    target = link.is_absolute() ? link : target.parent_path() / link;
  }
  throw InputError(fmt::format("{}: too many levels of symbolic links", path));
}

// The descriptor a path names by the conventions of /dev and /proc, so that `-o /dev/stdout >> log` appends to
// the log instead of replacing it.
std::optional<int> descriptor_named(const std::string& path) {
  if (path == "/dev/stdout") return 1;
  if (path == "/dev/stderr") return 2;
  for (const std::string_view prefix : {"/dev/fd/", "/proc/self/fd/"}) {
    if (path.size() <= prefix.size() || path.compare(0, prefix.size(), prefix) != 0) continue;
    int fd = -1;
    const auto [rest, failure] = std::from_chars(path.data() + prefix.size(), path.data() + path.size(), fd);
    if (failure == std::errc() && rest == path.data() + path.size() && fd >= 0) return fd;
  }
  return std::nullopt;
}

std::string folder_of(const fs::path& target) { return target.has_parent_path() ? target.parent_path().string() : "."; }

[[noreturn]] void cannot_write(const std::string& path, int error) {
  throw InputError(fmt::format("{}: cannot write: {}", path, std::strerror(error)));
}

void write_all(int fd, std::string_view content, const std::string& path, bool close_on_error = true) {
  while (!content.empty()) {
    const ssize_t written = ::write(fd, content.data(), content.size());
    if (written < 0 && errno == EINTR) continue;
    if (written <= 0) {
      const int error = written < 0 ? errno : EIO;
      if (close_on_error) ::close(fd);
      cannot_write(path, error);
    }
    content.remove_prefix(static_cast<std::size_t>(written));
  }
}

// A regular file or a new one is replaced through a temporary; a directory is refused; anything else
// (a device, a FIFO) is written in place, since renaming over it would replace the node itself.
struct TargetState {
  bool exists = false;
  bool regular = false;
  struct stat info {};
};

TargetState examine_target(const std::string& path, const fs::path& target) {
  TargetState state;
  if (::stat(target.c_str(), &state.info) != 0) {
    if (errno != ENOENT) cannot_write(path, errno);
    struct stat folder {};
    const std::string dir = folder_of(target);
    if (::stat(dir.c_str(), &folder) != 0 || !S_ISDIR(folder.st_mode)) {
      throw InputError(fmt::format("{}: cannot write: the folder '{}' does not exist", path, dir));
    }
    return state;
  }
  if (S_ISDIR(state.info.st_mode)) throw InputError(fmt::format("{}: is a directory; expected a file to write", path));
  state.exists = true;
  state.regular = S_ISREG(state.info.st_mode);
  return state;
}

bool same_file(const std::string& a, const std::string& b) {
  struct stat sa {
  }, sb{};
  return ::stat(a.c_str(), &sa) == 0 && ::stat(b.c_str(), &sb) == 0 && sa.st_dev == sb.st_dev && sa.st_ino == sb.st_ino;
}

}  // namespace

OutputSet::~OutputSet() { discard(); }

void OutputSet::add(const std::string& path, std::string content) {
  if (prepared_) throw std::logic_error(fmt::format("OutputSet::add({}) after prepare()", path));
  Entry entry;
  entry.path = path;
  entry.content = std::move(content);
  const std::optional<int> descriptor = descriptor_named(path);
  if (path.empty() || descriptor == 1) {
    entry.kind = Kind::kStandardOutput;
  } else if (descriptor) {
    entry.kind = Kind::kDescriptor;
    entry.descriptor = *descriptor;
  } else {
    entry.target = final_target(path).string();
    entry.kind = Kind::kReplace;  // decided at prepare(), which looks at the target
  }
  entries_.push_back(std::move(entry));
}

void OutputSet::add_external(const std::string& path, std::string content) {
  add(path, std::move(content));
  entries_.back().kind = Kind::kExternal;
}

void OutputSet::add_directory(const std::string& path) { directories_.push_back(path); }

void OutputSet::prepare() {
  if (prepared_) return;
  prepared_ = true;
  try {
    for (const std::string& dir : directories_) {
      std::vector<fs::path> missing;
      std::error_code error;
      for (fs::path p = fs::absolute(dir, error).lexically_normal();
           !p.empty() && !fs::exists(fs::symlink_status(p, error)); p = p.parent_path()) {
        missing.push_back(p);
        if (p == p.parent_path()) break;
      }
      for (auto it = missing.rbegin(); it != missing.rend(); ++it) {
        if (!fs::create_directory(*it, error) && error) {
          throw InputError(fmt::format("{}: cannot create the folder: {}", dir, error.message()));
        }
        created_directories_.push_back(it->string());
      }
      if (!fs::is_directory(dir, error)) throw InputError(fmt::format("{}: is not a directory", dir));
    }
    for (Entry& entry : entries_) {
      if (entry.kind == Kind::kStandardOutput || entry.kind == Kind::kDescriptor) continue;
      const fs::path target(entry.target);
      const TargetState state = examine_target(entry.path, target);
      if (state.exists && !state.regular) {
        if (entry.kind == Kind::kExternal) {
          throw InputError(fmt::format("{}: is not a regular file, and another program uses it by name", entry.path));
        }
        entry.kind = Kind::kInPlace;
        continue;
      }
      remove_stale_temporaries(target.parent_path(), target.filename().string());
      entry.temporary = (target.parent_path() / temporary_name(target.filename().string(), ::getpid())).string();
      entry.slot = list_temporary(entry.temporary);
      int fd = ::open(entry.temporary.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
      if (fd < 0 && errno == EEXIST) {  // our process id, left by an earlier process that had it
        ::unlink(entry.temporary.c_str());
        fd = ::open(entry.temporary.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
      }
      if (fd < 0) {
        const int error = errno;
        unlist_temporary(entry.slot);
        entry.temporary.clear();
        cannot_write(entry.path, error);
      }
      if (state.exists) {
        // Keep the owner where we may (root replacing another user's file) and the permission bits.
        if (::fchown(fd, state.info.st_uid, state.info.st_gid) != 0) { /* not permitted: the file becomes ours */
        }
        if (::fchmod(fd, state.info.st_mode & 0777) != 0) {
          const int error = errno;
          ::close(fd);
          cannot_write(entry.path, error);
        }
      }
      write_all(fd, entry.content, entry.path);
      const bool synced = ::fsync(fd) == 0;
      const int sync_error = errno;
      if (::close(fd) != 0 || !synced) cannot_write(entry.path, synced ? errno : sync_error);
    }
  } catch (...) {
    discard();
    throw;
  }
}

const std::string& OutputSet::temporary_of(const std::string& path) const {
  for (const Entry& entry : entries_) {
    if (entry.path == path && entry.kind == Kind::kExternal && !entry.temporary.empty()) return entry.temporary;
  }
  throw std::logic_error(fmt::format("OutputSet::temporary_of({}): not a prepared add_external()", path));
}

void OutputSet::commit() {
  prepare();
  try {
    // What cannot be taken back comes after every temporary is complete and before any rename.
    for (const Entry& entry : entries_) {
      if (entry.kind == Kind::kStandardOutput) {
        std::cout << entry.content << std::flush;
        if (!std::cout) throw InputError("cannot write to standard output");
      } else if (entry.kind == Kind::kDescriptor) {
        write_all(entry.descriptor, entry.content, entry.path, false);
      } else if (entry.kind == Kind::kInPlace) {
        const int fd = ::open(entry.target.c_str(), O_WRONLY | O_NOCTTY | O_CLOEXEC);
        if (fd < 0) cannot_write(entry.path, errno);
        write_all(fd, entry.content, entry.path);
        if (::close(fd) != 0) cannot_write(entry.path, errno);
      } else if (entry.kind == Kind::kExternal) {
        struct stat info {};
        if (::stat(entry.temporary.c_str(), &info) != 0 || info.st_size == 0) {
          throw std::runtime_error(fmt::format("{}: the program that writes it left it empty", entry.path));
        }
      }
    }
    // Same-folder renames; a failure here (after the checks above, hardly possible) leaves the earlier
    // files of the set renamed.
    for (Entry& entry : entries_) {
      if (entry.temporary.empty()) continue;
      if (std::rename(entry.temporary.c_str(), entry.target.c_str()) != 0) cannot_write(entry.path, errno);
      entry.temporary.clear();
      unlist_temporary(entry.slot);
    }
  } catch (...) {
    discard();
    throw;
  }
  entries_.clear();
  created_directories_.clear();
}

void OutputSet::discard() noexcept {
  for (Entry& entry : entries_) {
    if (!entry.temporary.empty()) ::unlink(entry.temporary.c_str());
    entry.temporary.clear();
    unlist_temporary(entry.slot);
  }
  entries_.clear();
  // Only folders this set created, only when empty, innermost first.
  for (auto it = created_directories_.rbegin(); it != created_directories_.rend(); ++it) ::rmdir(it->c_str());
  created_directories_.clear();
}

void write_file_atomically(const std::string& path, std::string_view content) {
  OutputSet outputs;
  outputs.add(path, std::string(content));
  outputs.commit();
}

void check_output_paths(const std::vector<std::string>& outputs, const std::vector<std::string>& inputs) {
  std::vector<std::pair<std::string, fs::path>> replaced;  // regular or new files, by where they end up
  for (const std::string& path : outputs) {
    if (path.empty() || descriptor_named(path)) continue;
    const fs::path target = final_target(path);
    const TargetState state = examine_target(path, target);
    if (state.exists && !state.regular) continue;  // written in place: a device or FIFO may be named twice
    const std::string folder = folder_of(target);
    if (::faccessat(AT_FDCWD, folder.c_str(), W_OK | X_OK, AT_EACCESS) != 0) {
      cannot_write(path, errno);
    }
    for (const std::string& input : inputs) {
      if (state.exists && input != "-" && same_file(target.string(), input)) {
        const std::string named = input == path ? std::string() : fmt::format(" ({})", input);
        throw InputError(
            fmt::format("{}: is also an input of this command{}: write the output to another file", path, named));
      }
    }
    std::error_code error;
    const fs::path where = fs::weakly_canonical(fs::absolute(target, error), error);
    for (const auto& [other, other_where] : replaced) {
      if (where == other_where || (state.exists && same_file(target.string(), other))) {
        throw InputError(fmt::format("{}: named as two outputs ({} and {})", path, other, path));
      }
    }
    replaced.emplace_back(path, where);
  }
}

void check_output_directory(const std::string& path) {
  std::error_code error;
  const fs::file_status status = fs::status(path, error);
  if (fs::exists(status)) {
    if (!fs::is_directory(status)) {
      throw InputError(fmt::format("{}: is not a directory: -o names the folder the outputs go to", path));
    }
    return;
  }
  fs::path existing = fs::absolute(path, error).lexically_normal();
  while (existing.has_parent_path() && existing != existing.parent_path() &&
         !fs::exists(fs::symlink_status(existing, error))) {
    existing = existing.parent_path();
  }
  if (!fs::is_directory(existing, error)) {
    throw InputError(fmt::format("{}: cannot create the folder: {} is not a directory", path, existing.string()));
  }
}

void check_input_file(const std::string& path) {
  struct stat info {};
  if (path != "-" && ::stat(path.c_str(), &info) == 0 && S_ISDIR(info.st_mode)) {
    throw InputError(fmt::format("{}: is a directory; expected a file", path));
  }
}

}  // namespace magbench
