// The ml solver (solvers/ml.cpp): its two formulations reach the same optimum, and its description names
// the default one.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>

#include "magbench/solvers/refinement.hpp"
#include "magbench/solvers/registry.hpp"
#include "tests/solver_support.hpp"

namespace magbench {
namespace {

// Every parameter of the two agrees to a thousandth of its standard deviation: on a cap the cost is so flat
// along some directions that Ceres' relative cost tolerance stops both within 1e-8 of each other, not 1e-12.
template <int Dim>
void expect_same_optimum(const SolverSummary<Dim>& a, const SolverSummary<Dim>& b, const std::string& where) {
  ASSERT_TRUE(a.converged() && b.converged()) << where << ": " << a.BriefReport() << " / " << b.BriefReport();
  ASSERT_TRUE(a.uncertainty && b.uncertainty) << where;
  const ParameterVector<Dim> ta = parameters_of<Dim>(a.calibration), tb = parameters_of<Dim>(b.calibration);
  const ParameterUncertainty<Dim>& u = *b.uncertainty;
  ParameterVector<Dim> sd;
  sd << u.scale_factors, u.nonorthogonality_deg * (kPi / 180.0), u.offset;
  for (int k = 0; k < kInstrumentParameters<Dim>; ++k) {
    if (sd(k) == 0.0) {
      EXPECT_EQ(ta(k), tb(k)) << where << " parameter " << k << " is fixed";  // a diagonal fit's angles
      continue;
    }
    EXPECT_LT(std::abs(ta(k) - tb(k)), 1e-3 * sd(k)) << where << " parameter " << k;
    EXPECT_NEAR(a.uncertainty->offset.norm() / u.offset.norm(), 1.0, 1e-3) << where;
  }
}

TEST(Ml, ProjectionAndSchurFormulationsReachTheSameOptimum) {
  const Solver& ml = find_solver("ml");
  for (const json& sampling :
       {json{{"samples", 300}}, json{{"pattern", "cap"}, {"samples", 300}, {"cap_half_angle_deg", 60.0}}}) {
    const Recording rec = record(noisy_doc(sampling, 0.5, 7));
    for (const FitKind kind : {FitKind::kFull, FitKind::kDiagonal}) {
      expect_same_optimum<3>(ml.solve(rec.raw, with_field(kField, kind, {"elimination=projection"})),
                             ml.solve(rec.raw, with_field(kField, kind, {"elimination=schur"})),
                             fmt::format("{} {}", sampling.dump(), fit_kind_name(kind)));
    }
  }
  // Planar: the ellipse version of both.
  const Samples<2> horizontal = record(noisy_doc({{"pattern", "planar"}, {"samples", 200}}, 0.5, 8)).raw.topRows<2>();
  expect_same_optimum<2>(ml.solve(horizontal, with_field(30.0, FitKind::kFull, {"elimination=projection"})),
                         ml.solve(horizontal, with_field(30.0, FitKind::kFull, {"elimination=schur"})), "planar");
}

// `magbench methods` describes the formulation that runs by default: the description names the default of
// the elimination option as the method and the other one as the alternative.
TEST(Ml, DescriptionNamesTheDefaultFormulation) {
  const Solver& ml = find_solver("ml");
  std::string default_elimination;
  for (const OptionSpec& spec : ml.option_specs()) {
    if (spec.key == "elimination") default_elimination = spec.default_value;
  }
  ASSERT_EQ(default_elimination, "projection");
  const std::string text = ml.description();
  EXPECT_NE(text.find("variable projection"), std::string::npos) << text;
  EXPECT_NE(text.find("elimination=schur"), std::string::npos) << text;
  EXPECT_EQ(text.find("Schur-eliminated"), std::string::npos) << text;
}

}  // namespace
}  // namespace magbench
