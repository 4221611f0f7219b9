// The Cramer-Rao lower bound for the 9 identifiable calibration parameters
// (docs/algorithms.md#cramer-rao-bound, (A.46)-(A.48)):
// W upper triangular (6) and the offset (3), with the true directions as nuisance parameters eliminated
// by their Schur complement, for Gaussian noise of standard deviation sigma per axis in the sensor frame.
#pragma once

#include "magbench/models/calibration.hpp"

namespace magbench {

struct CramerRaoBound {
  Eigen::Matrix<double, 9, 9> covariance = Eigen::Matrix<double, 9, 9>::Zero();  // W11 W12 W13 W22 W23 W33 o1 o2 o3
  double offset_rms = 0.0;                                                       // sqrt(E |o_est - o|^2), raw units
  double shape_rms = 0.0;      // sqrt(E |M_est - M|_F^2) / |M|_F, M = W^T W at unit determinant
  double magnitude_rms = 0.0;  // RMS corrected-magnitude error on uniform test directions, field units
  bool valid = false;          // false when the Fisher information is singular (e.g. planar data)
};

// `truth` maps the noise-free samples onto the sphere of radius truth.field_norm; `noise_free` are the
// samples the calibration is made from (their directions are what the bound depends on).
// The Fisher information of those 9 parameters (same order as CramerRaoBound::covariance).
Eigen::Matrix<double, 9, 9> fisher_information(const Calibration<3>& truth, const Samples<3>& noise_free, double sigma);

CramerRaoBound cramer_rao_bound(const Calibration<3>& truth, const Samples<3>& noise_free, double sigma);

// The bound for the magnetometer aligned to an accelerometer (docs/alignment.md section 6): parameters the
// body-frame W_b (9, row-major), the offset (3) and the dip (1), the field magnitude known; each sample's
// attitude (3) a nuisance eliminated by its Schur complement. Measurements: the raw magnetometer (noise
// sigma_mag per axis, raw units) and the accelerometer (sigma_accel per axis, in units of its magnitude).
struct AlignmentBound {
  Eigen::Matrix<double, 13, 13> covariance = Eigen::Matrix<double, 13, 13>::Zero();
  Matrix3 rotation_covariance = Matrix3::Zero();  // of phi, W_b -> exp([phi]x) W_b, rad^2
  double rotation_rms_deg = 0.0;                  // sqrt(E |phi|^2): the RMS angle of polar(W_est W_b^-1)
  double dip_sigma_deg = 0.0;
  bool valid = false;
};
// `truth`: the body-frame calibration W_b, o, |B|; `body_field`: the noise-free field in the body frame and
// `up`: the noise-free unit specific force (up) in the body frame, per sample; `inclination_deg` the dip.
AlignmentBound alignment_cramer_rao_bound(const Calibration<3>& truth, const Samples<3>& body_field,
                                          const Samples<3>& up, double inclination_deg, double sigma_mag,
                                          double sigma_accel);

}  // namespace magbench
