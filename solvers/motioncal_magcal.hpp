// MotionCal's magnetic calibration maths, reimplemented in its own single-precision arithmetic from
// PaulStoffregen/MotionCal @c24740cd8f8a2ccd5f8aa06be8965ff52b7ee920: magcal.c (MagCal_Run and the 4-, 7- and
// 10-element solvers, NXP/Freescale's code), matrix.c (the Jacobi eigensolver and Gauss-Jordan inverse) and the
// MagCalibration_t buffer of imuread.h. Every float operation follows the source's order and C's promotion rules
// (fabs returns double there), so that on the same machine the numbers are the firmware's to the bit.
// docs/firmware-motioncal.md describes the firmware step by step.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

namespace magbench::motioncal {

inline constexpr int kBufferSize = 650;             // MAGBUFFSIZE, imuread.h
inline constexpr int kMinimum4 = 40;                // MINMEASUREMENTS4CAL, magcal.c
inline constexpr int kMinimum7 = 100;               // MINMEASUREMENTS7CAL
inline constexpr int kMinimum10 = 150;              // MINMEASUREMENTS10CAL
inline constexpr int kRunEvery = 20;                // MagCal_Run: "if (++waitcount < 20) return 0"
inline constexpr float kMinimumFieldUt = 22.0F;     // MINBFITUT
inline constexpr float kMaximumFieldUt = 67.0F;     // MAXBFITUT
inline constexpr float kMicroteslaPerCount = 0.1F;  // FXOS8700_UTPERCOUNT (magcal.c), UT_PER_COUNT (imuread.h)

// MagCalibration_t (imuread.h) with the buffer's capacity a parameter (MAGBUFFSIZE in the firmware). The
// scratch matrices are kept because the solvers leave values in them that later steps read.
struct MagCalibration {
  explicit MagCalibration(int capacity);

  float V[3] = {};        // hard iron offset, uT
  float invW[3][3] = {};  // inverse soft iron matrix
  float B = 0.0F;         // geomagnetic field magnitude, uT
  float FourBsq = 0.0F;
  float FitError = 0.0F;     // percent
  float FitErrorAge = 0.0F;  // percent, grows by 2 % at every calibration run
  float trV[3] = {};         // trial values of the same
  float trinvW[3][3] = {};
  float trB = 0.0F;
  float trFitErrorpc = 0.0F;
  float A[3][3] = {};
  float invA[3][3] = {};
  float matA[10][10] = {};
  float matB[10][10] = {};
  float vecA[10] = {};
  float vecB[4] = {};
  std::int8_t ValidMagCal = 0;                      // 0, or the solver (4, 7, 10) of the accepted calibration
  std::vector<std::array<std::int16_t, 3>> BpFast;  // counts of 0.1 uT
  std::vector<std::int8_t> valid;                   // 1 = the slot holds a sample
  std::int16_t MagBufferCount = 0;

  int capacity() const { return static_cast<int>(valid.size()); }
  int count() const;  // valid slots
};

// raw_data_reset (rawdata.c): V = (0, 0, 80) uT, invW = I, B = 50 uT, FitError = FitErrorAge = 100 %.
void reset(MagCalibration& cal);

// The solver MagCal_Run picks for `count` samples: 0 (too few), 4, 7 or 10. `forced` 0 is MotionCal's own
// choice; 4, 7 or 10 forces that solver, which then still needs its own minimum count (40, 100, 150).
int choose_solver(int count, int forced);

struct RunOutcome {
  int solver = 0;         // the solver that ran, 0 if none
  bool accepted = false;  // its trial solution replaced the calibration
};

// MagCal_Run after its every-20th-sample gate: counts the valid slots, ages FitErrorAge, runs the chosen
// solver and applies the acceptance rules (magcal.c @c24740c).
RunOutcome run_calibration(MagCalibration& cal, int forced);

// The three solvers (trial values into tr*; MagBufferCount set). Public for the tests.
void update_calibration_4inv(MagCalibration& cal);
void update_calibration_7eig(MagCalibration& cal);
void update_calibration_10eig(MagCalibration& cal);

// apply_calibration (visualize.c): invW ((float)raw * 0.1 - V), in float.
std::array<float, 3> apply_calibration(const MagCalibration& cal, std::int16_t rawx, std::int16_t rawy,
                                       std::int16_t rawz);

// eigencompute (matrix.c): cyclic Jacobi on the top-left n x n of A (changed), unsorted eigenvalues and
// eigenvectors (columns). Public for the tests.
void eigencompute(float A[][10], float eigval[], float eigvec[][10], int n);

}  // namespace magbench::motioncal
