// The one list of solvers. The command-line program, the tests and the benches ask it; none of them
// names solvers itself.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "solvers/solver.hpp"

namespace magbench {

// Every registered solver, in a stable order (the order `magbench methods` prints).
const std::vector<std::unique_ptr<const Solver>>& registered_solvers();

// The solver of that name. Throws InputError listing the registered names when there is none.
const Solver& find_solver(const std::string& name);

}  // namespace magbench
