#include "backend/planning/terrain.h"

#include <gtest/gtest.h>

#include "backend/planning/cspace.h"
#include "planning_test_util.h"

namespace adit::backend::planning {
namespace {

using testing::Floor;

float CostAt(const CostGrid& g, double x, double y) {
  const Eigen::Array2i c = g.CellOf(Eigen::Vector2d(x, y));
  return g.At(c.x(), c.y());
}

TEST(TerrainFromPoints, FlatFloorIsFreeAndKnown) {
  auto grid = TerrainFromPoints(Floor(2, 1));
  ASSERT_TRUE(grid.ok()) << grid.status();
  EXPECT_EQ(CostAt(*grid, 1.0, 0.5), 0.0f);
  const Eigen::Array2i c = grid->CellOf({1.0, 0.5});
  EXPECT_EQ(grid->unknown[grid->Index(c.x(), c.y())], 0);
}

TEST(TerrainFromPoints, CellsWithoutPointsInTheirRegionAreUnknownAndLethal) {
  std::vector<Eigen::Vector3d> points;
  for (const Eigen::Vector3d& p : Floor(3, 1)) {
    if (p.x() < 1.2 || p.x() > 1.8) points.push_back(p);  // a 0.6 m hole in the scan
  }
  auto grid = TerrainFromPoints(points);
  ASSERT_TRUE(grid.ok());
  const Eigen::Array2i c = grid->CellOf({1.5, 0.5});
  EXPECT_EQ(grid->unknown[grid->Index(c.x(), c.y())], 1);
  EXPECT_EQ(CostAt(*grid, 1.5, 0.5), kLethalCost);
  EXPECT_EQ(CostAt(*grid, 0.5, 0.5), 0.0f);
}

TEST(TerrainFromPoints, CeilingBeamLowerThanTheVehicleBlocksAFlatFloor) {
  std::vector<Eigen::Vector3d> points = Floor(4, 2);
  for (double y = 0.0125; y < 2; y += 0.025) {
    for (double x = 1.9; x <= 2.1; x += 0.025) points.emplace_back(x, y, 0.7);  // beam at 0.7 m
  }
  TerrainOptions options;
  options.vehicle_height_m = 1.0;
  auto grid = TerrainFromPoints(points, options);
  ASSERT_TRUE(grid.ok());
  EXPECT_EQ(CostAt(*grid, 2.0, 1.0), kLethalCost);  // the floor is flat, but the beam is in reach
  EXPECT_EQ(CostAt(*grid, 1.0, 1.0), 0.0f);
  EXPECT_EQ(CostAt(*grid, 3.0, 1.0), 0.0f);
}

TEST(TerrainFromPoints, CeilingAboveVehicleHeightIsIgnored) {
  std::vector<Eigen::Vector3d> points = Floor(4, 2);
  for (const Eigen::Vector3d& p : Floor(4, 2, 0.05)) points.emplace_back(p.x(), p.y(), 1.3);
  TerrainOptions options;
  options.vehicle_height_m = 1.0;
  options.height_margin_m = 0.1;  // reach 1.1 m < 1.3 m
  auto grid = TerrainFromPoints(points, options);
  ASSERT_TRUE(grid.ok());
  for (double x : {0.5, 1.5, 2.5, 3.5}) EXPECT_EQ(CostAt(*grid, x, 1.0), 0.0f) << x;
}

// A rail 8 cm high along x at y = 1: lethal under a wheel bar, passable between the wheels.
TEST(TerrainFromPoints, RailIsAnObstacleForAWheelBarButCanBeStraddled) {
  std::vector<Eigen::Vector3d> points = Floor(4, 2);
  for (double x = 0.0125; x < 4; x += 0.0125) points.emplace_back(x, 1.0, 0.08);
  TerrainOptions terrain;
  terrain.body_clearance_m = 0.25;
  auto grid = TerrainFromPoints(points, terrain);
  ASSERT_TRUE(grid.ok());
  const float rail = CostAt(*grid, 2.0, 1.0);
  EXPECT_NEAR(rail, 0.08 / 0.25, 1e-3);
  EXPECT_EQ(CostAt(*grid, 2.0, 0.5), 0.0f);

  FootprintOptions footprint;  // 0.45 x 0.35 m, wheel bars 0.08 m, wheel weight 4
  footprint.clearance_m = 0.05;
  CSpace cspace(footprint, 64);
  cspace.Update(std::make_shared<CostGrid>(*grid), 1);
  // Heading along the rail, centred on it: the rail runs between the wheel bars.
  EXPECT_LT(cspace.CostAt(2.0, 1.0, 0.0), CSpace::kLethal);
  EXPECT_GT(cspace.CostAt(2.0, 1.0, 0.0), 0);  // felt, but not lethal
  // Shifted sideways so that the left wheel bar rides on the rail.
  EXPECT_EQ(cspace.CostAt(2.0, 1.0 - 0.14, 0.0), CSpace::kLethal);
  // Crossing the rail: both wheel bars go over it.
  EXPECT_EQ(cspace.CostAt(2.0, 1.0, M_PI / 2), CSpace::kLethal);
}

TEST(TerrainFromPoints, RejectsEmptyAndNonFiniteClouds) {
  EXPECT_EQ(TerrainFromPoints({}).status().code(), absl::StatusCode::kInvalidArgument);
  auto bad = TerrainFromPoints({{0, 0, 0}, {1, NAN, 0}});
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("points[1]"), std::string::npos);
  TerrainOptions options;
  options.vehicle_height_m = -1;
  EXPECT_NE(TerrainFromPoints(Floor(1, 1), options).status().message().find("vehicle_height_m"),
            std::string::npos);
}

TEST(CostFromMapImage, OccupiedAndUnknownAreLethalFreeIsZero) {
  core::MapImage image;
  image.width = 3;
  image.height = 2;
  image.resolution_m = 0.1;
  image.pixels = {0, 254, 205,   // top row = grid row 1
                  254, 128, 254};
  const CostGrid grid = CostFromMapImage(image);
  EXPECT_EQ(grid.At(0, 1), kLethalCost);
  EXPECT_EQ(grid.At(1, 1), 0.0f);
  EXPECT_EQ(grid.At(2, 1), kLethalCost);
  EXPECT_EQ(grid.unknown[grid.Index(2, 1)], 1);
  EXPECT_EQ(grid.unknown[grid.Index(0, 1)], 0);
  EXPECT_GT(grid.At(1, 0), 0.0f);  // grey p = 0.5: costly, not lethal
  EXPECT_LT(grid.At(1, 0), kLethalCost);
}

TEST(CostFromOccupancy, MatchesProbabilities) {
  core::OccupancyGrid occupancy(core::OccupancyGridOptions{}, core::GridGeometry{0.05, {0, 0}, 3, 1});
  occupancy.SetLogOdds(0, 0, 3.0f);   // occupied
  occupancy.SetLogOdds(1, 0, -3.0f);  // free
  const CostGrid grid = CostFromOccupancy(occupancy);
  EXPECT_EQ(grid.At(0, 0), kLethalCost);
  EXPECT_EQ(grid.At(1, 0), 0.0f);
  EXPECT_EQ(grid.At(2, 0), kLethalCost);
  EXPECT_EQ(grid.unknown[2], 1);
}

}  // namespace
}  // namespace adit::backend::planning
