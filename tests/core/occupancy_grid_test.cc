#include "core/occupancy_grid.h"

#include <gtest/gtest.h>

namespace adit::core {
namespace {

// A laser at the origin looking along +x at a wall 2 m away, 11 beams spread ±0.05 rad.
OccupancyGrid GridWithWall() {
  OccupancyGrid grid(OccupancyGridOptions{.resolution_m = 0.05});
  PointCloud2 points;
  for (int i = -5; i <= 5; ++i) points.emplace_back(2.0f, 0.02f * float(i));
  for (int k = 0; k < 3; ++k) grid.InsertScan(Pose2(0.0, 0.0, 0.0), points);
  return grid;
}

TEST(OccupancyGridTest, RayInsertionMarksWallOccupiedFreeBeforeUnknownElsewhere) {
  const OccupancyGrid grid = GridWithWall();
  const Eigen::Array2i wall = grid.CellOf({2.01, 0.0});
  ASSERT_TRUE(grid.Contains(wall.x(), wall.y()));
  EXPECT_TRUE(grid.IsKnown(wall.x(), wall.y()));
  EXPECT_GT(grid.Probability(wall.x(), wall.y()), 0.85);
  for (double x : {0.1, 0.5, 1.0, 1.5, 1.9}) {
    const Eigen::Array2i c = grid.CellOf({x, 0.0});
    EXPECT_TRUE(grid.IsKnown(c.x(), c.y())) << x;
    EXPECT_LT(grid.Probability(c.x(), c.y()), 0.3) << x;
  }
  // Behind the wall, beside the rays and behind the sensor: unknown.
  for (const Eigen::Vector2d& p : {Eigen::Vector2d(2.5, 0.0), Eigen::Vector2d(1.0, 1.0),
                                  Eigen::Vector2d(-1.0, 0.0)}) {
    const Eigen::Array2i c = grid.CellOf(p);
    ASSERT_TRUE(grid.Contains(c.x(), c.y()));
    EXPECT_FALSE(grid.IsKnown(c.x(), c.y()));
    EXPECT_DOUBLE_EQ(grid.Probability(c.x(), c.y()), 0.5);
  }
}

TEST(OccupancyGridTest, ByteEncodingRoundTripsKnownAndUnknownCells) {
  const OccupancyGrid grid = GridWithWall();
  const std::vector<uint8_t> bytes = grid.ToBytes();
  ASSERT_EQ(bytes.size(), size_t(grid.width()) * size_t(grid.height()));
  const OccupancyGrid back = OccupancyGrid::FromBytes(grid.options(), grid.geometry(), bytes);
  EXPECT_EQ(back.geometry(), grid.geometry());
  EXPECT_EQ(back.ToBytes(), bytes);
  for (int iy = 0; iy < grid.height(); ++iy) {
    for (int ix = 0; ix < grid.width(); ++ix) {
      ASSERT_EQ(back.IsKnown(ix, iy), grid.IsKnown(ix, iy));
      ASSERT_NEAR(back.Probability(ix, iy), grid.Probability(ix, iy), 0.5 / 254 + 1e-6);
    }
  }
}

TEST(OccupancyGridTest, GrowingKeepsContentsAtTheSameWorldPositions) {
  OccupancyGrid grid = GridWithWall();
  const Eigen::Vector2d wall(2.01, 0.0), free(1.0, 0.0);
  const double p_wall = grid.Probability(grid.CellOf(wall).x(), grid.CellOf(wall).y());
  const double p_free = grid.Probability(grid.CellOf(free).x(), grid.CellOf(free).y());
  const GridGeometry before = grid.geometry();
  grid.EnsureContains({-20.0, -15.0}, {30.0, 12.0});
  EXPECT_GT(grid.width(), before.width);
  EXPECT_GT(grid.height(), before.height);
  EXPECT_LE(grid.geometry().origin_m.x(), -20.0);
  const Eigen::Array2i w = grid.CellOf(wall), f = grid.CellOf(free);
  EXPECT_DOUBLE_EQ(grid.Probability(w.x(), w.y()), p_wall);
  EXPECT_DOUBLE_EQ(grid.Probability(f.x(), f.y()), p_free);
  const Eigen::Array2i far = grid.CellOf({25.0, 10.0});
  EXPECT_FALSE(grid.IsKnown(far.x(), far.y()));
}

}  // namespace
}  // namespace adit::core
