// `motioncal`: PJRC MotionCal's magnetic calibration
// (PaulStoffregen/MotionCal @c24740cd8f8a2ccd5f8aa06be8965ff52b7ee920) as the GUI runs it on a stream: each reading
// converted to int16 counts of 0.1 uT, put in the 650-slot buffer
// (rawdata.c add_magcal_data; once full, choose_discard_magcal picks the slot to overwrite), and every 20th
// reading MagCal_Run fits the 4-, 7- or 10-element model chosen by the buffer's count and keeps the trial only
// if its fit-error rules accept it (magcal.c). The maths is solvers/motioncal_magcal.hpp; the firmware, and
// what is reproduced exactly and what is modelled, are in docs/firmware-motioncal.md.
// Mathematics: docs/algorithms.md#motioncal, (A.45); the firmware's steps: docs/firmware-motioncal.md.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "magbench/solvers/motioncal_magcal.hpp"
#include "magbench/solvers/solver.hpp"

namespace magbench {

namespace motioncal {

// How a reading in uT becomes MotionCal's int16 count of 0.1 uT. MotionCal itself only parses the integers
// of a "Raw:" line (serialdata.c ascii_parse); the sender converts: the Adafruit/PJRC sketches that feed it
// print int(m.magnetic.x*10), float times 10 truncated toward zero (kTruncate). ascii_parse's range check
// (`ascii_num < -32768 && ascii_num > 32767`) can never be true, so the int is stored into an int16_t modulo
// 2^16: a reading beyond +-3276.8 uT wraps, as in the GUI (the solver reports how many did).
enum class CountRounding { kTruncate, kNearest };
std::int16_t to_counts(double microtesla, CountRounding rounding, bool* wrapped = nullptr);

// glibc's random() from its default seed (srandom(1); MotionCal never seeds it): the additive feedback
// generator r[i] = r[i-3] + r[i-31], output r >> 1, as the Linux build of MotionCal draws in
// choose_discard_magcal. (The Windows build maps random() to rand(), another sequence.)
class GlibcRandom {
 public:
  GlibcRandom();
  std::int32_t next();

 private:
  std::uint32_t state_[34];
  int index_ = 0;
};

// quality_surface_gap_error (quality.c) of the buffer as display_callback (visualize.c) draws it: each valid
// slot through apply_calibration into one of 100 equal-area sphere regions; 1 per empty region, 0.2 per region
// with one point, 0.01 with two.
float surface_gap_error(const MagCalibration& cal);

struct StreamOptions {
  int capacity = kBufferSize;
  int forced_solver = 0;  // 0: MotionCal's choice by count; 4, 7 or 10 forced
  int display_every = 1;  // readings between two redraws of the GUI (the gap error is the last drawn)
  CountRounding rounding = CountRounding::kTruncate;
};

// The GUI's calibration state fed one reading at a time (rawdata.c raw_data, its calibration part).
class Stream {
 public:
  explicit Stream(const StreamOptions& options);
  // One reading, already in counts; `source` is its index in the input (for motioncal_buffer).
  void add(const std::int16_t counts[3], Eigen::Index source);

  const MagCalibration& calibration() const { return cal_; }
  const std::vector<Eigen::Index>& slot_sources() const { return sources_; }  // -1 for an empty slot
  int runs() const { return runs_; }                                          // MagCal_Run calls that ran a solver
  int accepted() const { return accepted_; }                                  // ... whose trial was accepted
  int last_solver() const { return last_solver_; }
  int replacements_worst_fit() const { return worst_fit_; }  // slots overwritten by the field-error rule
  int replacements_closest_pair() const { return closest_pair_; }
  int filled() const { return filled_; }                        // valid slots
  int accepted_count() const { return accepted_count_; }        // valid slots at the run that gave the calibration
  float last_trial_field() const { return last_trial_field_; }  // trB of the last run, uT

 private:
  int choose_discard();  // choose_discard_magcal (rawdata.c)
  int closest_pair_slot();
  void recount_regions();
  void build_row_minima();
  void rescan_row(int i);

  StreamOptions options_;
  MagCalibration cal_;
  std::vector<Eigen::Index> sources_;
  GlibcRandom random_;
  int waitcount_ = 0;    // MagCal_Run's static
  int runcount_ = 0;     // choose_discard_magcal's static
  float gaps_ = 100.0F;  // quality_surface_gap_error of the last redraw (100 before any)
  long readings_ = 0;
  int filled_ = 0;
  // The drawn buffer, kept up to date instead of redrawn: each slot's sphere region under the current
  // calibration and the regions' counts (quality.c spheredist), recounted when a calibration is accepted.
  std::vector<int> regions_;
  int spheredist_[100] = {};
  // Per slot i, the smallest squared distance to a slot j > i (once the buffer is full), so that the
  // closest-pair scan skips rows that cannot hold a new minimum.
  std::vector<std::uint64_t> row_minimum_;
  int runs_ = 0, accepted_ = 0, last_solver_ = 0, worst_fit_ = 0, closest_pair_ = 0, accepted_count_ = 0;
  float last_trial_field_ = 0.0F;
};

}  // namespace motioncal

// The indices (into `samples`) of the readings MotionCal's buffer holds after the whole stream has been fed in
// file order, in buffer slot order (the order magcal.c reads them; its first slot is the solvers' iOffset).
// The samples are taken in microtesla, as MotionCal reads them: convert first (models/units.hpp), since the
// replacement rule depends on absolute values (the field-error rule compares with B in uT, and the count
// conversion quantises at 0.1 uT). `capacity` generalises MAGBUFFSIZE (650), the rules unchanged; at most
// 32767 (the firmware's int16 count). Empty slots (fewer readings than slots) are not listed. Throws
// InputError for a capacity out of range or a non-finite sample.
std::vector<Eigen::Index> motioncal_buffer(const Samples<3>& samples, int capacity = motioncal::kBufferSize);

// The options of `motioncal`, typed (docs/options.md): what the sender and the GUI decide. Microtesla.
struct MotionCalOptions {
  enum class Counts { kTruncate, kNearest };

  // --opt counts: how a reading in uT becomes MotionCal's int16 count of 0.1 uT: truncate (the sender
  // sketches' int(uT * 10)) or nearest.
  Counts counts = Counts::kTruncate;
  // --opt display_every: readings between two redraws of the GUI; the buffer's replacement rule reads the
  // coverage (gap error) of the last redraw.
  int display_every = 1;

  bool IsValid(std::string* why) const { return table().valid(*this, why); }
  static OptionTable<MotionCalOptions> table();
  bool operator==(const MotionCalOptions&) const = default;
};

class MotionCalSolver final : public Solver {
 public:
  std::string name() const override { return "motioncal"; }
  std::string description() const override {
    return "firmware: PJRC MotionCal's 4/7/10-element magcal (NXP) on its 650-sample int16 buffer of 0.1 uT, fed in "
           "file order (single precision; needs --units)";
  }
  // Its own choice by count ends on the 10-element fit whenever the buffer reaches 150 samples: full first.
  // Without --fit MotionCal chooses (firmware word "choice": "automatic"); --fit forces one solver throughout.
  std::vector<FitKind> fit_kinds() const override { return {FitKind::kFull, FitKind::kDiagonal, FitKind::kOffsetOnly}; }
  std::vector<OptionSpec> option_specs() const override { return MotionCalOptions::table().specs(); }
  bool reads_samples_once() const override { return false; }
  const char* working_units() const override { return "uT"; }
  // Counted from the firmware's own declarations in solvers/working_memory.cpp (docs/embedded.md).
  std::optional<WorkingMemory> working_memory(int buffer_samples, Precision precision) const override;
  std::string float_precision_scope() const override;

 protected:
  SolverSummary<3> solve_spatial(const SolverInput<3>& input) const override;
};

}  // namespace magbench
