// The external-solver protocol (docs/external.md): what the program is given, what is read back, every way
// the program can fail, and the protocol wherever a method name is accepted (calibrate, compare, recommend).
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>

#include <fmt/format.h>

#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "magbench/simulate/simulator.hpp"
#include "magbench/solvers/external.hpp"
#include "magbench/solvers/registry.hpp"
#include "test_support.hpp"

namespace magbench {
namespace {

using testing::read_text;
using testing::run_magbench;
using testing::ScratchDir;
using testing::shell_quoted;
using testing::write_text;
namespace fs = std::filesystem;

const std::string kExample = std::string(MAGBENCH_SOURCE_DIR) + "/examples/external_solver/ellipsoid_fit.py";

// An executable /bin/sh script in the scratch folder; its path.
std::string script(const ScratchDir& dir, const std::string& name, const std::string& body) {
  const fs::path path = dir / name;
  write_text(path, "#!/bin/sh\n" + body + "\n");
  fs::permissions(path, fs::perms::owner_all);
  return path.string();
}

Recording tumble(int samples, unsigned seed = 3) {
  const nlohmann::json scenario = {
      {"field", {{"magnitude", 50.0}, {"inclination_deg", 60.0}}},
      {"sensor", {{"scale_factors", {1.08, 0.95, 1.03}}, {"hard_iron", {12.0, -8.0, 20.0}}}},
      {"noise", {{"sigma", 0.05}}},
      {"sampling", {{"pattern", "uniform"}, {"samples", samples}}},
      {"seed", seed}};
  return simulate(scenario_from_json(scenario, "test"));
}

constexpr const char* kIdentityAnswer =
    R"({"offset": [1, 2, 3], "matrix": [[2, 0, 0], [0, 2, 0], [0, 0, 2]], "iterations": 7})";

SolverSummary<3> solve_with(const std::string& program, const Samples<3>& samples,
                            std::vector<std::string> options = {}) {
  SolverOptions solver_options;
  solver_options.method_options = std::move(options);
  return find_solver(std::string(kExternalPrefix) + program).solve(samples, solver_options);
}

TEST(External, GivesTheSamplesAsCsvAndTheFieldAndReadsTheCalibration) {
  const ScratchDir dir;
  const std::string program =
      script(dir, "fixed.sh",
             "cat > \"$(dirname \"$0\")/input.csv\"; echo \"$@\" > \"$(dirname \"$0\")/args.txt\"; "
             "echo '" +
                 std::string(kIdentityAnswer) + "'");
  const Recording rec = tumble(200);
  SolverOptions options;
  options.field_norm = 50.0;
  const Solver& solver = find_solver("external:" + program);
  EXPECT_TRUE(runs_external_process(solver));
  EXPECT_FALSE(runs_external_process(find_solver("als")));
  EXPECT_EQ(solver.name(), "external:" + program);
  EXPECT_EQ(&solver, &find_solver("external:" + program));  // one per path, kept by the registry
  const SolverSummary<3> s = solver.solve(rec.raw, options);
  ASSERT_TRUE(s.converged()) << s.BriefReport();

  EXPECT_EQ(read_text(dir / "args.txt"), "--field 50\n");
  std::istringstream csv(read_text(dir / "input.csv"));
  std::string line;
  std::getline(csv, line);
  EXPECT_EQ(line, "x,y,z");
  int row = 0;
  while (std::getline(csv, line)) {
    double x = 0, y = 0, z = 0;
    char c1 = 0, c2 = 0;
    std::istringstream(line) >> x >> c1 >> y >> c2 >> z;
    ASSERT_LT(row, rec.raw.cols());
    EXPECT_EQ(x, rec.raw(0, row));  // the same bits: written to round-trip
    EXPECT_EQ(y, rec.raw(1, row));
    EXPECT_EQ(z, rec.raw(2, row));
    ++row;
  }
  EXPECT_EQ(row, rec.raw.cols());

  EXPECT_EQ(s.calibration.offset, Vector3(1, 2, 3));
  EXPECT_EQ(s.iterations, 7);
  // No "field" in the answer: the mean |W (raw - o)|, then W scaled to the reference field like any solver's.
  const double mean = (2.0 * (rec.raw.colwise() - Vector3(1, 2, 3))).colwise().norm().mean();
  EXPECT_NEAR(s.calibration.compensation_matrix(0, 0), 2.0 * 50.0 / mean, 1e-12);
  EXPECT_NEAR(s.calibration.compensation_matrix(0, 1), 0.0, 1e-15);
  EXPECT_DOUBLE_EQ(s.calibration.field_norm, 50.0);
  bool has_time = false;
  for (const auto& [key, value] : s.diagnostics) has_time = has_time || (key == "process_wall_time_s" && value > 0.0);
  EXPECT_TRUE(has_time);
}

TEST(External, PlanarGetsTwoColumnsAndTheFlag) {
  const ScratchDir dir;
  const std::string program =
      script(dir, "planar.sh",
             "head -n 1 > \"$(dirname \"$0\")/header.txt\"; cat > /dev/null; echo \"$@\" > "
             "\"$(dirname \"$0\")/args.txt\"; echo '{\"offset\": [4, 5], \"matrix\": [[1, 0], [0, 1]], \"field\": 9}'");
  const Recording rec = tumble(100);
  const Samples<2> horizontal = rec.raw.topRows<2>();
  const SolverSummary<2> s = find_solver("external:" + program).solve(horizontal, SolverOptions{});
  ASSERT_TRUE(s.converged()) << s.BriefReport();
  EXPECT_EQ(read_text(dir / "header.txt"), "x,y\n");
  EXPECT_EQ(read_text(dir / "args.txt"), "--planar\n");
  EXPECT_EQ(s.calibration.offset, Vector<2>(4, 5));
  // Unit determinant without a reference field: the identity stays, its field the program's.
  EXPECT_NEAR(s.calibration.compensation_matrix(1, 1), 1.0, 1e-15);
  EXPECT_DOUBLE_EQ(s.calibration.field_norm, 9.0);
}

// Every malformed answer is the solver's failure, with the reason and the program's stderr.
TEST(External, RefusesMalformedAnswersNamingTheProblem) {
  const ScratchDir dir;
  const Recording rec = tumble(100);
  const struct {
    const char* answer;
    const char* expected;
  } cases[] = {
      {"hello", "no usable calibration"},
      {R"({"offset": [NaN, 0, 0], "matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]})", "no usable calibration"},
      {R"({"offset": [0, 0, 0], "matrix": [[1e400, 0, 0], [0, 1, 0], [0, 0, 1]]})", "no usable calibration"},
      {R"({"offset": [0, 0, 0], "matrix": [[null, 0, 0], [0, 1, 0], [0, 0, 1]]})",
       "entry 1 of \"matrix\" row 1 is null"},
      {R"({"offset": [0, 0, 0], "matrix": [[1, 0], [0, 1]]})", "\"matrix\" must be 3 rows"},
      {R"({"offset": [0, 0], "matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]})", "\"offset\" must be a list of 3"},
      {R"({"matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]})", "\"offset\" is missing"},
      {R"({"offset": [0, 0, 0], "matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 0]]})", "singular"},
      {R"({"offset": [0, 0, 0], "matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "field": -1})",
       "\"field\" must be positive"},
      {R"([1, 2, 3])", "expected a JSON object"},
      {R"({"offset": [0, 0, 0], "matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]} {})", "no usable calibration"},
  };
  int k = 0;
  for (const auto& c : cases) {
    const std::string program = script(dir, "answer" + std::to_string(k++) + ".sh",
                                       std::string("cat > /dev/null; echo 'a warning' >&2; echo '") + c.answer + "'");
    const SolverSummary<3> s = solve_with(program, rec.raw);
    EXPECT_EQ(s.status, SolverStatus::kNumericalFailure) << c.answer;
    EXPECT_NE(s.message.find(c.expected), std::string::npos) << c.answer << " -> " << s.message;
    EXPECT_NE(s.message.find("a warning"), std::string::npos) << s.message;
  }
  const std::string unconverged =
      script(dir, "unconverged.sh",
             std::string("cat > /dev/null; echo '") +
                 R"({"offset": [0, 0, 0], "matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "converged": false})" + "'");
  EXPECT_EQ(solve_with(unconverged, rec.raw).status, SolverStatus::kNoConvergence);
}

TEST(External, ExitStatusAndSignalAreFailuresWithTheProgramsStderr) {
  const ScratchDir dir;
  const Recording rec = tumble(100);
  const SolverSummary<3> exited =
      solve_with(script(dir, "exit3.sh", "cat > /dev/null; echo 'Traceback: no numpy' >&2; exit 3"), rec.raw);
  EXPECT_EQ(exited.status, SolverStatus::kNumericalFailure);
  EXPECT_NE(exited.message.find("exited with status 3"), std::string::npos) << exited.message;
  EXPECT_NE(exited.message.find("Traceback: no numpy"), std::string::npos) << exited.message;
  const SolverSummary<3> killed = solve_with(script(dir, "kill.sh", "kill -9 $$"), rec.raw);
  EXPECT_EQ(killed.status, SolverStatus::kNumericalFailure);
  EXPECT_NE(killed.message.find("killed by signal 9"), std::string::npos) << killed.message;
}

// At the limit the program and what it started are killed and reaped: the solve returns soon after it,
// and this process has no child left, zombie or not.
TEST(External, TimeoutKillsAndReapsTheProgram) {
  const ScratchDir dir;
  const Recording rec = tumble(100);
  const std::string program = script(dir, "slow.sh", "sleep 30 & echo $! > \"$(dirname \"$0\")/child.pid\"; wait");
  const auto start = std::chrono::steady_clock::now();
  const SolverSummary<3> s = solve_with(program, rec.raw, {"timeout_s=0.3"});
  const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_EQ(s.status, SolverStatus::kNumericalFailure);
  EXPECT_NE(s.message.find("timeout_s = 0.3 s"), std::string::npos) << s.message;
  EXPECT_GE(elapsed, 0.3);
  EXPECT_LT(elapsed, 3.0);
  int status = 0;
  errno = 0;
  EXPECT_EQ(::waitpid(-1, &status, WNOHANG), -1);
  EXPECT_EQ(errno, ECHILD);
  // The `sleep` it started went with it (its process group was killed); init reaps it.
  const pid_t grandchild = std::atoi(read_text(dir / "child.pid").c_str());
  ASSERT_GT(grandchild, 0);
  bool gone = false;
  for (int i = 0; i < 200 && !gone; ++i) {
    const std::string stat = read_text("/proc/" + std::to_string(grandchild) + "/stat");
    gone = ::kill(grandchild, 0) != 0 || stat.find(") Z") != std::string::npos;
    if (!gone) ::usleep(10000);
  }
  EXPECT_TRUE(gone) << "pid " << grandchild << " still runs";
}

// A program may answer without reading its input; the data (several pipe buffers) must not block or kill us.
TEST(External, ProgramThatIgnoresItsInputStillAnswers) {
  const ScratchDir dir;
  const Recording rec = tumble(20000);
  const SolverSummary<3> s =
      solve_with(script(dir, "ignores.sh", std::string("echo '") + kIdentityAnswer + "'"), rec.raw);
  EXPECT_TRUE(s.converged()) << s.BriefReport();
}

TEST(External, NamesThatCannotRunAreRefused) {
  const ScratchDir dir;
  EXPECT_THROW(find_solver("external:"), InputError);
  EXPECT_THROW(find_solver("external:" + (dir / "missing.py").string()), InputError);
  write_text(dir / "plain.txt", "x");
  EXPECT_THROW(find_solver("external:" + (dir / "plain.txt").string()), InputError);
  EXPECT_THROW(find_solver("external:" + dir.path().string()), InputError);
  EXPECT_EQ(resolve_external_method("external:./mine.py", "bench/x"), "external:bench/x/mine.py");
  EXPECT_EQ(resolve_external_method("external:/opt/mine", "bench/x"), "external:/opt/mine");
  EXPECT_EQ(resolve_external_method("als", "bench/x"), "als");
}

TEST(CliExternal, CalibrateRunsTheExampleAndReportsItsTimeApart) {
  const ScratchDir dir;
  const Recording rec = tumble(500);
  std::string csv = "x,y,z\n";
  for (Eigen::Index i = 0; i < rec.raw.cols(); ++i)
    csv += fmt::format("{},{},{}\n", rec.raw(0, i), rec.raw(1, i), rec.raw(2, i));
  write_text(dir / "rec.csv", csv);
  const auto run = run_magbench(dir, "calibrate --method external:" + shell_quoted(kExample) + " --field 50 --timing " +
                                         shell_quoted(dir / "rec.csv"));
  ASSERT_EQ(run.exit_code, 0) << run.err;
  const nlohmann::json out = nlohmann::json::parse(run.out);
  EXPECT_EQ(out["method"], "external:" + kExample);
  EXPECT_EQ(out["timing"], "external_process");
  EXPECT_GT(out["wall_time_s"].get<double>(), 0.0);
  // The example is the ellipsoid fit of magbench's default variant: the same answer as the in-process one.
  SolverOptions options;
  options.field_norm = 50.0;
  const SolverSummary<3> in_process = find_solver("ellipsoid").solve(rec.raw, options);
  ASSERT_TRUE(in_process.converged());
  for (int j = 0; j < 3; ++j) EXPECT_NEAR(out["offset"][j].get<double>(), in_process.calibration.offset(j), 1e-9);
  const auto timed = run_magbench(dir, "calibrate --method sphere --timing " + shell_quoted(dir / "rec.csv"));
  ASSERT_EQ(timed.exit_code, 0) << timed.err;
  EXPECT_EQ(nlohmann::json::parse(timed.out)["timing"], "in_process");
}

TEST(CliExternal, FailuresExitOneWithTheProgramsStderrAndMissingProgramsTwo) {
  const ScratchDir dir;
  write_text(dir / "rec.csv",
             "x,y,z\n1,0,0\n0,1,0\n0,0,1\n-1,0,0\n0,-1,0\n0,0,-1\n0.6,0.8,0\n0,0.6,0.8\n0.8,0,0.6\n-0.6,-0.8,0\n");
  const std::string failing =
      script(dir, "fails.sh", "cat > /dev/null; echo 'my solver: singular normal matrix' >&2; exit 2");
  const auto failed =
      run_magbench(dir, "calibrate --method external:" + shell_quoted(failing) + " " + shell_quoted(dir / "rec.csv"));
  EXPECT_EQ(failed.exit_code, 1);
  EXPECT_EQ(failed.out, "");
  EXPECT_NE(failed.err.find("my solver: singular normal matrix"), std::string::npos) << failed.err;
  const std::string slow = script(dir, "slow.sh", "sleep 30");
  const auto timed_out = run_magbench(dir, "calibrate --method external:" + shell_quoted(slow) +
                                               " --opt timeout_s=0.2 " + shell_quoted(dir / "rec.csv"));
  EXPECT_EQ(timed_out.exit_code, 1);
  EXPECT_NE(timed_out.err.find("killed"), std::string::npos) << timed_out.err;
  const auto missing = run_magbench(
      dir, "calibrate --method external:" + shell_quoted(dir / "nope.py") + " " + shell_quoted(dir / "rec.csv"));
  EXPECT_EQ(missing.exit_code, 2);
  EXPECT_EQ(missing.out, "");
  EXPECT_NE(missing.err.find("nope.py': no such file"), std::string::npos) << missing.err;
  const auto methods = run_magbench(dir, "methods --verbose");
  EXPECT_NE(methods.out.find("external:PATH"), std::string::npos);
  EXPECT_NE(methods.out.find("--opt timeout_s=60"), std::string::npos);
}

// The example through compare, named relative to the experiment's file: the same figures as the in-process
// ellipsoid, and its time marked as an external process's.
TEST(CliExternal, CompareRanksTheExampleBesideTheInProcessSolvers) {
  const ScratchDir dir;
  fs::create_directories(dir / "exp" / "solvers");
  fs::copy_file(kExample, dir / "exp" / "solvers" / "mine.py");
  const nlohmann::json experiment = {
      {"description", "an external solver beside the in-process one it reimplements"},
      {"scenario",
       {{"field", {{"magnitude", 50.0}}},
        {"sensor", {{"hard_iron", {12.0, -8.0, 20.0}}, {"scale_factors", {1.1, 0.9, 1.0}}}},
        {"noise", {{"sigma", 0.05}}},
        {"sampling", {{"samples", 300}}}}},
      {"solvers", {{{"method", "ellipsoid"}}, {{"method", "external:solvers/mine.py"}, {"label", "mine"}}}},
      {"trials", 2}};
  write_text(dir / "exp" / "e.json", experiment.dump());
  const auto run =
      run_magbench(dir, "compare " + shell_quoted(dir / "exp" / "e.json") + " -o " + shell_quoted(dir / "out"));
  ASSERT_EQ(run.exit_code, 0) << run.err;
  std::istringstream results(read_text(dir / "out" / "results.csv"));
  std::string header, ellipsoid, mine;
  std::getline(results, header);
  std::getline(results, ellipsoid);
  std::getline(results, mine);
  EXPECT_EQ(header.substr(0, 31), "solver,trials,failures,median_i");
  ASSERT_EQ(mine.substr(0, 7), "mine,2,");
  // Same numbers to the 6 digits results.csv keeps.
  EXPECT_EQ(mine.substr(4), ellipsoid.substr(9));
  const std::string times = read_text(dir / "out" / "time.csv");
  EXPECT_NE(times.find("solver,median_time_s,timing\n"), std::string::npos) << times;
  EXPECT_NE(times.find("ellipsoid,"), std::string::npos);
  EXPECT_NE(times.find(",in_process\n"), std::string::npos) << times;
  EXPECT_NE(times.find(",external_process\n"), std::string::npos) << times;

  // A program the experiment names that is not there: refused naming the experiment.
  nlohmann::json broken = experiment;
  broken["solvers"][1]["method"] = "external:solvers/absent.py";
  write_text(dir / "exp" / "broken.json", broken.dump());
  const auto refused = run_magbench(dir, "compare " + shell_quoted(dir / "exp" / "broken.json"));
  EXPECT_EQ(refused.exit_code, 2);
  EXPECT_NE(refused.err.find("broken.json"), std::string::npos) << refused.err;
  EXPECT_NE(refused.err.find("absent.py"), std::string::npos) << refused.err;
}

TEST(CliExternal, RecommendAlsoRanksAnExternalProgram) {
  const ScratchDir dir;
  const Recording rec = tumble(400);
  std::string csv = "x,y,z\n";
  for (Eigen::Index i = 0; i < rec.raw.cols(); ++i)
    csv += fmt::format("{},{},{}\n", rec.raw(0, i), rec.raw(1, i), rec.raw(2, i));
  write_text(dir / "rec.csv", csv);
  const auto run =
      run_magbench(dir, "recommend --json --trials 2 --field 50 --also external:" + shell_quoted(kExample) + " " +
                            shell_quoted(dir / "rec.csv"));
  ASSERT_EQ(run.exit_code, 0) << run.err;
  const nlohmann::json out = nlohmann::json::parse(run.out);
  bool found = false;
  for (const auto& row : out["ranked"]) {
    if (row["method"] != "external:" + kExample) {
      EXPECT_EQ(row["timing"], "in_process");
      continue;
    }
    found = true;
    EXPECT_TRUE(row["converged"].get<bool>()) << row.dump();
    EXPECT_EQ(row["timing"], "external_process");
    EXPECT_EQ(row["simulated_failures"], 0);
  }
  EXPECT_TRUE(found) << run.out;
  const auto missing = run_magbench(dir, "recommend --also external:./absent " + shell_quoted(dir / "rec.csv"));
  EXPECT_EQ(missing.exit_code, 2);
  EXPECT_EQ(missing.out, "");
}

}  // namespace
}  // namespace magbench
