#include "backend/planning/cspace.h"

#include <gtest/gtest.h>

#include "planning_test_util.h"

namespace adit::backend::planning {
namespace {

using testing::Fill;
using testing::FreeGrid;

FootprintOptions Narrow() {
  FootprintOptions fp;
  fp.length_m = 0.6;
  fp.width_m = 0.3;
  fp.wheel_bar_width_m = 0.06;
  fp.clearance_m = 0.1;
  return fp;
}

TEST(FootprintKernels, HeavierUnderTheWheelBarsThanBetween) {
  FootprintOptions fp = Narrow();
  fp.wheel_weight = 4;
  FootprintKernels kernels(fp, 64, 0.05);
  ASSERT_EQ(kernels.heading_bins(), 64);
  auto weight_at = [&](int bin, int dx, int dy) {
    for (const KernelCell& k : kernels.Kernel(bin)) {
      if (k.dx == dx && k.dy == dy) return k.weight;
    }
    return 0.0f;
  };
  // Heading 0: wheel bars at |y| in [0.09, 0.15] m, i.e. dy = ±2, ±3.
  EXPECT_EQ(weight_at(0, 0, 3), 4.0f);
  EXPECT_EQ(weight_at(0, 4, -2), 4.0f);
  EXPECT_EQ(weight_at(0, 0, 0), 1.0f);   // between the wheels
  // Clearance ring: 0.1 m + half a cell diagonal (0.035 m) around the rectangle.
  EXPECT_EQ(weight_at(0, 0, 5), 1.0f);   // 0.25 m < 0.15 + 0.135
  EXPECT_EQ(weight_at(0, 0, 6), 0.0f);   // 0.30 m: beyond
  EXPECT_EQ(weight_at(0, 8, 0), 1.0f);   // ahead, 0.4 m < 0.3 + 0.135
  EXPECT_EQ(weight_at(0, 9, 0), 0.0f);
  // Heading bin 16 (π/2) is the same kernel turned by 90°.
  EXPECT_EQ(weight_at(16, -3, 0), 4.0f);
  EXPECT_EQ(weight_at(16, 0, 8), 1.0f);
  EXPECT_EQ(weight_at(16, 6, 0), 0.0f);
}

// A wall along y at x = 2 with a 0.6 m gap: the 0.3 m wide robot (+0.1 m clearance each side)
// fits through only when aligned with the gap; crosswise its 0.6 m length does not.
TEST(CSpace, GapWideEnoughOnlyWhenAlignedWithIt) {
  CostGrid grid = FreeGrid(4, 2);
  Fill(&grid, 1.95, 0, 2.05, 0.7);
  Fill(&grid, 1.95, 1.3, 2.05, 2);
  CSpace cspace(Narrow(), 64);
  cspace.Update(std::make_shared<CostGrid>(grid), 1);
  const Eigen::Array2i c = grid.CellOf({2.0, 1.0});
  const int n = cspace.heading_bins();
  EXPECT_LT(cspace.Cost(c.x(), c.y(), 0), CSpace::kLethal);       // heading 0, through the gap
  EXPECT_LT(cspace.Cost(c.x(), c.y(), n / 2), CSpace::kLethal);   // heading π, reversing through
  EXPECT_EQ(cspace.Cost(c.x(), c.y(), n / 4), CSpace::kLethal);   // crosswise
  EXPECT_EQ(cspace.Cost(c.x(), c.y(), 3 * n / 4), CSpace::kLethal);
  int free_bins = 0;
  for (int b = 0; b < n; ++b) free_bins += cspace.Cost(c.x(), c.y(), b) < CSpace::kLethal;
  EXPECT_GT(free_bins, 2);
  EXPECT_LT(free_bins, n / 2);  // only headings close to the gap's direction
  EXPECT_LT(cspace.MinCost(c.x(), c.y()), CSpace::kLethal);
  // In the open, every heading fits; against the wall, none does.
  const Eigen::Array2i open = grid.CellOf({1.0, 1.0});
  for (int b = 0; b < n; ++b) EXPECT_EQ(cspace.Cost(open.x(), open.y(), b), 0) << b;
  const Eigen::Array2i wall = grid.CellOf({2.0, 0.4});
  EXPECT_EQ(cspace.MinCost(wall.x(), wall.y()), CSpace::kLethal);
}

TEST(CSpace, OutsideTheMapIsLethal) {
  CSpace cspace(Narrow(), 16);
  cspace.Update(std::make_shared<CostGrid>(FreeGrid(2, 2)), 1);
  EXPECT_EQ(cspace.CostAt(-1, 1, 0), CSpace::kLethal);
  EXPECT_EQ(cspace.CostAt(0.1, 1, 0), CSpace::kLethal);  // the footprint sticks out of the map
  EXPECT_EQ(cspace.CostAt(1, 1, 0), 0);
}

// The fast paths (inscribed / circumscribed squares) agree with the kernel everywhere.
TEST(CSpace, FastPathsAgreeWithTheKernel) {
  CostGrid grid = FreeGrid(3, 3);
  Fill(&grid, 1.0, 1.0, 1.2, 2.0);
  Fill(&grid, 2.0, 0.5, 2.5, 0.6, 0.3f);
  CSpace cspace(Narrow(), 16);
  cspace.Update(std::make_shared<CostGrid>(grid), 1);
  const FootprintKernels& kernels = cspace.kernels();
  for (int iy = 0; iy < grid.height(); iy += 3) {
    for (int ix = 0; ix < grid.width(); ix += 3) {
      for (int b = 0; b < 16; b += 5) {
        float m = 0;
        for (const KernelCell& k : kernels.Kernel(b)) m = std::max(m, k.weight * grid.At(ix + k.dx, iy + k.dy));
        const uint8_t expected = m >= 1 ? CSpace::kLethal : uint8_t(std::round(m * 254));
        ASSERT_EQ(cspace.Cost(ix, iy, b), expected) << ix << "," << iy << " bin " << b;
      }
    }
  }
}

TEST(CSpace, MapUpdateRebuildsOnlyTheChangedTiles) {
  CostGrid grid = FreeGrid(12.8, 12.8);  // 256 x 256 cells: 4 x 4 tiles of 64
  Fill(&grid, 3, 3, 3.5, 9);
  CSpace cspace(Narrow(), 16, 64);
  cspace.Update(std::make_shared<CostGrid>(grid), 1);
  cspace.BuildAll();
  EXPECT_EQ(cspace.tiles_built(), 16);
  // Same map, new version: nothing to rebuild.
  cspace.Update(std::make_shared<CostGrid>(grid), 2);
  cspace.BuildAll();
  EXPECT_EQ(cspace.tiles_built(), 16);
  // One obstacle in the middle of tile (2, 2): only that tile changes.
  CostGrid changed = grid;
  Fill(&changed, 8.0, 8.0, 8.1, 8.1);
  cspace.Update(std::make_shared<CostGrid>(changed), 3);
  cspace.BuildAll();
  EXPECT_EQ(cspace.tiles_built(), 17);
  EXPECT_EQ(cspace.version(), 3u);
  EXPECT_EQ(cspace.CostAt(8.05, 8.05, 0), CSpace::kLethal);
  // The map grows by one tile to the left (origin moves by 64 cells): old tiles are kept except
  // those whose window now reaches new cells (the column along the old left border).
  CostGrid grown = FreeGrid(16, 12.8);
  grown.geometry.origin_m = {-3.2, 0};
  for (int iy = 0; iy < changed.height(); ++iy) {
    for (int ix = 0; ix < changed.width(); ++ix) {
      grown.cost[grown.Index(ix + 64, iy)] = changed.cost[changed.Index(ix, iy)];
    }
  }
  cspace.Update(std::make_shared<CostGrid>(grown), 4);
  cspace.BuildAll();
  EXPECT_EQ(cspace.tiles_built(), 17 + 4 + 4);  // the new column + the old left column
  EXPECT_EQ(cspace.CostAt(8.05, 8.05, 0), CSpace::kLethal);
}

}  // namespace
}  // namespace adit::backend::planning
