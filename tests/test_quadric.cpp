// The one-pass moments and the quadric algebra (solvers/quadric.cpp): the pass about the first sample
// against direct sums, and the affine map of the monomials.
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <cmath>

#include "magbench/simulate/simulator.hpp"
#include "magbench/solvers/quadric.hpp"
#include "tests/solver_support.hpp"

namespace magbench {
namespace {

TEST(QuadricMoments, OnePassMatchesDirectSumsAboutTheMean) {
  // Raw counts far from the origin: the pass about the first sample, recentred, equals direct sums.
  json doc = scenario_doc(FitKind::kFull, 1.0, {{"samples", 2000}}, 1500.0);
  doc["noise"] = {{"sigma", 3.0}};
  const Samples<3> y = record(doc).raw;
  Moments<3> m;
  ASSERT_TRUE(normalised_moments<3>(y, m));
  const Vector3 mean = y.rowwise().mean();
  const double scale = std::sqrt((y.colwise() - mean).squaredNorm() / y.cols());
  EXPECT_LT((m.centre - mean).norm(), 1e-12 * mean.norm());
  EXPECT_NEAR(m.scale, scale, 1e-12 * scale);
  for (int a = 0; a <= 4; ++a) {
    for (int b = 0; a + b <= 4; ++b) {
      for (int c = 0; a + b + c <= 4; ++c) {
        double direct = 0.0;
        for (Eigen::Index i = 0; i < y.cols(); ++i) {
          const Vector3 u = (y.col(i) - mean) / scale;
          direct += std::pow(u(0), a) * std::pow(u(1), b) * std::pow(u(2), c);
        }
        EXPECT_NEAR(m(a, b, c), direct, 1e-9 * y.cols()) << a << b << c;
      }
    }
  }
  Samples<3> bad = y;
  bad(0, 5) = std::nan("");
  EXPECT_FALSE(normalised_moments<3>(bad, m));
}

TEST(QuadricMoments, AffineMapTransformsTheScatter) {
  const Samples<3> y = record(scenario_doc(FitKind::kFull, 50.0, {{"samples", 200}})).raw;
  Moments<3> m;
  ASSERT_TRUE(normalised_moments<3>(y, m));
  Matrix3 a;
  a << 0.9, 0.1, -0.2, 0.05, 1.1, 0.3, -0.1, 0.2, 0.8;
  const Vector3 t(0.3, -0.5, 0.2);
  const QuadricMatrix<3> map = affine_quadric_map<3>(a, t);
  // phi(a u + t) = map phi(u) for every normalised sample u.
  for (Eigen::Index i = 0; i < 20; ++i) {
    const Vector3 u = (y.col(i) - m.centre) / m.scale;
    const auto phi = [](const Vector3& x) {
      QuadricVector<3> p;
      p << x(0) * x(0), x(1) * x(1), x(2) * x(2), 2 * x(0) * x(1), 2 * x(0) * x(2), 2 * x(1) * x(2), x(0), x(1), x(2),
          1.0;
      return p;
    };
    EXPECT_LT((phi(a * u + t) - map * phi(u)).norm(), 1e-13);
  }
}

}  // namespace
}  // namespace magbench
