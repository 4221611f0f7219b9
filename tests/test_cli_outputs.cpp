// The files the program reads and writes: no shell between a file name and the plotting script, writes that
// replace only what they should, refusals that leave every file as it was, and the calibration's own plot.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <spawn.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <nlohmann/json.hpp>
#include <thread>

#include "test_support.hpp"

extern char** environ;

namespace magbench {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using testing::expect_refused;
using testing::kScenarios;
using testing::names_in;
using testing::read_text;
using testing::RunResult;
using testing::ScratchDir;
using testing::write_text;

// Any text as one shell word.
std::string word(const std::string& text) {
  std::string quoted = "'";
  for (const char c : text) quoted += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return quoted + "'";
}
std::string word(const fs::path& path) { return word(path.string()); }

// `magbench ARGS` run in `dir` (so relative names land there), after the shell words in `before` (variables),
// with standard output to `stdout_path` (captured when empty).
RunResult run_in(const ScratchDir& dir, const std::string& before, const std::string& args,
                 const std::string& exe = MAGBENCH_EXE, const std::string& stdout_path = "") {
  const fs::path out = dir / ".stdout", err = dir / ".stderr";
  const std::string command = "cd " + word(dir.path()) + " && " + before + " " + word(exe) + " " + args + " >" +
                              (stdout_path.empty() ? word(out) : word(stdout_path)) + " 2>" + word(err);
  const int status = std::system(command.c_str());
  RunResult result;
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  result.out = read_text(out);
  result.err = read_text(err);
  fs::remove(out);
  fs::remove(err);
  return result;
}
RunResult run_in(const ScratchDir& dir, const std::string& args) { return run_in(dir, "", args); }

void simulate_raw(const ScratchDir& dir, const std::string& name = "raw.csv") {
  ASSERT_EQ(run_in(dir, "simulate " + word(kScenarios + "default.json") + " --samples 400 -o " + name).exit_code, 0);
}

mode_t mode_of(const fs::path& path) {
  struct stat info {};
  EXPECT_EQ(::stat(path.c_str(), &info), 0) << path;
  return info.st_mode;
}

// A process id that has just ended (and so names no live process).
long long ended_pid() {
  const pid_t child = ::fork();
  if (child == 0) ::_exit(0);
  int status = 0;
  ::waitpid(child, &status, 0);
  return child;
}

const std::string kTinyExperiment = R"({"description": "tiny",
  "scenario": {"sensor": {"hard_iron": [12.0, -8.0, 20.0]}, "noise": {"sigma": 0.05}, "sampling": {"samples": 200}},
  "grid": [{"path": "sampling.pattern", "values": ["uniform"]}],
  "solvers": [{"method": "sphere"}], "trials": 2})";

// --- 6: the plotting script runs without a shell, its failure is reported, and it is found where installed.

TEST(CliOutputs, APlotPrefixIsAFileNameNeverAShellCommand) {
  ScratchDir dir;
  simulate_raw(dir);
  for (const std::string prefix : {"q'; touch PWNED; echo '", "bob's"}) {
    const RunResult r = run_in(dir, "inspect raw.csv --plot " + word(prefix));
    EXPECT_EQ(r.exit_code, 0) << prefix << ": " << r.err;
    EXPECT_FALSE(fs::exists(dir / "PWNED")) << "the prefix ran as a shell command";
    for (const char* ext : {".csv", ".png", ".svg"}) EXPECT_TRUE(fs::exists(dir / (prefix + ext))) << prefix << ext;
  }
}

TEST(CliOutputs, AFailingPlotScriptExitsWithAnInternalErrorAndLeavesTheOldFiles) {
  ScratchDir dir;
  simulate_raw(dir);
  fs::create_directories(dir / "scripts");
  write_text(dir / "scripts" / "report.py", "raise SystemExit(\"No module named 'matplotlib'\")\n");
  write_text(dir / "old.png", "the picture of an earlier run");
  const RunResult r = run_in(dir, "MAGBENCH_SCRIPTS=scripts", "inspect raw.csv --plot old");
  EXPECT_EQ(r.exit_code, 4) << r.err;  // the installation is broken, not the input
  EXPECT_EQ(r.out, "");
  EXPECT_NE(r.err.find("No module named 'matplotlib'"), std::string::npos) << r.err;
  EXPECT_EQ(names_in(dir.path()), (std::vector<std::string>{"old.png", "raw.csv", "scripts"}));
  EXPECT_EQ(read_text(dir / "old.png"), "the picture of an earlier run");

  const RunResult missing = run_in(dir, "MAGBENCH_SCRIPTS=nowhere", "calibrate raw.csv --plot cal -o cal.json");
  EXPECT_EQ(missing.exit_code, 4) << missing.err;
  EXPECT_NE(missing.err.find("nowhere/report.py"), std::string::npos) << missing.err;
  EXPECT_EQ(names_in(dir.path()), (std::vector<std::string>{"old.png", "raw.csv", "scripts"}));
}

TEST(CliOutputs, AnInstalledProgramFindsTheScriptInstalledBesideIt) {
  ScratchDir dir;
  simulate_raw(dir);
  fs::create_directories(dir / "prefix" / "bin");
  const fs::path program = dir / "prefix" / "bin" / "magbench";
  fs::copy_file(MAGBENCH_EXE, program);
  fs::permissions(program, fs::perms::owner_all);
  // Without its share/magbench/report.py the copy has no other place to look (no source path compiled in).
  const RunResult alone = run_in(dir, "unset MAGBENCH_SCRIPTS;", "inspect raw.csv --plot a", program.string());
  EXPECT_EQ(alone.exit_code, 4) << alone.err;
  EXPECT_NE(alone.err.find("share/magbench/report.py"), std::string::npos) << alone.err;
  fs::create_directories(dir / "prefix" / "share" / "magbench");
  fs::copy_file(std::string(MAGBENCH_SOURCE_DIR) + "/scripts/report.py",
                dir / "prefix" / "share" / "magbench" / "report.py");
  const RunResult installed = run_in(dir, "unset MAGBENCH_SCRIPTS;", "inspect raw.csv --plot a", program.string());
  EXPECT_EQ(installed.exit_code, 0) << installed.err;
  EXPECT_TRUE(fs::exists(dir / "a.png"));
}

TEST(CliOutputs, ControlBytesFromAFileAreEscapedInErrorMessages) {
  ScratchDir dir;
  write_text(dir / "bad.csv", "x,y,z\n1,2,3\n4,\x1b]0;owned\x07\x1b[2J,6\n");
  const RunResult r = run_in(dir, "calibrate bad.csv");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.err.find('\x1b'), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find('\x07'), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("bad.csv:3:3: "), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("'\\x1b]0;owned\\x07\\x1b[2J'"), std::string::npos) << r.err;
}

// --- 7: what a write replaces.

TEST(CliOutputs, AFifoIsWrittenInPlace) {
  ScratchDir dir;
  simulate_raw(dir);
  ASSERT_EQ(::mkfifo((dir / "pipe").c_str(), 0600), 0);
  // A reader on the FIFO; it gives up after 20 s if nothing ever opens the FIFO for writing.
  const RunResult r = run_in(dir, "(timeout 20 cat pipe > copy.json &);", "calibrate raw.csv -o pipe");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(S_ISFIFO(mode_of(dir / "pipe")));
  for (int i = 0; i < 200 && !json::accept(read_text(dir / "copy.json")); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_TRUE(json::parse(read_text(dir / "copy.json")).contains("matrix"));
}

TEST(CliOutputs, ADeviceNodeIsWrittenInPlace) {
  ScratchDir dir;
  simulate_raw(dir);
  // A node of /dev/null's device in the scratch folder, so that the old behaviour replaced only it.
  if (::mknod((dir / "null").c_str(), S_IFCHR | 0666, makedev(1, 3)) != 0) GTEST_SKIP() << "mknod needs privileges";
  const RunResult r = run_in(dir, "calibrate raw.csv -o null");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(S_ISCHR(mode_of(dir / "null")));
  EXPECT_EQ(names_in(dir.path()), (std::vector<std::string>{"null", "raw.csv"}));
}

TEST(CliOutputs, ADescriptorPathIsTheDescriptorItNames) {
  ScratchDir dir;
  simulate_raw(dir);
  write_text(dir / "log", "earlier lines\n");
  const RunResult r = run_in(dir, "calibrate raw.csv -o /dev/fd/3 3>>log");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string log = read_text(dir / "log");
  EXPECT_EQ(log.substr(0, 14), "earlier lines\n");  // appended, as the shell opened it, not replaced
  EXPECT_TRUE(json::parse(log.substr(14)).contains("matrix"));
}

TEST(CliOutputs, AReplacedFileKeepsItsModeAndANewOneGetsTheUmasks) {
  ScratchDir dir;
  simulate_raw(dir);
  write_text(dir / "cal.json", "old");
  fs::permissions(dir / "cal.json", fs::perms::owner_read | fs::perms::owner_write);
  ASSERT_EQ(run_in(dir, "calibrate raw.csv -o cal.json").exit_code, 0);
  EXPECT_EQ(mode_of(dir / "cal.json") & 0777, 0600u);
  EXPECT_NE(read_text(dir / "cal.json"), "old");
  ASSERT_EQ(run_in(dir, "umask 027;", "calibrate raw.csv -o new.json").exit_code, 0);
  EXPECT_EQ(mode_of(dir / "new.json") & 0777, 0640u);
}

TEST(CliOutputs, ASymlinkIsWrittenThroughToItsTarget) {
  ScratchDir dir;
  simulate_raw(dir);
  fs::create_directories(dir / "real");
  write_text(dir / "real" / "cal.json", "old");
  fs::create_symlink("real/cal.json", dir / "link.json");
  fs::create_symlink("real/missing.json", dir / "dangling.json");
  ASSERT_EQ(run_in(dir, "calibrate raw.csv -o link.json").exit_code, 0);
  ASSERT_EQ(run_in(dir, "calibrate raw.csv -o dangling.json").exit_code, 0);
  EXPECT_TRUE(fs::is_symlink(dir / "link.json"));
  EXPECT_TRUE(fs::is_symlink(dir / "dangling.json"));
  EXPECT_TRUE(json::parse(read_text(dir / "real" / "cal.json")).contains("matrix"));
  EXPECT_TRUE(json::parse(read_text(dir / "real" / "missing.json")).contains("matrix"));
  EXPECT_EQ(names_in(dir / "real"), (std::vector<std::string>{"cal.json", "missing.json"}));
}

TEST(CliOutputs, AnOutputThatIsAnInputIsRefused) {
  ScratchDir dir;
  simulate_raw(dir);
  ASSERT_EQ(run_in(dir, "simulate " + word(kScenarios + "default.json") + " --samples 50 --truth truth.json").exit_code,
            0);
  ASSERT_EQ(run_in(dir, "calibrate raw.csv -o cal.json").exit_code, 0);
  fs::copy_file(kScenarios + "default.json", dir / "scenario.json");
  fs::create_symlink("raw.csv", dir / "raw-link.csv");
  const std::string raw = read_text(dir / "raw.csv"), cal = read_text(dir / "cal.json"),
                    truth = read_text(dir / "truth.json");
  for (const std::string args :
       {"calibrate raw.csv -o ./raw.csv", "calibrate raw.csv -o raw-link.csv",
        "simulate scenario.json -o scenario.json", "simulate scenario.json -o cal.json --truth cal.json",
        "apply cal.json raw.csv -o cal.json", "apply cal.json raw.csv -o raw.csv", "inspect raw.csv -o raw.csv",
        "inspect raw.csv --plot raw", "evaluate cal.json truth.json -o truth.json",
        "recommend --trials 1 raw.csv -o raw.csv", "calibrate raw.csv --plot cal -o cal.csv"}) {
    SCOPED_TRACE(args);
    const RunResult r = run_in(dir, args);
    EXPECT_EQ(r.exit_code, 2) << r.err;
    EXPECT_EQ(r.out, "");
    EXPECT_TRUE(r.err.find("is also an input") != std::string::npos ||
                r.err.find("named as two outputs") != std::string::npos)
        << r.err;
    EXPECT_EQ(read_text(dir / "raw.csv"), raw);
    EXPECT_EQ(read_text(dir / "cal.json"), cal);
    EXPECT_EQ(read_text(dir / "truth.json"), truth);
  }
  EXPECT_EQ(read_text(dir / "scenario.json"), read_text(kScenarios + "default.json"));
  EXPECT_EQ(names_in(dir.path()),
            (std::vector<std::string>{"cal.json", "raw-link.csv", "raw.csv", "scenario.json", "truth.json"}));
}

// magbench simulate with its stdout on a pipe nobody reads: it blocks writing the CSV while the truth's
// temporary exists (standard output is written after every temporary and before the renames).
struct BlockedSimulate {
  pid_t pid = -1;
  int read_end = -1;
};

BlockedSimulate start_blocked_simulate(const ScratchDir& dir) {
  int fds[2];
  EXPECT_EQ(::pipe(fds), 0);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_adddup2(&actions, fds[1], 1);
  posix_spawn_file_actions_addclose(&actions, fds[0]);
  posix_spawn_file_actions_addclose(&actions, fds[1]);
  posix_spawn_file_actions_addopen(&actions, 2, "/dev/null", O_WRONLY, 0);
  const std::string scenario = kScenarios + "default.json", truth = (dir / "out" / "t.json").string();
  std::vector<std::string> args = {MAGBENCH_EXE, "simulate", scenario, "--samples", "20000", "--truth", truth};
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  // The signals' default actions, whatever the test runner ignores.
  posix_spawnattr_t attributes;
  posix_spawnattr_init(&attributes);
  sigset_t defaults;
  sigemptyset(&defaults);
  sigaddset(&defaults, SIGTERM);
  sigaddset(&defaults, SIGPIPE);
  posix_spawnattr_setsigdefault(&attributes, &defaults);
  posix_spawnattr_setflags(&attributes, POSIX_SPAWN_SETSIGDEF);
  BlockedSimulate run;
  EXPECT_EQ(::posix_spawn(&run.pid, MAGBENCH_EXE, &actions, &attributes, argv.data(), environ), 0);
  posix_spawn_file_actions_destroy(&actions);
  posix_spawnattr_destroy(&attributes);
  ::close(fds[1]);
  run.read_end = fds[0];
  // Until something appears in the output folder (20 s at most).
  for (int i = 0; i < 2000 && fs::is_empty(dir / "out"); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  EXPECT_FALSE(fs::is_empty(dir / "out"));
  return run;
}

TEST(CliOutputs, ASignalDuringAWriteRemovesTheTemporaries) {
  ScratchDir dir;
  fs::create_directories(dir / "out");
  {
    const BlockedSimulate run = start_blocked_simulate(dir);
    ::kill(run.pid, SIGTERM);
    int status = 0;
    ASSERT_EQ(::waitpid(run.pid, &status, 0), run.pid);
    ::close(run.read_end);
    EXPECT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGTERM) << status;
    EXPECT_EQ(names_in(dir / "out"), std::vector<std::string>{});  // neither the truth nor its temporary
  }
  {
    // The reader goes away (`magbench simulate --truth t.json | head`): SIGPIPE.
    const BlockedSimulate run = start_blocked_simulate(dir);
    ::close(run.read_end);
    int status = 0;
    ASSERT_EQ(::waitpid(run.pid, &status, 0), run.pid);
    EXPECT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGPIPE) << status;
    EXPECT_EQ(names_in(dir / "out"), std::vector<std::string>{});
  }
}

TEST(CliOutputs, TheNextWriteRemovesTheTemporariesOfKilledRuns) {
  ScratchDir dir;
  simulate_raw(dir);
  const std::string dead = std::to_string(ended_pid()), alive = std::to_string(::getpid());
  for (const std::string& name : {".cal.json.magbench-tmp." + dead, ".cal.json.magbench-tmp." + alive,
                                  ".other.json.magbench-tmp." + dead, ".cal.json.magbench-tmp.x" + dead}) {
    write_text(dir / name, "half a file");
  }
  ASSERT_EQ(run_in(dir, "calibrate raw.csv -o cal.json").exit_code, 0);
  // Only the dead run's temporary of this very file goes; a live process' and other files' stay.
  EXPECT_EQ(names_in(dir.path()),
            (std::vector<std::string>{".cal.json.magbench-tmp." + alive, ".cal.json.magbench-tmp.x" + dead,
                                      ".other.json.magbench-tmp." + dead, "cal.json", "raw.csv"}));
}

// --- 8: a refusal leaves every output as it was.

TEST(CliOutputs, ARefusedOutputLeavesNoOtherOutputBehind) {
  ScratchDir dir;
  const RunResult sim =
      run_in(dir, "simulate " + word(kScenarios + "default.json") + " --truth t.json -o nodir/raw.csv");
  expect_refused(sim, "nodir/raw.csv: cannot write: the folder 'nodir' does not exist");
  EXPECT_EQ(names_in(dir.path()), std::vector<std::string>{});

  write_text(dir / "tiny.json", kTinyExperiment);
  fs::create_directories(dir / "out" / "results.json");
  const RunResult cmp = run_in(dir, "compare tiny.json -o out");
  expect_refused(cmp, "out/results.json: is a directory");
  EXPECT_EQ(names_in(dir / "out"), std::vector<std::string>{"results.json"});
  const RunResult mrg = run_in(dir, "merge shard -o out");
  EXPECT_EQ(mrg.exit_code, 2);
  EXPECT_EQ(names_in(dir / "out"), std::vector<std::string>{"results.json"});
  const RunResult made = run_in(dir, "compare tiny.json -o new/deeper");
  ASSERT_EQ(made.exit_code, 0) << made.err;
  EXPECT_EQ(names_in(dir / "new" / "deeper"),
            (std::vector<std::string>{"SUMMARY.md", "results.csv", "results.json", "time.csv"}));
}

TEST(CliOutputs, CheckUpdateThatCannotReportKeepsTheBaseline) {
  ScratchDir dir;
  write_text(dir / "tiny.json", kTinyExperiment);
  const std::string baseline =
      R"({"experiment": "tiny.json", "trials": 1, "time_samples": 100, "time_repetitions": 1, "thread_samples": 10000})";
  write_text(dir / "baseline.json", baseline);
  const RunResult r = run_in(dir, "", "check --update baseline.json", MAGBENCH_EXE, "/dev/full");
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("standard output"), std::string::npos) << r.err;
  EXPECT_EQ(read_text(dir / "baseline.json"), baseline);
  EXPECT_EQ(names_in(dir.path()), (std::vector<std::string>{"baseline.json", "tiny.json"}));
  const RunResult ok = run_in(dir, "check --update baseline.json");
  ASSERT_EQ(ok.exit_code, 0) << ok.err;
  EXPECT_TRUE(json::parse(read_text(dir / "baseline.json")).contains("figures"));
}

// --- 9: directories as inputs, files as output folders.

TEST(CliOutputs, ADirectoryGivenAsAnInputIsRefusedByName) {
  ScratchDir dir;
  simulate_raw(dir);
  ASSERT_EQ(run_in(dir, "calibrate raw.csv -o cal.json").exit_code, 0);
  fs::create_directories(dir / "folder");
  for (const std::string args : {"simulate folder", "evaluate folder cal.json", "evaluate cal.json folder",
                                 "apply folder raw.csv", "apply cal.json folder", "compare folder", "check folder",
                                 "calibrate folder", "inspect folder", "recommend folder"}) {
    SCOPED_TRACE(args);
    expect_refused(run_in(dir, args), "folder: is a directory; expected a file");
  }
}

TEST(CliOutputs, AFileGivenAsTheOutputFolderIsRefused) {
  ScratchDir dir;
  simulate_raw(dir);
  write_text(dir / "tiny.json", kTinyExperiment);
  const std::string raw = read_text(dir / "raw.csv");
  expect_refused(run_in(dir, "compare tiny.json -o raw.csv"), "raw.csv: is not a directory");
  expect_refused(run_in(dir, "compare tiny.json --shard 1/2 -o raw.csv"), "raw.csv: is not a directory");
  ASSERT_EQ(run_in(dir, "compare tiny.json --shard 1/1 -o shard").exit_code, 0);
  expect_refused(run_in(dir, "merge shard -o raw.csv"), "raw.csv: is not a directory");
  EXPECT_EQ(read_text(dir / "raw.csv"), raw);
}

// --- 22: the calibration being shipped, drawn.

TEST(CliOutputs, CalibratePlotDrawsTheCalibrationItWrites) {
  ScratchDir dir;
  simulate_raw(dir);
  const RunResult r = run_in(dir, "calibrate --method ellipsoid raw.csv --plot shipped");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json cal = json::parse(r.out);
  for (const char* ext : {".csv", ".png", ".svg"})
    EXPECT_GT(fs::file_size(dir / (std::string("shipped") + ext)), 1000u) << ext;
  // The CSV holds the raw samples and exactly what the printed calibration makes of them.
  const std::string csv = read_text(dir / "shipped.csv");
  ASSERT_EQ(csv.substr(0, csv.find('\n')), "x,y,z,cx,cy,cz");
  std::istringstream rows(csv.substr(csv.find('\n') + 1));
  std::string line;
  int count = 0;
  while (std::getline(rows, line)) {
    double v[6];
    ASSERT_EQ(std::sscanf(line.c_str(), "%lf,%lf,%lf,%lf,%lf,%lf", &v[0], &v[1], &v[2], &v[3], &v[4], &v[5]), 6)
        << line;
    for (int i = 0; i < 3; ++i) {
      double corrected = 0.0;
      for (int j = 0; j < 3; ++j)
        corrected += cal["matrix"][i][j].get<double>() * (v[j] - cal["offset"][j].get<double>());
      EXPECT_NEAR(v[3 + i], corrected, 1e-9 * cal["field"].get<double>());
    }
    ++count;
  }
  EXPECT_EQ(count, cal["samples"].get<int>());
  const std::string svg = read_text(dir / "shipped.svg");
  for (const char* title : {"raw X-Y", "corrected Y-Z", "magnitude", "coverage"})
    EXPECT_NE(svg.find(title), std::string::npos) << title;
  // With -o, the calibration and its plot are one set of outputs.
  ASSERT_EQ(run_in(dir, "calibrate --method ellipsoid raw.csv --plot again -o cal.json").exit_code, 0);
  EXPECT_EQ(read_text(dir / "cal.json"), r.out);
  EXPECT_EQ(read_text(dir / "again.csv"), csv);
  EXPECT_EQ(read_text(dir / "again.png"), read_text(dir / "shipped.png"));  // the same bytes every time
  // The planar version draws too.
  ASSERT_EQ(run_in(dir, "simulate " + word(kScenarios + "planar_bench.json") + " -o level.csv").exit_code, 0);
  const RunResult planar = run_in(dir, "calibrate --planar level.csv --plot level-plot");
  ASSERT_EQ(planar.exit_code, 0) << planar.err;
  EXPECT_GT(fs::file_size(dir / "level-plot.png"), 1000u);
}

}  // namespace
}  // namespace magbench
