// The reference kernel that solver times are measured in (`magbench check`'s time ratios, the benchmarks'
// kernel/moments/<N>): one pass accumulating the 35 moments of degree <= 4 of the samples in normalised
// coordinates, the pass every one-pass solver makes (solvers/quadric.hpp keeps how).
#pragma once

#include "magbench/models/types.hpp"

namespace magbench {

class MomentKernel {
 public:
  // Finds the centre and scale of the normalised coordinates once (not part of the timed pass). The samples
  // must outlive the kernel.
  explicit MomentKernel(const Samples<3>& samples);
  // One pass over the samples; returns the count of samples accumulated, for the caller to use so that no
  // compiler drops the pass.
  double run() const;

 private:
  const Samples<3>& samples_;
  Vector3 centre_ = Vector3::Zero();
  double scale_ = 1.0;
};

}  // namespace magbench
