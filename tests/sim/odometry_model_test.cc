// sim::OdometryModel (Thrun et al. Table 5.6 plus bias): exact without noise, the systematic
// scale and heading drift give their known error, the noise variances match the alphas, seeded.
// sim::AxisDriftOdometry: its per-axis formula.
#include "sim/odometry_model.h"

#include <cmath>
#include <vector>

#include <gtest/gtest.h>

namespace adit::sim {
namespace {

OdometryModelOptions Noiseless() {
  OdometryModelOptions o;
  o.alpha1 = o.alpha2 = o.alpha3 = o.alpha4 = 0;
  o.trans_scale = 1;
  o.heading_drift_rad_per_m = 0;
  return o;
}

TEST(OdometryModelTest, WithoutNoiseOrBiasTheOdometryIsTheTruth) {
  OdometryModel odometry(Noiseless(), core::Pose2(1, 2, 0.5));
  core::Pose2 truth(1, 2, 0.5);
  for (const core::Pose2& d : {core::Pose2(0.1, 0.02, 0.05), core::Pose2(-0.05, 0.0, 0.0),
                               core::Pose2(0, 0, -0.3), core::Pose2(0.2, -0.1, 0.4)}) {
    truth = truth * d;
    const core::Pose2& o = odometry.Step(d);
    EXPECT_NEAR(o.x(), truth.x(), 1e-12);
    EXPECT_NEAR(o.y(), truth.y(), 1e-12);
    EXPECT_NEAR(core::NormalizeAngle(o.theta() - truth.theta()), 0, 1e-12);
  }
}

TEST(OdometryModelTest, ScaleAndHeadingDriftGiveTheirSystematicError) {
  OdometryModelOptions o = Noiseless();
  o.trans_scale = 1.05;
  o.heading_drift_rad_per_m = 0.01;
  OdometryModel odometry(o, core::Pose2());
  // 10 m straight in 0.1 m steps: the heading drifts 0.1 rad, the distance reads 10.5 m.
  double path = 0;
  core::Pose2 previous;
  for (int i = 0; i < 100; ++i) {
    odometry.Step(core::Pose2(0.1, 0, 0));
    path += (odometry.pose().translation() - previous.translation()).norm();
    previous = odometry.pose();
  }
  EXPECT_NEAR(odometry.pose().theta(), 0.1, 1e-9);
  EXPECT_NEAR(path, 10.5, 1e-9);
}

TEST(OdometryModelTest, IncrementNoiseVariancesFollowTheAlphas) {
  OdometryModelOptions o;
  o.alpha1 = 0.01;
  o.alpha2 = 0.002;
  o.alpha3 = 0.004;
  o.alpha4 = 0.0;
  o.trans_scale = 1;
  o.heading_drift_rad_per_m = 0;
  o.seed = 11;
  OdometryModel odometry(o, core::Pose2());
  // A straight 0.5 m increment: rot1 = rot2 = 0, so var(trans) = alpha3 · 0.25 and
  // var(theta) = var(rot1) + var(rot2) = 2 · alpha2 · 0.25.
  const int n = 20000;
  double s_t = 0, s_t2 = 0, s_th = 0, s_th2 = 0;
  for (int i = 0; i < n; ++i) {
    const core::Pose2 d = odometry.SampleIncrement(core::Pose2(0.5, 0, 0));
    const double t = d.translation().norm() * (d.x() < 0 ? -1 : 1);
    s_t += t;
    s_t2 += t * t;
    s_th += d.theta();
    s_th2 += d.theta() * d.theta();
  }
  const double mean_t = s_t / n, var_t = s_t2 / n - mean_t * mean_t;
  const double mean_th = s_th / n, var_th = s_th2 / n - mean_th * mean_th;
  EXPECT_NEAR(mean_t, 0.5, 0.001);
  EXPECT_NEAR(var_t, 0.004 * 0.25, 0.05 * 0.001);
  EXPECT_NEAR(mean_th, 0.0, 0.001);
  EXPECT_NEAR(var_th, 2 * 0.002 * 0.25, 0.05 * 0.001);
}

TEST(OdometryModelTest, RotationInPlaceNoiseFollowsAlpha1) {
  OdometryModelOptions o = Noiseless();
  o.alpha1 = 0.04;
  o.seed = 5;
  OdometryModel odometry(o, core::Pose2());
  const int n = 20000;
  double s = 0, s2 = 0;
  for (int i = 0; i < n; ++i) {
    const core::Pose2 d = odometry.SampleIncrement(core::Pose2(0, 0, 0.5));
    EXPECT_EQ(d.translation().norm(), 0.0);
    s += d.theta();
    s2 += d.theta() * d.theta();
  }
  const double mean = s / n, var = s2 / n - mean * mean;
  EXPECT_NEAR(mean, 0.5, 0.002);
  EXPECT_NEAR(var, 0.04 * 0.25, 0.05 * 0.01);  // rot2 = 0.5 carries all of it
}

TEST(OdometryModelTest, ValidateNamesTheBadField) {
  OdometryModelOptions o;
  EXPECT_TRUE(o.Validate().ok());
  o.alpha3 = -1;
  EXPECT_NE(o.Validate().message().find("alpha3"), std::string::npos);
  o = {};
  o.trans_scale = 0;
  EXPECT_NE(o.Validate().message().find("trans_scale"), std::string::npos);
}

TEST(AxisDriftOdometryTest, ScalesAndBiasesEachAxis) {
  AxisDriftOptions o;
  o.scale_x = 1.1;
  o.scale_theta = 0.5;
  o.bias_theta_rad = 0.01;
  AxisDriftOdometry drift(o);
  const core::Pose2 d = drift.NoisyIncrement(core::Pose2(0.2, 0.05, 0.1));
  EXPECT_NEAR(d.x(), 0.22, 1e-12);
  EXPECT_NEAR(d.y(), 0.05, 1e-12);
  EXPECT_NEAR(d.theta(), 0.06, 1e-12);
}

}  // namespace
}  // namespace adit::sim
