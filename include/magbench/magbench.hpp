// MagBench's public C++ API in one include (docs/api.md): every installed header, and nothing else is
// installed. Link MagBench::magbench after find_package(MagBench).
//
//   #include "magbench/magbench.hpp"
//   const magbench::SolverSummary<3> summary = magbench::find_solver("als").solve(samples, magbench::SolverOptions{});
//   std::cout << summary.FullReport();
#pragma once

// The calibration, its conventions and its scores.
#include "magbench/models/body_frame.hpp"
#include "magbench/models/calibration.hpp"
#include "magbench/models/cramer_rao.hpp"
#include "magbench/models/error_model.hpp"
#include "magbench/models/metrics.hpp"
#include "magbench/models/types.hpp"
#include "magbench/models/units.hpp"
#include "magbench/models/wmm.hpp"
#include "magbench/models/instrument_parameters.hpp"
#include "magbench/models/sphere_regions.hpp"
#include "magbench/models/statistics.hpp"
// Simulated recordings.
#include "magbench/simulate/scenario.hpp"
#include "magbench/simulate/simulator.hpp"
// The solvers: the interface, its options, the registry, online calibration.
#include "magbench/solvers/options.hpp"
#include "magbench/solvers/quadric.hpp"
#include "magbench/solvers/registry.hpp"
#include "magbench/solvers/solver.hpp"
#include "magbench/solvers/streaming.hpp"
#include "magbench/solvers/moment_kernel.hpp"
// Each solver's typed options (docs/options.md): IterativeOptions, AlsOptions, CeresOptions, EmbeddedOptions, ...
#include "magbench/solvers/als.hpp"
#include "magbench/solvers/ardupilot.hpp"
#include "magbench/solvers/ardupilot_fit.hpp"
#include "magbench/solvers/buffer.hpp"
#include "magbench/solvers/ellipsoid.hpp"
#include "magbench/solvers/external.hpp"
#include "magbench/solvers/iterative.hpp"
#include "magbench/solvers/ml.hpp"
#include "magbench/solvers/motioncal.hpp"
#include "magbench/solvers/motioncal_magcal.hpp"
#include "magbench/solvers/nonlinear.hpp"
#include "magbench/solvers/px4.hpp"
#include "magbench/solvers/refinement.hpp"
#include "magbench/solvers/robust.hpp"
#include "magbench/solvers/twostep.hpp"
// Reading recordings and calibration, truth and metrics JSON.
#include "magbench/io/csv.hpp"
#include "magbench/io/json_document.hpp"
#include "magbench/io/json_io.hpp"
// The magnetometer aligned to an accelerometer.
#include "magbench/alignment/estimator.hpp"
// Firmware formats, acceptance gates, mount orientations.
#include "magbench/firmware/exports.hpp"
#include "magbench/firmware/gates.hpp"
#include "magbench/firmware/orientation.hpp"
// Is a recording good enough, and which solver for it.
#include "magbench/quality/inspect.hpp"
#include "magbench/quality/planarity.hpp"
#include "magbench/quality/recommend.hpp"
// Solvers compared on simulated and real recordings.
#include "magbench/compare/body_frame_trials.hpp"
#include "magbench/compare/experiment.hpp"
#include "magbench/compare/recordings.hpp"
