// The one list of solvers. The command-line program, the tests and the benches ask it; none of them
// names solvers itself.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "magbench/solvers/solver.hpp"

namespace magbench {

// Every registered solver, in a stable order (the order `magbench methods` prints): the built-in ones, then
// those added by register_solver in the order they were added.
const std::vector<std::unique_ptr<const Solver>>& registered_solvers();

// The solver of that name. "external:PATH" is a program run as a solver (solvers/external.hpp, made on first
// use and kept; it is not in registered_solvers(), so "solvers": "all" does not include it). Throws
// InputError listing the registered names when there is none, or naming what is wrong with PATH.
const Solver& find_solver(const std::string& name);

// Adds a solver of the user's own, from a program linked against the installed library
// (examples/register_solver/): from then on find_solver finds it by name, `"solvers": "all"` experiments,
// run_comparison (compare/experiment.hpp) and recommend_solver (quality/recommend.hpp) include it.
//  - Ownership: the registry owns the solver until the program exits; references that find_solver returns
//    stay valid that long (solvers are never removed or replaced).
//  - Names: unique. Throws std::invalid_argument, adding nothing, for a null solver, an empty name, a name
//    with blank space, a comma or a quote (it becomes a column of results.csv), one that begins with
//    "external:", or one already registered (the built-in ones included).
//  - Threads: registration is not synchronised with readers. Register every solver before any thread uses
//    the registry (at the start of main); after that, any number of threads may read it and solve at once.
//    Solvers must be stateless (Solver::solve is const and may run on several threads at the same time).
void register_solver(std::unique_ptr<const Solver> solver);

}  // namespace magbench
