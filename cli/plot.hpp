// `--plot PREFIX` of inspect and calibrate: the raw and corrected samples to PREFIX.csv, drawn by
// scripts/report.py into PREFIX.png and PREFIX.svg. The script runs without a shell (an argument vector), so a
// prefix is only ever a file name.
#pragma once

#include <Eigen/Core>
#include <stdexcept>
#include <string>
#include <vector>

#include "magbench/io/atomic_file.hpp"

namespace magbench::cli {

// The plotting script or its interpreter is missing or failed: the installation, not the input (exit 4).
class ToolError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The files --plot writes: PREFIX.csv, PREFIX.png, PREFIX.svg.
std::vector<std::string> plot_outputs(const std::string& prefix);

// report.py: in $MAGBENCH_SCRIPTS when set; else beside the program, <dir of the executable>/../share/magbench
// (installed: bin/magbench) or <dir of the executable>/share/magbench (the build tree). Throws ToolError
// naming the places looked in.
std::string find_plot_script();

// Adds the plot's files to `outputs` (the CSV: raw columns, then the corrected ones prefixed with c), to be
// drawn by draw_plot once `outputs` is prepared.
void add_plot(OutputSet& outputs, const std::string& prefix, const Eigen::MatrixXd& raw,
              const Eigen::MatrixXd& corrected);

// Runs `python report.py MODE SAMPLES.csv OUT.png OUT.svg ARGS...` on the prepared temporaries of the plot's
// files (python: $MAGBENCH_PYTHON, default /usr/bin/python3) and waits for it; throws ToolError with the
// script's last line of output when it fails.
void draw_plot(const OutputSet& outputs, const std::string& script, const std::string& mode, const std::string& prefix,
               const std::vector<std::string>& args);

}  // namespace magbench::cli
