// Groundhog Fig. 13 end to end in the simulator: a corridor whose 2-D footprint is open, with a
// diagonal ceiling beam lower than the vehicle across it. The robot sweeps it with the tilting
// laser while it approaches, the planner builds the terrain from those 3-D points
// (backend/planning/terrain.h) and answers "unnavigable" with its reason for a goal beyond the
// beam (and finds the same goal without the beam); the robot then plans back to its start and
// retreats along that path with the PD waypoint follower.
#include <cmath>
#include <vector>

#include <gtest/gtest.h>

#include "backend/planning/cspace.h"
#include "backend/planning/planner.h"
#include "backend/planning/terrain.h"
#include "sim/waypoint_follower.h"
#include "sim/world3d.h"

namespace adit::sim {
namespace {

namespace planning = backend::planning;

constexpr double kRoofM = 2.5;
constexpr double kBeamUndersideM = 0.6;  // below the vehicle's 1 m: its body would hit it

// A 12 m × 2 m corridor carved from rock; with `beam`, the roof drops to 0.6 m within 0.15 m of
// the diagonal from (5.5, -1) to (6.5, 1), which spans the corridor's whole width.
World3 Corridor(bool beam) {
  World footprint(Eigen::Vector2d(-1.0, -2.0), Eigen::Vector2d(13.0, 2.0), 0.02);
  footprint.Fill();
  footprint.ClearRectangle(Eigen::Vector2d(0.0, -1.0), Eigen::Vector2d(12.0, 1.0));
  const Eigen::Vector2d a(5.5, -1.0), b(6.5, 1.0);
  const auto ceiling = [beam, a, b](const Eigen::Vector2d& p) {
    if (!beam) return kRoofM;
    const Eigen::Vector2d d = b - a;
    const double t = std::clamp((p - a).dot(d) / d.squaredNorm(), 0.0, 1.0);
    return (p - (a + t * d)).norm() < 0.15 ? kBeamUndersideM : kRoofM;
  };
  return World3(std::move(footprint), [](const Eigen::Vector2d&) { return 0.0; }, ceiling);
}

// The points of tilting-laser sweeps from x = 1 to 4 m along the corridor's axis (0.5 m apart),
// sensor 0.4 m above the floor, looking ahead.
std::vector<Eigen::Vector3d> Survey(const World3& world) {
  TiltingLaserOptions laser;
  laser.max_range_m = 12.0;
  laser.seed = 3;
  TiltingLaser scanner(laser);
  std::vector<Eigen::Vector3d> points;
  for (double x = 1.0; x <= 4.0 + 1e-9; x += 0.5) {
    const std::vector<Eigen::Vector3d> sweep = scanner.Sweep(world, core::Pose2(x, 0.0, 0.0), 0.4);
    points.insert(points.end(), sweep.begin(), sweep.end());
  }
  return points;
}

struct Planning {
  std::unique_ptr<planning::CSpace> cspace;
  std::unique_ptr<planning::Planner> planner;
};

Planning PlannerOn(const std::vector<Eigen::Vector3d>& points) {
  auto terrain = planning::TerrainFromPoints(points);
  EXPECT_TRUE(terrain.ok()) << terrain.status();
  Planning p;
  p.cspace = std::make_unique<planning::CSpace>(planning::FootprintOptions{}, 64);
  p.cspace->Update(std::make_shared<planning::CostGrid>(std::move(*terrain)), 1);
  p.planner = std::make_unique<planning::Planner>(p.cspace.get(), planning::PlannerOptions{});
  return p;
}

TEST(BlockedCorridorTest, TheBeamMakesTheCorridorUnnavigableAndTheRobotRetreats) {
  const World3 blocked = Corridor(/*beam=*/true);
  // The 2-D footprint (what a horizontal laser sees) is open along the whole corridor.
  EXPECT_NEAR(blocked.footprint().CastRay(Eigen::Vector2d(1.0, 0.0), 0.0, 20.0), 11.0, 0.05);

  const core::Pose2 start(4.0, 0.0, 0.0);  // where the survey ended
  const Eigen::Vector2d goal(9.0, 0.0);
  Planning open = PlannerOn(Survey(Corridor(/*beam=*/false)));
  auto through = open.planner->Plan({start, goal, std::nullopt});
  ASSERT_TRUE(through.ok()) << through.status();
  EXPECT_TRUE(through->found) << through->reason;  // without the beam the goal is reachable

  Planning p = PlannerOn(Survey(blocked));
  auto plan = p.planner->Plan({start, goal, std::nullopt});
  ASSERT_TRUE(plan.ok()) << plan.status();
  EXPECT_FALSE(plan->found);
  EXPECT_FALSE(plan->reason.empty());

  // Retreat: plan back to where the survey began and follow that path.
  const Eigen::Vector2d back(1.0, 0.0);
  auto retreat = p.planner->Plan({start, back, std::nullopt});
  ASSERT_TRUE(retreat.ok()) << retreat.status();
  ASSERT_TRUE(retreat->found) << retreat->reason;
  std::vector<Eigen::Vector2d> waypoints;
  for (const planning::PathPose& q : retreat->path) waypoints.emplace_back(q.x_m, q.y_m);
  WaypointFollower follower(WaypointFollowerOptions{}, waypoints);
  core::Pose2 pose = start;
  const double dt_s = 0.01;
  for (int step = 0; step < 100000 && !follower.done(); ++step) {
    const VelocityCommand u = follower.Update(pose, dt_s);
    pose = pose * core::Pose2(u.v_mps * dt_s, 0.0, u.omega_rad_s * dt_s);
    ASSERT_FALSE(blocked.footprint().IsOccupied(pose.translation())) << pose.x() << " " << pose.y();
  }
  EXPECT_TRUE(follower.done());
  // At the path's end, inside the goal region the planner reached (it grows where the cells
  // next to the goal were not seen well enough), 1.5 m or more back from where it stood.
  const Eigen::Vector2d end(retreat->path.back().x_m, retreat->path.back().y_m);
  EXPECT_LT((pose.translation() - end).norm(), 0.3);
  EXPECT_LT((pose.translation() - back).norm(), retreat->goal_radius_m + 0.3);
  EXPECT_LT(pose.x(), start.x() - 1.5);
}

}  // namespace
}  // namespace adit::sim
