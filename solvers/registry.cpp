#include "solvers/registry.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "solvers/als.hpp"
#include "solvers/ardupilot.hpp"
#include "solvers/ellipsoid.hpp"
#include "solvers/iterative.hpp"
#include "solvers/merayo.hpp"
#include "solvers/ml.hpp"
#include "solvers/motioncal.hpp"
#include "solvers/nonlinear.hpp"
#include "solvers/px4.hpp"
#include "solvers/sphere.hpp"
#include "solvers/twostep.hpp"

namespace magbench {

const std::vector<std::unique_ptr<const Solver>>& registered_solvers() {
  static const std::vector<std::unique_ptr<const Solver>> solvers = [] {
    std::vector<std::unique_ptr<const Solver>> list;
    list.push_back(std::make_unique<SphereSolver>());
    list.push_back(std::make_unique<IterativeSolver>());
    list.push_back(std::make_unique<MerayoSolver>());
    list.push_back(std::make_unique<EllipsoidSolver>());
    list.push_back(std::make_unique<AlsSolver>());
    list.push_back(std::make_unique<TwoStepSolver>());
    list.push_back(std::make_unique<NonlinearLeastSquaresSolver>());
    list.push_back(std::make_unique<MaximumLikelihoodSolver>());
    list.push_back(std::make_unique<ArduPilotSolver>());
    list.push_back(std::make_unique<Px4Solver>());
    list.push_back(std::make_unique<MotionCalSolver>());
    return list;
  }();
  return solvers;
}

const Solver& find_solver(const std::string& name) {
  std::vector<std::string> names;
  for (const auto& solver : registered_solvers()) {
    if (solver->name() == name) return *solver;
    names.push_back(solver->name());
  }
  throw InputError(fmt::format("no method named '{}'; registered methods: {}", name, fmt::join(names, ", ")));
}

}  // namespace magbench
