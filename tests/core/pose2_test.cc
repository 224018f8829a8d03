#include "core/pose2.h"

#include <cmath>
#include <numbers>

#include <gtest/gtest.h>

#include "core/covariance.h"

namespace adit::core {
namespace {

constexpr double kPi = std::numbers::pi;

void ExpectPoseNear(const Pose2& a, const Pose2& b, double tol = 1e-12) {
  EXPECT_NEAR(a.x(), b.x(), tol);
  EXPECT_NEAR(a.y(), b.y(), tol);
  EXPECT_NEAR(NormalizeAngle(a.theta() - b.theta()), 0.0, tol);
}

TEST(NormalizeAngleTest, JustBelowMinusPiStaysInRangeAndIsIdempotent) {
  // Found by fuzz/fuzz_submap.cc (corpus crash_submap_theta_below_minus_pi): the angle one ulp
  // below -pi wrapped to +pi (outside [-pi, pi)), and +pi normalises to -pi, so a submap's scan
  // pose changed when the server's copy was sent back, and a g2o write/read round trip changed it.
  for (const double a : {std::nextafter(-kPi, -4.0), std::nextafter(-3 * kPi, -10.0),
                         std::nextafter(kPi, 4.0), 1e300, -1e300, 2 * kPi, -2 * kPi}) {
    const double n = NormalizeAngle(a);
    EXPECT_GE(n, -kPi) << a;
    EXPECT_LT(n, kPi) << a;
    EXPECT_EQ(NormalizeAngle(n), n) << a;
  }
  EXPECT_TRUE(std::isnan(NormalizeAngle(std::nan(""))));
}

TEST(NormalizeAngleTest, WrapsIntoHalfOpenRangeNearPlusMinusPi) {
  EXPECT_DOUBLE_EQ(NormalizeAngle(0.5), 0.5);
  EXPECT_DOUBLE_EQ(NormalizeAngle(-kPi), -kPi);          // -pi is inside [-pi, pi)
  EXPECT_NEAR(NormalizeAngle(kPi), -kPi, 1e-15);          // +pi maps to -pi
  EXPECT_NEAR(NormalizeAngle(kPi - 1e-9), kPi - 1e-9, 1e-15);
  EXPECT_NEAR(NormalizeAngle(kPi + 1e-9), -kPi + 1e-9, 1e-12);
  EXPECT_NEAR(NormalizeAngle(-kPi - 1e-9), kPi - 1e-9, 1e-12);
  EXPECT_NEAR(NormalizeAngle(7 * kPi + 0.25), -kPi + 0.25, 1e-12);
  EXPECT_NEAR(NormalizeAngle(-5 * kPi / 2), -kPi / 2, 1e-12);
  for (double a = -50; a < 50; a += 0.37) {
    const double n = NormalizeAngle(a);
    EXPECT_GE(n, -kPi);
    EXPECT_LT(n, kPi);
    EXPECT_NEAR(std::remainder(n - a, 2 * kPi), 0.0, 1e-12);
  }
}

TEST(Pose2Test, ComposeMatchesHandComputedTransform) {
  const Pose2 a(1.0, 2.0, kPi / 2);
  const Pose2 b(3.0, -1.0, kPi / 4);
  // Rotating (3, -1) by 90° gives (1, 3); plus (1, 2).
  ExpectPoseNear(a * b, Pose2(2.0, 5.0, 3 * kPi / 4));
  const Eigen::Vector2d p = a * Eigen::Vector2d(1.0, 0.0);
  EXPECT_NEAR(p.x(), 1.0, 1e-12);
  EXPECT_NEAR(p.y(), 3.0, 1e-12);
}

TEST(Pose2Test, InverseAndBetweenUndoComposition) {
  const Pose2 a(-4.0, 0.5, 3.0);
  const Pose2 b(2.5, 7.0, -2.9);  // a.theta + b.theta crosses ±pi
  ExpectPoseNear(a * a.inverse(), Pose2::Identity());
  ExpectPoseNear(a.inverse() * a, Pose2::Identity());
  ExpectPoseNear(a * a.between(b), b);
  ExpectPoseNear(a.between(b), a.inverse() * b);
  EXPECT_GE((a * b).theta(), -kPi);
  EXPECT_LT((a * b).theta(), kPi);
  EXPECT_NEAR((a * b).theta(), NormalizeAngle(3.0 - 2.9), 1e-12);
}

TEST(Pose2Test, CompositionIsAssociative) {
  const Pose2 a(1, 2, 3), b(-1, 0.5, 2.5), c(0.3, -0.2, -3.1);
  ExpectPoseNear((a * b) * c, a * (b * c), 1e-12);
}

TEST(Pose2Test, IsFiniteDetectsNan) {
  EXPECT_TRUE(Pose2(1, 2, 3).IsFinite());
  EXPECT_FALSE(Pose2(std::nan(""), 0, 0).IsFinite());
}

TEST(CovarianceTest, SpdCheckRejectsAsymmetricIndefiniteAndNan) {
  const Eigen::Matrix3d d = DiagonalCovariance(0.1, 0.2, 0.05);
  EXPECT_TRUE(IsSymmetricPositiveDefinite(d));
  EXPECT_NEAR(d(1, 1), 0.04, 1e-15);
  Eigen::Matrix3d asym = d;
  asym(0, 1) = 1e-3;
  EXPECT_FALSE(IsSymmetricPositiveDefinite(asym));
  Eigen::Matrix3d indefinite = d;
  indefinite(2, 2) = -1e-4;
  EXPECT_FALSE(IsSymmetricPositiveDefinite(indefinite));
  Eigen::Matrix3d singular = Eigen::Matrix3d::Zero();
  EXPECT_FALSE(IsSymmetricPositiveDefinite(singular));
  Eigen::Matrix3d nan = d;
  nan(0, 0) = std::nan("");
  EXPECT_FALSE(IsSymmetricPositiveDefinite(nan));
}

TEST(CovarianceTest, InverseAndUpperCholeskyOfNonDiagonalMatrix) {
  Eigen::Matrix3d m;
  m << 4.0, 1.0, 0.5,
       1.0, 3.0, -0.2,
       0.5, -0.2, 2.0;
  ASSERT_TRUE(IsSymmetricPositiveDefinite(m));
  EXPECT_TRUE((InverseSpd(m) * m).isApprox(Eigen::Matrix3d::Identity(), 1e-12));
  const Eigen::Matrix3d u = UpperCholesky(m);
  EXPECT_NEAR(u(1, 0), 0.0, 0.0);
  EXPECT_NEAR(u(2, 0), 0.0, 0.0);
  EXPECT_NEAR(u(2, 1), 0.0, 0.0);
  EXPECT_TRUE((u.transpose() * u).isApprox(m, 1e-12));
  const Eigen::Vector3d e(0.3, -1.2, 0.7);
  EXPECT_NEAR((u * e).squaredNorm(), e.dot(m * e), 1e-12);
}

}  // namespace
}  // namespace adit::core
