// The global map draws one connected component of the graph: the largest by default (ties to the
// smallest id), or the one asked for; an active inter-robot constraint joins two robots' submaps
// into one map.
#include "backend/global_map.h"

#include <gtest/gtest.h>

namespace adit::backend {
namespace {

// A 1 m x 1 m submap (10 x 10 cells at 0.1 m, every cell free) of `robot` at x = `x_m`.
void AddSubmap(MapSnapshot* snapshot, int32_t robot, int64_t index, double x_m) {
  auto submap = std::make_shared<core::Submap>();
  submap->id = core::SubmapId{robot, index};
  submap->grid_geometry.resolution_m = 0.1;
  submap->grid_geometry.origin_m = Eigen::Vector2d(0, 0);
  submap->grid_geometry.width = 10;
  submap->grid_geometry.height = 10;
  submap->grid_cells = core::GridCells(std::vector<uint8_t>(100, 20));
  snapshot->submaps[submap->id] = submap;
  snapshot->submap_poses[submap->id] = core::Pose2(x_m, 0, 0);
}

double WidthM(const core::OccupancyGrid& grid) { return grid.width() * grid.resolution_m(); }

TEST(GlobalMapTest, DrawsOneComponentTheLargestByDefault) {
  MapSnapshot snapshot;
  EXPECT_EQ(LargestComponent(snapshot), -1);
  EXPECT_EQ(AssembleGlobalMap(snapshot)->width(), 0);  // empty map
  // Robot 0: two submaps at x = 0 and 1 m. Robot 1: one submap at x = 50 m of its own frame.
  AddSubmap(&snapshot, 0, 0, 0.0);
  AddSubmap(&snapshot, 0, 1, 1.0);
  AddSubmap(&snapshot, 1, 0, 50.0);
  snapshot.robot_component = RobotComponents(snapshot);
  EXPECT_EQ(snapshot.ComponentOf(1), 1);
  EXPECT_EQ(LargestComponent(snapshot), 0);

  GlobalMapOptions options;
  options.resolution_m = 0.1;
  absl::StatusOr<core::OccupancyGrid> map = AssembleGlobalMap(snapshot, options);
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_NEAR(WidthM(*map), 2.0, 0.25);  // robot 0's two submaps only
  EXPECT_NEAR(map->geometry().origin_m.x(), 0.0, 0.15);

  options.component = 1;
  map = AssembleGlobalMap(snapshot, options);
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_NEAR(WidthM(*map), 1.0, 0.25);
  EXPECT_NEAR(map->geometry().origin_m.x(), 50.0, 0.15);

  options.component = 7;  // no such component: nothing to draw
  map = AssembleGlobalMap(snapshot, options);
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_EQ(map->width(), 0);
}

TEST(GlobalMapTest, TiesGoToTheSmallestComponentId) {
  MapSnapshot snapshot;
  AddSubmap(&snapshot, 2, 0, 0.0);
  AddSubmap(&snapshot, 5, 0, 10.0);
  snapshot.robot_component = RobotComponents(snapshot);
  EXPECT_EQ(LargestComponent(snapshot), 2);
}

TEST(GlobalMapTest, AnActiveInterRobotConstraintJoinsTheRobotsIntoOneMap) {
  MapSnapshot snapshot;
  AddSubmap(&snapshot, 0, 0, 0.0);
  AddSubmap(&snapshot, 0, 1, 1.0);
  AddSubmap(&snapshot, 1, 0, 50.0);
  Constraint c;
  c.from = core::SubmapId{0, 1};
  c.to = core::SubmapId{1, 0};
  c.from_to = core::Pose2(49.0, 0, 0);
  c.type = ConstraintType::kInterRobot;
  c.status = ConstraintStatus::kRejected;
  snapshot.constraints.push_back(c);
  snapshot.robot_component = RobotComponents(snapshot);
  EXPECT_FALSE(snapshot.SameFrame(0, 1));  // a rejected constraint joins nothing

  snapshot.constraints.back().status = ConstraintStatus::kActive;
  snapshot.robot_component = RobotComponents(snapshot);
  EXPECT_TRUE(snapshot.SameFrame(0, 1));
  GlobalMapOptions options;
  options.resolution_m = 0.5;
  options.component = 0;
  absl::StatusOr<core::OccupancyGrid> map = AssembleGlobalMap(snapshot, options);
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_NEAR(WidthM(*map), 51.0, 1.0);
}

TEST(GlobalMapTest, SizesBeyondTheCellLimitAreRefusedNeverOverflowed) {
  MapSnapshot snapshot;
  AddSubmap(&snapshot, 0, 0, 0.0);
  AddSubmap(&snapshot, 0, 1, 1.0);
  snapshot.robot_component = RobotComponents(snapshot);
  GlobalMapOptions options;
  options.resolution_m = 1e-9;  // 2e9 x 1e9 cells: more than an int per side
  absl::StatusOr<core::GridGeometry> geometry = GlobalMapGeometry(snapshot, options);
  EXPECT_EQ(geometry.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_NE(std::string(geometry.status().message()).find("2e+09x1e+09 cells"), std::string::npos)
      << geometry.status();  // not "-2147483647x-2147483647"
  EXPECT_EQ(AssembleGlobalMap(snapshot, options).status().code(),
            absl::StatusCode::kResourceExhausted);

  // A thin region at a fine resolution: within the limit, the submaps mostly outside it.
  options.resolution_m = 1e-5;
  options.region_min_m = Eigen::Vector2d(0.5, 0.5);
  options.region_max_m = Eigen::Vector2d(0.5 + 1e-3, 0.5 + 1e-3);
  geometry = GlobalMapGeometry(snapshot, options);
  ASSERT_TRUE(geometry.ok()) << geometry.status();
  EXPECT_NEAR(geometry->width, 101, 1);
  absl::StatusOr<core::OccupancyGrid> map = AssembleGlobalMap(snapshot, options);
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_EQ(map->width(), geometry->width);
  EXPECT_TRUE(map->IsKnown(50, 50));
}

}  // namespace
}  // namespace adit::backend
