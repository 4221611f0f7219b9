#include "magbench/solvers/moment_kernel.hpp"

#include "magbench/solvers/quadric.hpp"

namespace magbench {

MomentKernel::MomentKernel(const Samples<3>& samples) : samples_(samples) {
  centre_and_scale<3>(samples_, centre_, scale_);
}

double MomentKernel::run() const { return accumulate_moments<3>(samples_, centre_, scale_).count; }

}  // namespace magbench
