// sim::WaypointFollower: the PD controller drives the unicycle through every waypoint of a path,
// within the speed and turn-rate limits, and stops at the last one.
#include "sim/waypoint_follower.h"

#include <cmath>
#include <vector>

#include <gtest/gtest.h>

namespace adit::sim {
namespace {

TEST(WaypointFollowerTest, ReachesEveryWaypointWithinTheLimitsAndStops) {
  WaypointFollowerOptions o;
  o.max_speed_mps = 0.8;
  o.max_angular_rad_s = 1.2;
  const std::vector<Eigen::Vector2d> path = {{5, 0}, {5, 4}, {-2, 4}, {-2, -3}};
  WaypointFollower follower(o, path);
  core::Pose2 pose(0, 0, M_PI);  // facing away from the first waypoint
  const double dt = 0.02;
  std::vector<double> closest(path.size(), 1e9);
  double max_v = 0, max_w = 0;
  int steps = 0;
  for (; steps < 20000 && !follower.done(); ++steps) {
    const VelocityCommand c = follower.Update(pose, dt);
    max_v = std::max(max_v, std::abs(c.v_mps));
    max_w = std::max(max_w, std::abs(c.omega_rad_s));
    pose = pose * UnicycleIncrement(c, dt);
    for (size_t i = 0; i < path.size(); ++i) {
      closest[i] = std::min(closest[i], (pose.translation() - path[i]).norm());
    }
  }
  ASSERT_TRUE(follower.done());
  for (size_t i = 0; i < path.size(); ++i) EXPECT_LT(closest[i], o.waypoint_tolerance_m) << i;
  EXPECT_LE(max_v, o.max_speed_mps + 1e-12);
  EXPECT_LE(max_w, o.max_angular_rad_s + 1e-12);
  // About the path length at top speed, plus turns: not a detour.
  EXPECT_LT(steps * dt, (5 + 4 + 7 + 7) / o.max_speed_mps + 20);
  const VelocityCommand stopped = follower.Update(pose, dt);
  EXPECT_EQ(stopped.v_mps, 0);
  EXPECT_EQ(stopped.omega_rad_s, 0);
}

TEST(WaypointFollowerTest, UnicycleIncrementIsAnArc) {
  // A quarter circle of radius 2: v = 1, ω = 0.5 for π s.
  const core::Pose2 d = UnicycleIncrement({1.0, 0.5}, M_PI);
  EXPECT_NEAR(d.x(), 2.0, 1e-12);
  EXPECT_NEAR(d.y(), 2.0, 1e-12);
  EXPECT_NEAR(d.theta(), M_PI / 2, 1e-12);
  const core::Pose2 straight = UnicycleIncrement({0.5, 0.0}, 2.0);
  EXPECT_NEAR(straight.x(), 1.0, 1e-12);
  EXPECT_EQ(straight.y(), 0.0);
}

TEST(WaypointFollowerTest, ValidateNamesTheBadField) {
  WaypointFollowerOptions o;
  EXPECT_TRUE(o.Validate().ok());
  o.max_speed_mps = 0;
  EXPECT_NE(o.Validate().message().find("max_speed_mps"), std::string::npos);
}

}  // namespace
}  // namespace adit::sim
