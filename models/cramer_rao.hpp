// The Cramer-Rao lower bound for the 9 identifiable calibration parameters (ALGORITHMS.md section 8.1):
// W upper triangular (6) and the offset (3), with the true directions as nuisance parameters eliminated
// by their Schur complement, for Gaussian noise of standard deviation sigma per axis in the sensor frame.
#pragma once

#include "models/calibration.hpp"

namespace magbench {

struct CramerRaoBound {
  Eigen::Matrix<double, 9, 9> covariance = Eigen::Matrix<double, 9, 9>::Zero();  // W11 W12 W13 W22 W23 W33 o1 o2 o3
  double offset_rms = 0.0;     // sqrt(E |o_est - o|^2), raw units
  double shape_rms = 0.0;      // sqrt(E |M_est - M|_F^2) / |M|_F, M = W^T W at unit determinant
  double magnitude_rms = 0.0;  // RMS corrected-magnitude error on uniform test directions, field units
  bool valid = false;          // false when the Fisher information is singular (e.g. planar data)
};

// `truth` maps the noise-free samples onto the sphere of radius truth.field_norm; `noise_free` are the
// samples the calibration is made from (their directions are what the bound depends on).
// The Fisher information of those 9 parameters (same order as CramerRaoBound::covariance).
Eigen::Matrix<double, 9, 9> fisher_information(const Calibration<3>& truth, const Samples<3>& noise_free, double sigma);

CramerRaoBound cramer_rao_bound(const Calibration<3>& truth, const Samples<3>& noise_free, double sigma);

}  // namespace magbench
