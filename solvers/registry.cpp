#include "solvers/registry.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "solvers/sphere.hpp"

namespace magbench {

const std::vector<std::unique_ptr<const Solver>>& registered_solvers() {
  static const std::vector<std::unique_ptr<const Solver>> solvers = [] {
    std::vector<std::unique_ptr<const Solver>> list;
    list.push_back(std::make_unique<SphereSolver>());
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
