// exploration::FindFrontiers on drawn grids: free space running off the map's box is a frontier
// (explore_lite's "no frontiers" with unknown space left), the path cost is along the grid path
// and not the straight line, a frontier behind a gap narrower than the robot is unreachable, a
// robot inside the clearance margin is planned from, and the gain counts unknown space beyond
// the box.
#include "frontend/exploration/frontiers.h"

#include <gtest/gtest.h>

#include "tests/frontend/exploration/grid_art.h"

namespace adit::exploration {
namespace {

using testing::Block;
using testing::Fill;
using testing::GridFromArt;

FrontierOptions Options() {
  FrontierOptions o;
  o.robot_radius_m = 0.15;
  o.goal_tolerance_m = 0.3;
  o.sensor_range_m = 1.0;
  o.min_cells = 3;
  return o;
}

TEST(FrontiersTest, FreeSpaceRunningOffTheMapBoxIsAFrontier) {
  // A corridor 1 m wide whose right end is the raster's edge; no unknown cell inside the box.
  std::vector<std::string> art = Block(12, 40, '#');
  Fill(&art, 1, 10, 0, 39, '.');
  const ExplorationGrid grid = GridFromArt(art);
  const FrontierSearch s = FindFrontiers(grid, {0.5, 0.6}, Options());
  ASSERT_EQ(s.frontiers.size(), 2u);  // both ends of the corridor
  EXPECT_EQ(s.reachable, 2);
  EXPECT_NEAR(s.frontiers.front().goal_m.x(), 0.05, 0.11);  // the near end is the better one
  EXPECT_NEAR(s.frontiers.back().goal_m.x(), 3.95, 0.11);
  EXPECT_GT(s.frontiers.back().gain_m2, 0.5);  // unknown beyond the box counts
}

TEST(FrontiersTest, PathCostIsAlongTheGridPathNotTheStraightLine) {
  // Two rooms side by side, one door at the top; the frontier is the right room's open bottom.
  std::vector<std::string> art = Block(30, 41, '#');
  Fill(&art, 1, 28, 1, 19, '.');    // left room
  Fill(&art, 1, 28, 21, 39, '.');   // right room
  Fill(&art, 2, 5, 20, 20, '.');    // door near the top (rows 2..5)
  Fill(&art, 29, 29, 24, 36, '?');  // unknown below the right room: its frontier
  const ExplorationGrid grid = GridFromArt(art);
  const Eigen::Vector2d robot(1.0, 0.5);  // bottom of the left room
  const FrontierSearch s = FindFrontiers(grid, robot, Options());
  ASSERT_EQ(s.reachable, 1);
  const Frontier& f = s.frontiers.front();
  const double straight = (f.goal_m - robot).norm();
  // Up 2.2 m to the door, through, down 2.2 m: about 5.5 m against 2.5 m straight.
  EXPECT_GT(f.path_cost_m, 1.8 * straight);
  EXPECT_NEAR(f.path_cost_m, 5.5, 0.8);
  EXPECT_DOUBLE_EQ(f.utility, f.gain_m2 - 1.0 * f.path_cost_m);
}

TEST(FrontiersTest, FrontierBehindAGapNarrowerThanTheRobotIsUnreachable) {
  std::vector<std::string> art = Block(20, 41, '#');
  Fill(&art, 1, 18, 1, 19, '.');
  Fill(&art, 1, 18, 21, 39, '.');
  Fill(&art, 9, 10, 20, 20, '.');  // a 0.2 m gap: narrower than the 0.3 m robot
  Fill(&art, 19, 19, 25, 35, '?');
  const ExplorationGrid grid = GridFromArt(art);
  const FrontierSearch s = FindFrontiers(grid, {1.0, 1.0}, Options());
  ASSERT_EQ(s.frontiers.size(), 1u);
  EXPECT_FALSE(s.frontiers.front().reachable);
  EXPECT_EQ(s.reachable, 0);
  // With a 0.6 m gap it is reachable.
  Fill(&art, 7, 12, 20, 20, '.');
  const FrontierSearch wide = FindFrontiers(GridFromArt(art), {1.0, 1.0}, Options());
  EXPECT_EQ(wide.reachable, 1);
}

TEST(FrontiersTest, ARobotInsideTheClearanceMarginIsPlannedFrom) {
  std::vector<std::string> art = Block(12, 40, '#');
  Fill(&art, 1, 10, 1, 38, '.');
  Fill(&art, 0, 0, 10, 30, '?');  // a frontier along the top wall's gap
  const ExplorationGrid grid = GridFromArt(art);
  // 0.05 m from the bottom wall: inside the 0.15 m margin, not on an occupied cell.
  const FrontierSearch s = FindFrontiers(grid, {2.0, 0.15}, Options());
  EXPECT_TRUE(s.start_fits);
  EXPECT_EQ(s.reachable, 1);
  FrontierOptions no_snap = Options();
  no_snap.start_snap_m = 0;
  EXPECT_FALSE(FindFrontiers(grid, {2.0, 0.15}, no_snap).start_fits);
}

TEST(FrontiersTest, AClosedRoomHasNoFrontierAndSmallOnesAreIgnored) {
  std::vector<std::string> art = Block(12, 12, '#');
  Fill(&art, 1, 10, 1, 10, '.');
  EXPECT_TRUE(FindFrontiers(GridFromArt(art), {0.5, 0.5}, Options()).frontiers.empty());
  Fill(&art, 5, 5, 0, 0, '.');  // a one-cell hole to the outside: 1 frontier cell < min_cells
  const FrontierSearch s = FindFrontiers(GridFromArt(art), {0.5, 0.5}, Options());
  EXPECT_TRUE(s.frontiers.empty());
  EXPECT_EQ(s.frontier_cells, 1);
}

TEST(FrontiersTest, OptionsOutOfRangeAreNamed) {
  FrontierOptions o = Options();
  o.sensor_range_m = 0;
  EXPECT_NE(o.Validate().message().find("sensor_range_m"), std::string::npos);
  o = Options();
  o.min_cells = 0;
  EXPECT_NE(o.Validate().message().find("min_cells"), std::string::npos);
  EXPECT_TRUE(Options().Validate().ok());
}

}  // namespace
}  // namespace adit::exploration
