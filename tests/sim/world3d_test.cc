// sim::World3 and sim::TiltingLaser: rays to a flat floor and ceiling at their known distances,
// horizontal rays equal to the 2-D footprint's, hits on a wavy floor lie on it, and every point
// of a tilting-laser sweep in the 3-D mine lies on a wall, the floor or the roof.
#include "sim/world3d.h"

#include <cmath>

#include <gtest/gtest.h>

namespace adit::sim {
namespace {

World3 FlatRoom() {
  World footprint({-6, -6}, {6, 6}, 0.02);
  footprint.AddRectangleOutline({-5, -5}, {5, 5}, 0.1);
  return World3(std::move(footprint), [](const Eigen::Vector2d&) { return 0.0; },
                [](const Eigen::Vector2d&) { return 3.0; });
}

TEST(World3Test, RaysHitFlatFloorCeilingAndWallsAtTheirDistances) {
  const World3 world = FlatRoom();
  const Eigen::Vector3d o(1.0, 0.5, 1.0);
  World3::Hit up = world.CastRay(o, {0, 0, 1}, 30);
  EXPECT_EQ(up.surface, World3::Surface::kCeiling);
  EXPECT_NEAR(up.range_m, 2.0, 2e-4);
  World3::Hit down = world.CastRay(o, {0, 0, -1}, 30);
  EXPECT_EQ(down.surface, World3::Surface::kFloor);
  EXPECT_NEAR(down.range_m, 1.0, 2e-4);
  World3::Hit diagonal = world.CastRay(o, {1, 0, -1}, 30);  // 45° down: the floor 1 m ahead
  EXPECT_EQ(diagonal.surface, World3::Surface::kFloor);
  EXPECT_NEAR(diagonal.range_m, std::sqrt(2.0), 2e-4);
  for (double a = 0; a < 2 * M_PI; a += 0.3) {
    const World3::Hit wall = world.CastRay(o, {std::cos(a), std::sin(a), 0}, 30);
    EXPECT_EQ(wall.surface, World3::Surface::kWall);
    EXPECT_NEAR(wall.range_m, world.footprint().CastRay(o.head<2>(), a, 30), 1e-9);
  }
  EXPECT_EQ(world.CastRay(o, {0, 0, 1}, 1.5).surface, World3::Surface::kNone);
}

TEST(World3Test, HitsOnTheMinesWavyFloorAndRoofLieOnThem) {
  const SimWorld3 sim = MakeMineWorld3({}, 2);
  EXPECT_EQ(sim.name, "mine_grid");
  const World3& mine = sim.world;
  const Eigen::Vector3d o(sim.start.x(), sim.start.y(), 1.2);
  for (double a = 0; a < 2 * M_PI; a += 0.5) {
    for (double pitch : {-0.6, -0.2, 0.3, 0.8}) {
      const Eigen::Vector3d d(std::cos(a) * std::cos(pitch), std::sin(a) * std::cos(pitch), std::sin(pitch));
      const World3::Hit hit = mine.CastRay(o, d, 30);
      const Eigen::Vector3d p = o + hit.range_m * d;
      if (hit.surface == World3::Surface::kFloor) {
        EXPECT_NEAR(p.z(), mine.FloorAt(p.head<2>()), 1e-3);
      }
      if (hit.surface == World3::Surface::kCeiling) {
        EXPECT_NEAR(p.z(), mine.CeilingAt(p.head<2>()), 1e-3);
      }
      if (pitch < -0.5) {
        EXPECT_EQ(hit.surface, World3::Surface::kFloor) << a;
      }
      if (pitch > 0.7) {
        EXPECT_EQ(hit.surface, World3::Surface::kCeiling) << a;
      }
    }
  }
}

TEST(World3Test, TiltingLaserPointsLieOnWallsFloorOrRoof) {
  const SimWorld3 sim = MakeMineWorld3({}, 1);
  const World3& mine = sim.world;
  TiltingLaserOptions o;
  o.num_beams = 61;
  o.tilt_steps = 9;
  o.range_noise_sigma_m = 0;
  ASSERT_TRUE(o.Validate().ok());
  TiltingLaser laser(o);
  const std::vector<Eigen::Vector3d> points = laser.Sweep(mine, core::Pose2(5, 0, 0.3), 1.0);
  ASSERT_GT(points.size(), 61u * 9 / 2);
  int floor = 0, roof = 0, wall = 0;
  for (const Eigen::Vector3d& p : points) {
    const Eigen::Vector2d xy = p.head<2>();
    if (std::abs(p.z() - mine.FloorAt(xy)) < 2e-3) {
      ++floor;
    } else if (std::abs(p.z() - mine.CeilingAt(xy)) < 2e-3) {
      ++roof;
    } else {
      // On a wall: a footprint cell within one cell of the point is occupied.
      const double r = mine.footprint().resolution_m() * 1.01;
      const bool near_wall = mine.footprint().IsOccupied(xy) ||
                             mine.footprint().IsOccupied(xy + Eigen::Vector2d(r, 0)) ||
                             mine.footprint().IsOccupied(xy - Eigen::Vector2d(r, 0)) ||
                             mine.footprint().IsOccupied(xy + Eigen::Vector2d(0, r)) ||
                             mine.footprint().IsOccupied(xy - Eigen::Vector2d(0, r));
      EXPECT_TRUE(near_wall) << p.transpose();
      ++wall;
    }
  }
  EXPECT_GT(floor, 0);
  EXPECT_GT(roof, 0);
  EXPECT_GT(wall, 0);
  o.tilt_max_rad = 2.0;
  EXPECT_FALSE(o.Validate().ok());
}

}  // namespace
}  // namespace adit::sim
