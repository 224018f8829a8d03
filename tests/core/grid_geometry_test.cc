#include "core/grid_geometry.h"

#include <cmath>
#include <limits>
#include <string>

#include <gtest/gtest.h>

namespace adit::core {
namespace {

TEST(GridCoveringBoxTest, OriginOnTheLatticeAndTheBoxInside) {
  const absl::StatusOr<GridGeometry> g =
      GridCoveringBox(Eigen::Vector2d(0.12, -0.31), Eigen::Vector2d(1.07, 0.52), 0.1, 1000, "map");
  ASSERT_TRUE(g.ok()) << g.status();
  EXPECT_EQ(g->resolution_m, 0.1);
  EXPECT_NEAR(g->origin_m.x(), 0.1, 1e-12);
  EXPECT_NEAR(g->origin_m.y(), -0.4, 1e-12);
  EXPECT_EQ(g->width, 11);   // ⌈(1.07 − 0.1) / 0.1⌉ + 1
  EXPECT_EQ(g->height, 11);  // ⌈(0.52 + 0.4) / 0.1⌉ + 1
  // Both corners fall in a cell of the grid.
  for (const Eigen::Vector2d& p : {Eigen::Vector2d(0.12, -0.31), Eigen::Vector2d(1.07, 0.52)}) {
    const Eigen::Vector2d cell = ((p - g->origin_m) / g->resolution_m).array().floor();
    EXPECT_GE(cell.x(), 0);
    EXPECT_GE(cell.y(), 0);
    EXPECT_LT(cell.x(), g->width);
    EXPECT_LT(cell.y(), g->height);
  }
}

TEST(GridCoveringBoxTest, UpperCornerOnACellBorderGetsItsCell) {
  const absl::StatusOr<GridGeometry> g =
      GridCoveringBox(Eigen::Vector2d(0, 0), Eigen::Vector2d(2, 1), 0.5, 1000, "map");
  ASSERT_TRUE(g.ok()) << g.status();
  EXPECT_EQ(g->origin_m, Eigen::Vector2d(0, 0));
  EXPECT_EQ(g->width, 5);
  EXPECT_EQ(g->height, 3);
}

TEST(GridCoveringBoxTest, APointGetsTheCellsAroundItsCorner) {
  // Inside a cell: the rule's extra column and row (⌈0.7⌉ + 1 = 2).
  const absl::StatusOr<GridGeometry> inside =
      GridCoveringBox(Eigen::Vector2d(-3.3, 7.7), Eigen::Vector2d(-3.3, 7.7), 1.0, 4, "map");
  ASSERT_TRUE(inside.ok()) << inside.status();
  EXPECT_EQ(inside->origin_m, Eigen::Vector2d(-4, 7));
  EXPECT_EQ(inside->width, 2);
  EXPECT_EQ(inside->height, 2);
  // On a lattice corner: one cell.
  const absl::StatusOr<GridGeometry> corner =
      GridCoveringBox(Eigen::Vector2d(-3, 7), Eigen::Vector2d(-3, 7), 1.0, 1, "map");
  ASSERT_TRUE(corner.ok()) << corner.status();
  EXPECT_EQ(corner->origin_m, Eigen::Vector2d(-3, 7));
  EXPECT_EQ(corner->width, 1);
  EXPECT_EQ(corner->height, 1);
}

TEST(GridCoveringBoxTest, MoreCellsThanTheCapAreRefusedNamingTheGrid) {
  // 10 x 10 cells: fits a cap of 100, not of 99.
  const Eigen::Vector2d lo(0, 0), hi(9, 9);
  const absl::StatusOr<GridGeometry> fits = GridCoveringBox(lo, hi, 1.0, 100, "map");
  ASSERT_TRUE(fits.ok()) << fits.status();
  EXPECT_EQ(fits->width, 10);
  EXPECT_EQ(fits->height, 10);
  const absl::StatusOr<GridGeometry> g = GridCoveringBox(lo, hi, 1.0, 99, "planning map");
  ASSERT_EQ(g.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_EQ(std::string(g.status().message()),
            "planning map of 10x10 cells at 1 m exceeds the limit of 99 cells");
}

TEST(GridCoveringBoxTest, SizesBeyondIntAreRefusedNotWrapped) {
  // A far-flung box at a tiny resolution: one side alone is beyond int.
  const absl::StatusOr<GridGeometry> wide =
      GridCoveringBox(Eigen::Vector2d(0, 0), Eigen::Vector2d(1e9, 0), 1e-3, int64_t{64} << 20, "map");
  EXPECT_EQ(wide.status().code(), absl::StatusCode::kResourceExhausted);
  // A product beyond int64 while each side fits the cap.
  const absl::StatusOr<GridGeometry> big =
      GridCoveringBox(Eigen::Vector2d(0, 0), Eigen::Vector2d(1e5, 1e5), 1.0, int64_t{1} << 20, "map");
  EXPECT_EQ(big.status().code(), absl::StatusCode::kResourceExhausted);
}

TEST(GridCoveringBoxTest, NotANumberIsRefused) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(GridCoveringBox(Eigen::Vector2d(nan, 0), Eigen::Vector2d(1, 1), 0.1, 1000, "map")
                .status()
                .code(),
            absl::StatusCode::kResourceExhausted);
}

TEST(LatticeOriginTest, IsTheOriginInCells) {
  GridGeometry g;
  g.resolution_m = 0.05;
  g.origin_m = Eigen::Vector2d(-12.35, 4.0);
  const LatticeCell c = LatticeOrigin(g);
  EXPECT_EQ(c.x, -247);
  EXPECT_EQ(c.y, 80);
  // Exact for every origin GridCoveringBox lays out.
  for (double lo = -50.0; lo <= 50.0; lo += 0.37) {
    const absl::StatusOr<GridGeometry> covering =
        GridCoveringBox(Eigen::Vector2d(lo, -lo), Eigen::Vector2d(lo + 1, 1 - lo), 0.05, 1 << 20, "map");
    ASSERT_TRUE(covering.ok());
    const LatticeCell o = LatticeOrigin(*covering);
    EXPECT_EQ(double(o.x), std::floor(lo / 0.05));
    EXPECT_EQ(double(o.y), std::floor(-lo / 0.05));
  }
}

}  // namespace
}  // namespace adit::core
