// core::TiledOccupancyGrid: copies share tiles until written, a write copies one tile, the
// update rule and ray insertion are core::OccupancyGrid's, conversion keeps every known cell.
#include "core/tiled_occupancy_grid.h"

#include <cmath>
#include <numbers>
#include <thread>

#include <gtest/gtest.h>

namespace adit::core {
namespace {

// A 180-beam scan of a square room of half-width `half_m` seen from its centre.
PointCloud2 RoomScan(double half_m) {
  PointCloud2 points;
  for (int b = 0; b < 180; ++b) {
    const double a = -std::numbers::pi + 2 * std::numbers::pi * b / 180.0;
    const double c = std::cos(a), s = std::sin(a);
    const double r = half_m / std::max(std::abs(c), std::abs(s));
    points.push_back(Eigen::Vector2f(float(r * c), float(r * s)));
  }
  return points;
}

TEST(TiledOccupancyGridTest, InsertionMatchesOccupancyGridCellForCell) {
  const OccupancyGridOptions options;
  TiledOccupancyGrid tiled(options);
  OccupancyGrid dense(options);
  const Pose2 pose(1.23, -4.56, 0.3);  // negative cell indices too
  tiled.InsertScan(pose, RoomScan(5.0), {});
  dense.InsertScan(pose, RoomScan(5.0));
  int known = 0;
  for (int y = 0; y < dense.height(); ++y) {
    for (int x = 0; x < dense.width(); ++x) {
      const Eigen::Array2i c = tiled.CellOf(dense.CellCenter(x, y));
      ASSERT_EQ(tiled.IsKnown(c.x(), c.y()), dense.IsKnown(x, y)) << x << " " << y;
      if (!dense.IsKnown(x, y)) continue;
      ++known;
      EXPECT_FLOAT_EQ(tiled.LogOdds(c.x(), c.y()), dense.LogOdds(x, y));
      EXPECT_DOUBLE_EQ(tiled.Probability(c.x(), c.y()), dense.Probability(x, y));
    }
  }
  EXPECT_GT(known, 10000);
  const Eigen::Array2i wall = tiled.CellOf(pose * Eigen::Vector2d(5.0, 0.0));
  EXPECT_GT(tiled.Probability(wall.x(), wall.y()), 0.6);
  const Eigen::Array2i inside = tiled.CellOf(pose.translation());
  EXPECT_LT(tiled.Probability(inside.x(), inside.y()), 0.4);
}

TEST(TiledOccupancyGridTest, FreeRaysAddMissesUpToTheirEndAndNoHit) {
  TiledOccupancyGrid grid;
  grid.InsertScan(Pose2(), {}, {Eigen::Vector2f(2.0f, 0.0f)});
  const Eigen::Array2i end = grid.CellOf({2.01, 0.01});
  EXPECT_TRUE(grid.IsKnown(end.x(), end.y()));
  EXPECT_LT(grid.LogOdds(end.x(), end.y()), 0.f);
  EXPECT_FALSE(grid.IsKnown(end.x() + 2, end.y()));
}

TEST(TiledOccupancyGridTest, CopySharesEveryTileAndAWriteCopiesOnlyThatTile) {
  TiledOccupancyGrid a;
  a.InsertScan(Pose2(), RoomScan(8.0), {});
  const int64_t tiles = a.tile_count();
  ASSERT_GT(tiles, 10);
  TiledOccupancyGrid b = a;
  EXPECT_EQ(TiledOccupancyGrid::SharedBytes({&a, &b}),
            a.FullCopyBytes() + b.FullCopyBytes() - tiles * int64_t(sizeof(TiledOccupancyGrid::Tile)));
  const Eigen::Array2i c = a.CellOf({0.5, 0.5});
  const float before = a.LogOdds(c.x(), c.y());
  b.Update(c.x(), c.y(), 1.0f);
  EXPECT_FLOAT_EQ(a.LogOdds(c.x(), c.y()), before);  // the original is untouched
  EXPECT_FLOAT_EQ(b.LogOdds(c.x(), c.y()), before + 1.0f);
  // Exactly one more tile is held.
  EXPECT_EQ(TiledOccupancyGrid::SharedBytes({&a, &b}),
            a.FullCopyBytes() + b.FullCopyBytes() - (tiles - 1) * int64_t(sizeof(TiledOccupancyGrid::Tile)));
  // A second write to the now private tile copies nothing.
  b.Update(c.x() + 1, c.y(), 1.0f);
  EXPECT_EQ(TiledOccupancyGrid::SharedBytes({&a, &b}),
            a.FullCopyBytes() + b.FullCopyBytes() - (tiles - 1) * int64_t(sizeof(TiledOccupancyGrid::Tile)));
}

TEST(TiledOccupancyGridTest, ThirtyCopiesWithLocalWritesHoldFarLessThanThirtyGrids) {
  TiledOccupancyGrid base;
  base.InsertScan(Pose2(), RoomScan(20.0), {});
  std::vector<TiledOccupancyGrid> copies(30, base);
  for (size_t i = 0; i < copies.size(); ++i) {
    copies[i].InsertScan(Pose2(0.01 * double(i), 0, 0), RoomScan(2.0), {});
  }
  std::vector<const TiledOccupancyGrid*> all;
  int64_t full = 0;
  for (const auto& g : copies) all.push_back(&g), full += g.FullCopyBytes();
  const int64_t held = TiledOccupancyGrid::SharedBytes(all);
  EXPECT_LT(held * 5, full) << held << " of " << full;
}

TEST(TiledOccupancyGridTest, CopiesSharingTilesCanBeWrittenFromTwoThreads) {
  TiledOccupancyGrid base;
  base.InsertScan(Pose2(), RoomScan(6.0), {});
  TiledOccupancyGrid a = base, b = base, a_seq = base, b_seq = base;
  const Pose2 pa(0.3, 0.1, 0.2), pb(-0.2, 0.4, -0.1);
  std::thread ta([&] { for (int k = 0; k < 20; ++k) a.InsertScan(pa, RoomScan(6.0), {}); });
  std::thread tb([&] { for (int k = 0; k < 20; ++k) b.InsertScan(pb, RoomScan(6.0), {}); });
  ta.join();
  tb.join();
  TiledOccupancyGrid fresh;
  fresh.InsertScan(Pose2(), RoomScan(6.0), {});
  for (int k = 0; k < 20; ++k) {
    a_seq.InsertScan(pa, RoomScan(6.0), {});
    b_seq.InsertScan(pb, RoomScan(6.0), {});
  }
  for (int y = -150; y < 150; y += 3) {
    for (int x = -150; x < 150; x += 3) {
      ASSERT_FLOAT_EQ(a.LogOdds(x, y), a_seq.LogOdds(x, y));
      ASSERT_FLOAT_EQ(b.LogOdds(x, y), b_seq.LogOdds(x, y));
      ASSERT_FLOAT_EQ(base.LogOdds(x, y), fresh.LogOdds(x, y));  // the shared original is untouched
    }
  }
}

TEST(TiledOccupancyGridTest, ToOccupancyGridKeepsEveryKnownCell) {
  TiledOccupancyGrid tiled;
  tiled.InsertScan(Pose2(-3.0, 2.0, 1.0), RoomScan(4.0), {});
  const OccupancyGrid dense = tiled.ToOccupancyGrid(/*margin_cells=*/5);
  ASSERT_GT(dense.width(), 0);
  int known = 0;
  for (int y = 0; y < dense.height(); ++y) {
    for (int x = 0; x < dense.width(); ++x) {
      const Eigen::Array2i c = tiled.CellOf(dense.CellCenter(x, y));
      ASSERT_EQ(dense.IsKnown(x, y), tiled.IsKnown(c.x(), c.y()));
      if (!dense.IsKnown(x, y)) continue;
      ++known;
      ASSERT_FLOAT_EQ(dense.LogOdds(x, y), tiled.LogOdds(c.x(), c.y()));
    }
  }
  // Border margin of unknown cells, nothing known outside the box.
  for (int x = 0; x < dense.width(); ++x) EXPECT_FALSE(dense.IsKnown(x, 0));
  EXPECT_GT(known, 5000);
  EXPECT_EQ(TiledOccupancyGrid().ToOccupancyGrid().width(), 0);
}

}  // namespace
}  // namespace adit::core
