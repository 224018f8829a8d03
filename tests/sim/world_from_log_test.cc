// sim::DrawWorldFromScans: a world drawn from a simulated run's scans at their true laser poses
// reproduces the world the run was made in (ray casts from the poses agree to a few centimetres,
// the free area matches the room's, nothing outside the walls is free, thin slivers of free space
// are made solid), and bad input is refused naming the field.
#include "sim/world_from_log.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <gtest/gtest.h>

#include "sim/robot_simulator.h"
#include "sim/world.h"

namespace adit::sim {
namespace {

// A 12 x 6 m room (inner) with a 2 x 1 m pillar; the route goes round the pillar.
World Room() {
  World world({-7, -4}, {7, 4}, 0.02);
  world.AddRectangleOutline({-6.05, -3.05}, {6.05, 3.05}, 0.1);
  world.AddFilledRectangle({-1, -0.5}, {1, 0.5});
  return world;
}

struct LoggedRun {
  std::vector<core::LaserScan> scans;
  std::vector<core::Pose2> poses;  // true laser poses
};

LoggedRun Simulate() {
  RobotSimulatorOptions o;
  o.SetSeed(7);
  o.laser.max_range_m = 20;
  o.follower.max_speed_mps = 1.0;
  absl::StatusOr<SimulationResult> run =
      SimulateRun(Room(), core::Pose2(0, -2, 0), {{4, -2}, {4, 2}, {-4, 2}, {-4, -2}, {0, -2}}, o);
  EXPECT_TRUE(run.ok()) << run.status();
  LoggedRun out;
  for (const SimulatedScan& s : run->scans) {
    out.scans.push_back(s.scan);
    out.poses.push_back(s.map_from_laser);
  }
  return out;
}

World ToWorld(const DrawnWorld& drawn) {
  absl::StatusOr<World> world =
      World::FromImage(drawn.image.pixels, drawn.image.width, drawn.image.height,
                       drawn.image.resolution_m, drawn.image.origin_m);
  EXPECT_TRUE(world.ok()) << world.status();
  return std::move(*world);
}

// Solid in the drawn world; beyond the image counts as solid too (the image's border is solid,
// so nothing inside can reach it).
bool Solid(const World& world, const Eigen::Vector2d& p) {
  const bool inside =
      (p.array() >= world.min_m().array()).all() && (p.array() < world.max_m().array()).all();
  return !inside || world.IsOccupied(p);
}

TEST(WorldFromLogTest, DrawnWorldReproducesTheSimulatedRoom) {
  const LoggedRun run = Simulate();
  ASSERT_GT(run.scans.size(), 50u);
  absl::StatusOr<DrawnWorld> drawn = DrawWorldFromScans(run.scans, run.poses);
  ASSERT_TRUE(drawn.ok()) << drawn.status();
  EXPECT_EQ(drawn->scans, int64_t(run.scans.size()));
  EXPECT_EQ(drawn->poses_on_free, int64_t(run.scans.size()));
  // Free: the room less the pillar (72 - 2 m²), less the cells the walls' hits keep solid.
  EXPECT_GT(drawn->free_area_m2, 0.9 * 70.0);
  EXPECT_LT(drawn->free_area_m2, 1.01 * 70.0);

  const World truth = Room();
  const World world = ToWorld(*drawn);
  // Outside the room and inside the pillar is solid; the route is free.
  for (const Eigen::Vector2d p :
       {Eigen::Vector2d(6.05, 0), Eigen::Vector2d(0, 3.05), Eigen::Vector2d(-6.05, -3.05),
        Eigen::Vector2d(0, 0), Eigen::Vector2d(6.5, 0), Eigen::Vector2d(-3, -3.5)}) {
    EXPECT_TRUE(Solid(world, p)) << p.transpose();
  }
  for (const core::Pose2& pose : run.poses) EXPECT_FALSE(world.IsOccupied(pose.translation()));
  // Ray casts from the true poses: the drawn world's walls are where the room's are.
  std::vector<double> errors;
  for (size_t i = 0; i < run.poses.size(); i += 5) {
    for (int k = 0; k < 36; ++k) {
      const double angle = run.poses[i].theta() + k * M_PI / 18;
      const double a = truth.CastRay(run.poses[i].translation(), angle, 20);
      const double b = world.CastRay(run.poses[i].translation(), angle, 20);
      errors.push_back(std::abs(a - b));
    }
  }
  std::sort(errors.begin(), errors.end());
  EXPECT_LT(errors[errors.size() / 2], 0.08);         // median: about a 5 cm cell
  EXPECT_LT(errors[errors.size() * 95 / 100], 0.15);  // 95th percentile
}

TEST(WorldFromLogTest, ThinSliversOfFreeSpaceAreMadeSolid) {
  // A scan whose beams are all short except five long ones through a "window": a 2.5° wedge of
  // free space sticks out of the free disc, 0.26 m wide at 6 m. The opening removes it; without it,
  // it stays.
  core::LaserScan scan;
  scan.angle_min_rad = -M_PI;
  scan.angle_increment_rad = 2 * M_PI / 720;
  scan.max_range_m = 30;
  scan.ranges_m.assign(720, 2.0f);
  for (int beam = 358; beam <= 362; ++beam) scan.ranges_m[beam] = 10.0f;  // a 2.5° gap along +x
  const std::vector<core::LaserScan> scans(3, scan);
  const std::vector<core::Pose2> poses(3, core::Pose2(0, 0, 0));
  WorldFromScansOptions options;
  absl::StatusOr<DrawnWorld> opened = DrawWorldFromScans(scans, poses, options);
  ASSERT_TRUE(opened.ok()) << opened.status();
  options.opening_m = 0;
  absl::StatusOr<DrawnWorld> raw = DrawWorldFromScans(scans, poses, options);
  ASSERT_TRUE(raw.ok()) << raw.status();
  EXPECT_TRUE(Solid(ToWorld(*opened), {6, 0.01}));
  EXPECT_FALSE(Solid(ToWorld(*raw), {6, 0.01}));
  EXPECT_FALSE(Solid(ToWorld(*opened), {1, 0}));
  EXPECT_GT(raw->free_area_m2, opened->free_area_m2);
}

TEST(WorldFromLogTest, BadInputIsRefusedNamingTheField) {
  const LoggedRun run = Simulate();
  WorldFromScansOptions options;
  options.resolution_m = 0;
  absl::StatusOr<DrawnWorld> drawn = DrawWorldFromScans(run.scans, run.poses, options);
  ASSERT_FALSE(drawn.ok());
  EXPECT_NE(drawn.status().message().find("resolution_m"), std::string::npos) << drawn.status();
  drawn = DrawWorldFromScans(run.scans, {run.poses.begin(), run.poses.end() - 1});
  ASSERT_FALSE(drawn.ok());
  EXPECT_NE(drawn.status().message().find("laser poses"), std::string::npos) << drawn.status();
  drawn = DrawWorldFromScans({}, {});
  EXPECT_FALSE(drawn.ok());
}

}  // namespace
}  // namespace adit::sim
