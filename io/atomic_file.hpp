// Writing the program's outputs so that a failure or a signal leaves the old files, never half of one, and
// the checks of the paths a command reads and writes, made before any work.
//
// A regular file (or a new one) is written to a temporary beside it, `.NAME.magbench-tmp.PID`, and renamed
// over it; the file keeps its permission bits, a new one gets 0666 less the umask as with any open. A symlink
// is followed: its target is replaced and the link stays. Anything else that is not a directory (a device
// such as /dev/null, a FIFO) is written in place. /dev/stdout, /dev/stderr, /dev/fd/N and /proc/self/fd/N are
// the descriptors the program already has, written as a shell writes them. Temporaries are removed on SIGINT,
// SIGTERM, SIGHUP and SIGPIPE; after an uncatchable kill, the next write of the same file removes the ones
// whose process is gone.
#pragma once

#include <string>
#include <string_view>
#include <vector>

namespace magbench {

// A set of outputs written together: prepare() checks every target and writes every temporary, commit()
// then writes standard output and the in-place targets and renames every temporary over its target. Any
// failure before the renames leaves every old file as it was; the temporaries are removed (also by the
// destructor, when commit() is never reached). Errors are InputError naming the path.
class OutputSet {
 public:
  OutputSet() = default;
  OutputSet(const OutputSet&) = delete;
  OutputSet& operator=(const OutputSet&) = delete;
  ~OutputSet();

  // `content` goes to `path`; an empty path is standard output (written after every temporary). Every add
  // comes before prepare().
  void add(const std::string& path, std::string content);
  // `path` is also read or written by another program, by name: after prepare(), it finds `content` in
  // temporary_of(path) and may write it; commit() renames it. It must be (or become) a regular file.
  void add_external(const std::string& path, std::string content = {});
  // A folder created at prepare() when missing (with its parents), and removed again on failure.
  void add_directory(const std::string& path);

  void prepare();
  void commit();
  const std::string& temporary_of(const std::string& path) const;

 private:
  enum class Kind { kStandardOutput, kDescriptor, kReplace, kExternal, kInPlace };
  struct Entry {
    std::string path;       // as given, for messages
    std::string target;     // the file written: the path with its symlinks followed
    std::string temporary;  // beside the target, for kReplace and kExternal
    std::string content;
    Kind kind = Kind::kReplace;
    int slot = -1;        // in the signal handler's list while the temporary exists
    int descriptor = -1;  // kDescriptor: /dev/stderr, /dev/fd/N
  };
  void discard() noexcept;
  std::vector<Entry> entries_;
  std::vector<std::string> directories_, created_directories_;
  bool prepared_ = false;
};

// One output, as an OutputSet of one.
void write_file_atomically(const std::string& path, std::string_view content);

// Refuses (InputError) before any work: an output that is a directory, in a folder that does not exist, named
// twice, or that is one of the inputs (the same file by device and inode, so ./a.csv and a.csv match; an
// input "-" is standard input). Empty output paths (standard output) are skipped.
void check_output_paths(const std::vector<std::string>& outputs, const std::vector<std::string>& inputs);
// The same for a folder of outputs (-o DIR): not an existing file, and a missing one can be created.
void check_output_directory(const std::string& path);
// Refuses an input that is a directory, naming it ("-", standard input, passes).
void check_input_file(const std::string& path);

}  // namespace magbench
