// PX4's magnetometer calibration, reimplemented from its sources (read, not copied) in its own single-
// precision arithmetic, on the given samples as PX4's collected set (no sample rejection): the Levenberg-
// Marquardt sphere fit, then the ellipsoid fit started from it (lm_mag_fit), the flow of mag_calibrate_all
// around them (initial values, when the ellipsoid is skipped, what happens when a fit fails, what is stored)
// and check_calibration_result. The mathematics and every PX4 quirk kept are in docs/firmware-px4.md.
//
// Sources (PX4/PX4-Autopilot, src/modules/commander/):
//   lm_fit.cpp  @15c4f0887da95b50c9b17e2a64dabe42dbd7a683 (stored at that commit; the same text as
//               f2bca92221301493e0b87b5aa50efca231b518b5, its last change, 2024-05-22)
//   lm_fit.hpp  @59e86c490d9cc4fd2ef368ccdac88994325bc4d3 (not stored at 15c4f08; its last change in the history read)
//   mag_calibration.cpp @e3fd50667d1b4cd272544258ec9952550f0b2236 (2025-02-11, the nearest version read:
//               mag_calibrate_all, check_calibration_result)
//   src/lib/matrix/matrix/SquareMatrix.hpp @5d2e7c8748c306b81bebf1092dfee41f4b6c6efc (inv(), the LU inverse
//               the fits call through I())
//   src/lib/sensor_calibration/Magnetometer.cpp/.hpp @e3fd50667d1b (set_offset/set_scale/set_offdiagonal,
//               Correct(): mag = scale * (raw - offset) in the sensor frame)
// Mathematics: docs/algorithms.md#px4, (A.44); the firmware's steps: docs/firmware-px4.md.
#pragma once

#include <array>
#include <string>

#include "magbench/solvers/solver.hpp"

namespace magbench {
namespace px4 {

// PX4's sphere_params (lm_fit.hpp), in gauss: the parameters lm_mag_fit reads and updates in place.
struct SphereParams {
  std::array<float, 3> offset{0.f, 0.f, 0.f};
  std::array<float, 3> diag{1.f, 1.f, 1.f};
  std::array<float, 3> offdiag{0.f, 0.f, 0.f};  // xy, xz, yz of the symmetric scale matrix
  float radius = 0.2f;
};

struct FitReport {
  bool ok = false;               // lm_mag_fit returned PX4_OK
  int iterations = 0;            // iterations run (at most 100)
  float fitness = 0.f;           // iteration_result::cost at the end: sqrt(sum of squared residuals) / N, gauss
  float gradient_damping = 0.f;  // lambda at the end
};

// lm_mag_fit(x, y, z, samples_collected, params, full_ellipsoid): up to 100 LM iterations; success once an
// iteration after the 10th succeeds with 0.2 < radius < 0.7 G and cost < 0.01 or lambda < 0.001. params
// hold the last accepted iterate whether or not it succeeds, as on the firmware. samples <= 65535 (PX4
// counts them in a uint16_t; more would never end there).
FitReport lm_mag_fit(const float x[], const float y[], const float z[], unsigned samples, SphereParams& params,
                     bool full_ellipsoid);

// check_calibration_result: ok, or PX4's reason for refusing. A large offset (|offset_i| > 1.3 G) is only a
// warning, returned in `warning` with ok = true.
struct CheckReport {
  bool ok = false;
  std::string reason;   // PX4's message when refused
  std::string warning;  // PX4's message for a large offset
};
CheckReport check_calibration_result(const SphereParams& params);

}  // namespace px4

// The options of `px4`, typed (docs/options.md): what PX4 reads besides the samples. Gauss, as the firmware.
struct Px4Options {
  // --opt initial_radius: the radius the sphere fit starts from, G (MAG_SPHERE_RADIUS_DEFAULT 0.2, or the
  // World Magnetic Model's field strength with a GPS fix).
  double initial_radius = 0.2;
  // --opt sides: CAL_MAG_SIDES' count. 6 stores offset, scales and off-diagonals; 3-5 fit the ellipsoid but
  // store the offset only; 1-2 fit the sphere only.
  int sides = 6;
  // --opt deadband: store a value only when it differs from the existing calibration (offset 0, identity)
  // by more than 0.005 G / 0.01 / 0.01, as Magnetometer::set_offset/set_scale/set_offdiagonal do.
  bool deadband = false;

  bool IsValid(std::string* why) const { return table().valid(*this, why); }
  static OptionTable<Px4Options> table();
  bool operator==(const Px4Options&) const = default;
};

class Px4Solver final : public Solver {
 public:
  std::string name() const override { return "px4"; }
  std::string description() const override {
    return "PX4's mag calibration (lm_fit sphere then ellipsoid LM in float, check_calibration_result), in gauss";
  }
  std::vector<FitKind> fit_kinds() const override { return {FitKind::kFull}; }
  std::vector<OptionSpec> option_specs() const override { return Px4Options::table().specs(); }
  bool reads_samples_once() const override { return false; }
  const char* working_units() const override { return "G"; }
  // Counted from the firmware's own declarations in solvers/working_memory.cpp (docs/embedded.md).
  std::optional<WorkingMemory> working_memory(int buffer_samples, Precision precision) const override;
  std::string float_precision_scope() const override;

 protected:
  SolverSummary<3> solve_spatial(const SolverInput<3>& input) const override;
};

}  // namespace magbench
