// sim::LaserModel: exact ranges without noise, Gaussian noise statistics, the rates of dropouts,
// spurious max-range readings and long returns, seeded determinism, and option validation.
#include "sim/laser_model.h"

#include <cmath>

#include <gtest/gtest.h>

namespace adit::sim {
namespace {

// A closed 10 x 10 m room: from its centre every beam returns within max range.
World Room() {
  World world({-6, -6}, {6, 6}, 0.01);
  world.AddRectangleOutline({-5, -5}, {5, 5}, 0.05);
  return world;
}

TEST(LaserModelTest, NoiselessScanMatchesTheRayCasts) {
  const World world = Room();
  LaserModelOptions o;
  o.SetFieldOfView(181, M_PI);
  o.range_noise_sigma_m = 0;
  LaserModel laser(o);
  const core::Pose2 pose(1.0, -0.5, 0.3);
  const core::LaserScan scan = laser.Scan(world, pose, pose, 12.5);
  ASSERT_EQ(scan.ranges_m.size(), 181u);
  EXPECT_NEAR(scan.angle_min_rad, -M_PI / 2, 1e-12);
  EXPECT_NEAR(scan.angle(180), M_PI / 2, 1e-12);
  EXPECT_EQ(scan.time_s, 12.5);
  for (size_t i = 0; i < scan.ranges_m.size(); ++i) {
    EXPECT_NEAR(scan.ranges_m[i], world.CastRay(pose.translation(), pose.theta() + scan.angle(i), 30), 1e-5);
  }
}

TEST(LaserModelTest, RangeNoiseHasTheConfiguredSigmaAndNoBias) {
  const World world = Room();
  LaserModelOptions o;
  o.range_noise_sigma_m = 0.03;
  o.seed = 7;
  LaserModel laser(o);
  const core::Pose2 pose(0, 0, 0);
  double sum = 0, sum2 = 0;
  int n = 0;
  for (int k = 0; k < 100; ++k) {
    const core::LaserScan scan = laser.Scan(world, pose, pose, k);
    for (size_t i = 0; i < scan.ranges_m.size(); ++i) {
      const double e = scan.ranges_m[i] - world.CastRay({0, 0}, scan.angle(i), 30);
      sum += e;
      sum2 += e * e;
      ++n;
    }
  }
  const double mean = sum / n, sigma = std::sqrt(sum2 / n - mean * mean);
  EXPECT_NEAR(mean, 0.0, 0.001);  // 18000 samples: standard error 0.0002
  EXPECT_NEAR(sigma, 0.03, 0.001);
}

TEST(LaserModelTest, DropoutsMaxRangeAndLongReturnsHappenAtTheirRates) {
  const World world = Room();
  LaserModelOptions o;
  o.range_noise_sigma_m = 0;
  o.p_dropout = 0.05;
  o.p_max_range = 0.1;
  o.p_spurious_long = 0.2;
  o.seed = 3;
  LaserModel laser(o);
  const core::Pose2 pose(0, 0, 0);
  int n = 0, dropouts = 0, max_range = 0, longer = 0, shorter = 0;
  for (int k = 0; k < 100; ++k) {
    const core::LaserScan scan = laser.Scan(world, pose, pose, k);
    for (size_t i = 0; i < scan.ranges_m.size(); ++i) {
      const double truth = world.CastRay({0, 0}, scan.angle(i), 30);
      const double r = scan.ranges_m[i];
      ++n;
      if (r == 0) ++dropouts;
      else if (r == 30.0f) ++max_range;
      else if (r > truth + 1e-4) ++longer;
      else if (r < truth - 1e-4) ++shorter;
    }
  }
  EXPECT_NEAR(double(dropouts) / n, 0.05, 0.01);
  EXPECT_NEAR(double(max_range) / n, 0.1, 0.01);
  EXPECT_NEAR(double(longer) / n, 0.2, 0.015);
  EXPECT_EQ(shorter, 0);  // the model has no short returns
}

TEST(LaserModelTest, SameSeedGivesTheSameScansAndAnotherSeedOthers) {
  const World world = Room();
  LaserModelOptions o;
  o.p_spurious_long = 0.1;
  LaserModel a(o), b(o);
  o.seed = 2;
  LaserModel c(o);
  const core::Pose2 pose(0.3, 0.1, 1.0);
  const core::LaserScan sa = a.Scan(world, pose, pose, 0), sb = b.Scan(world, pose, pose, 0);
  const core::LaserScan sc = c.Scan(world, pose, pose, 0);
  EXPECT_EQ(sa.ranges_m, sb.ranges_m);
  EXPECT_NE(sa.ranges_m, sc.ranges_m);
}

TEST(LaserModelTest, ValidateNamesTheBadField) {
  LaserModelOptions o;
  EXPECT_TRUE(o.Validate().ok());
  o.p_dropout = 0.7;
  o.p_spurious_long = 0.5;
  const absl::Status sum = o.Validate();
  EXPECT_FALSE(sum.ok());
  EXPECT_NE(sum.message().find("p_dropout + p_max_range"), std::string::npos) << sum;
  o = {};
  o.max_range_m = -1;
  EXPECT_NE(o.Validate().message().find("max_range_m"), std::string::npos);
  o = {};
  o.num_beams = 0;
  EXPECT_NE(o.Validate().message().find("num_beams"), std::string::npos);
}

}  // namespace
}  // namespace adit::sim
