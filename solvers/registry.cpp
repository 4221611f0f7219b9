#include "magbench/solvers/registry.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <map>
#include <mutex>
#include <stdexcept>

#include "magbench/solvers/als.hpp"
#include "magbench/solvers/ardupilot.hpp"
#include "magbench/solvers/ellipsoid.hpp"
#include "magbench/solvers/external.hpp"
#include "magbench/solvers/iterative.hpp"
#include "magbench/solvers/merayo.hpp"
#include "magbench/solvers/ml.hpp"
#include "magbench/solvers/motioncal.hpp"
#include "magbench/solvers/nonlinear.hpp"
#include "magbench/solvers/px4.hpp"
#include "magbench/solvers/robust.hpp"
#include "magbench/solvers/sphere.hpp"
#include "magbench/solvers/twostep.hpp"

namespace magbench {

namespace {

std::vector<std::unique_ptr<const Solver>>& registry() {
  static std::vector<std::unique_ptr<const Solver>> solvers = [] {
    std::vector<std::unique_ptr<const Solver>> list;
    list.push_back(std::make_unique<SphereSolver>());
    list.push_back(std::make_unique<IterativeSolver>());
    list.push_back(std::make_unique<MerayoSolver>());
    list.push_back(std::make_unique<EllipsoidSolver>());
    list.push_back(std::make_unique<AlsSolver>());
    list.push_back(std::make_unique<TwoStepSolver>());
    // The refinements start from the registry's solvers, read when they are asked (solvers/refinement.hpp).
    list.push_back(std::make_unique<NonlinearLeastSquaresSolver>(registered_solvers));
    list.push_back(std::make_unique<MaximumLikelihoodSolver>(registered_solvers));
    // Rejection around a repeated fit, then a refinement of the kept samples: both among the registry's solvers.
    list.push_back(std::make_unique<RobustSolver>(registered_solvers));
    list.push_back(std::make_unique<ArduPilotSolver>());
    list.push_back(std::make_unique<Px4Solver>());
    list.push_back(std::make_unique<MotionCalSolver>());
    return list;
  }();
  return solvers;
}

// The external solvers made so far, one per program path; find_solver may be called from several threads.
std::mutex external_mutex;
std::map<std::string, std::unique_ptr<const ExternalSolver>>& external_solvers() {
  static std::map<std::string, std::unique_ptr<const ExternalSolver>> solvers;
  return solvers;
}

}  // namespace

const std::vector<std::unique_ptr<const Solver>>& registered_solvers() { return registry(); }

const Solver& find_solver(const std::string& name) {
  if (is_external_method(name)) {
    const std::string program = name.substr(std::string(kExternalPrefix).size());
    const std::lock_guard<std::mutex> lock(external_mutex);
    auto& solvers = external_solvers();
    if (const auto it = solvers.find(program); it != solvers.end()) return *it->second;
    auto made = std::make_unique<const ExternalSolver>(program);  // throws InputError for a path it cannot run
    return *solvers.emplace(program, std::move(made)).first->second;
  }
  std::vector<std::string> names;
  for (const auto& solver : registered_solvers()) {
    if (solver->name() == name) return *solver;
    names.push_back(solver->name());
  }
  throw InputError(
      fmt::format("no method named '{}'; registered methods: {} (or external:PATH, a program of your own: "
                  "`magbench methods --verbose`)",
                  name, fmt::join(names, ", ")));
}

void register_solver(std::unique_ptr<const Solver> solver) {
  static std::mutex mutex;  // registrations from several threads do not corrupt the list (readers: see the header)
  if (!solver) throw std::invalid_argument("register_solver: a null solver");
  const std::string name = solver->name();
  if (name.empty() || name.find_first_of(" \t\n\r,\"") != std::string::npos) {
    throw std::invalid_argument(
        fmt::format("register_solver: the name '{}' must be non-empty, without blank space, "
                    "commas or quotes (it names a column of the results)",
                    name));
  }
  if (is_external_method(name)) {
    throw std::invalid_argument(
        fmt::format("register_solver: '{}': names beginning with {} are external programs", name, kExternalPrefix));
  }
  const std::lock_guard<std::mutex> lock(mutex);
  auto& solvers = registry();
  for (const auto& s : solvers) {
    if (s->name() == name)
      throw std::invalid_argument(fmt::format("register_solver: a solver named '{}' is already registered", name));
  }
  solvers.push_back(std::move(solver));
}

}  // namespace magbench
