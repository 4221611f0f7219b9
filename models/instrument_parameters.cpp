#include "magbench/models/instrument_parameters.hpp"

#include <cmath>

#include "magbench/models/error_model.hpp"

namespace magbench {

template <int Dim>
ParameterVector<Dim> parameters_of(const Calibration<Dim>& calibration) {
  const Matrix<Dim> w = compensation_from_metric<Dim>(calibration.metric(), CanonicalForm::kUpperTriangular);
  Matrix<Dim> c = w.template triangularView<Eigen::Upper>().solve(Matrix<Dim>::Identity());
  c.template triangularView<Eigen::StrictlyLower>().setZero();
  ParameterVector<Dim> theta;
  if constexpr (Dim == 3) {
    const InstrumentParameters p = decompose_instrument(c);
    theta << p.scale_factors, p.alpha_rad, p.beta_rad, p.gamma_rad, calibration.offset;
  } else {
    theta << c.row(0).norm(), c(1, 1), std::atan2(c(0, 1), c(0, 0)), calibration.offset;
  }
  return theta;
}

template ParameterVector<2> parameters_of<2>(const Calibration<2>&);
template ParameterVector<3> parameters_of<3>(const Calibration<3>&);

}  // namespace magbench
