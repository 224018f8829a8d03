// The cost grid followed tile by tile from a tiled global map is the grid a full rebuild makes
// (CostFromOccupancy of the assembled map), and the C-space updated from the changed tiles only
// equals a C-space built from scratch on the same map, as the map grows, changes and shrinks.
#include "backend/planning/tiled_costs.h"

#include <random>

#include <gtest/gtest.h>

#include "backend/global_map.h"

namespace adit::backend::planning {
namespace {

// A 3 m x 2 m submap (0.05 m cells): free inside, a wall along its top edge, a post, a strip
// of unknown cells and a few greys (seeded).
void AddRoom(MapSnapshot* snapshot, int64_t index, const core::Pose2& pose, uint32_t seed) {
  auto submap = std::make_shared<core::Submap>();
  submap->id = core::SubmapId{0, index};
  submap->grid_geometry.resolution_m = 0.05;
  submap->grid_geometry.origin_m = Eigen::Vector2d(-1.5, -1.0);
  submap->grid_geometry.width = 60;
  submap->grid_geometry.height = 40;
  std::mt19937 rng(seed);
  std::vector<uint8_t> cells(60 * 40);
  for (int y = 0; y < 40; ++y) {
    for (int x = 0; x < 60; ++x) {
      uint8_t& c = cells[size_t(y) * 60 + x];
      c = uint8_t(5 + rng() % 20);                                 // free
      if (y >= 37) c = 250;                                        // wall
      if (x >= 28 && x < 31 && y >= 18 && y < 21) c = 240;         // post
      if (x < 2) c = 0;                                            // unknown strip
      if (rng() % 50 == 0) c = uint8_t(60 + rng() % 100);          // greys
    }
  }
  submap->grid_cells = core::GridCells(std::move(cells));
  snapshot->submaps[submap->id] = submap;
  snapshot->submap_poses[submap->id] = pose;
}

backend::TiledMapOptions Tiles() {
  backend::TiledMapOptions options;
  options.tile_size_cells = 32;  // many map tiles on a small scene
  options.redraw_fraction_of_cell = 0;
  return options;
}

FootprintOptions Footprint() {
  FootprintOptions fp;
  fp.length_m = 0.3;
  fp.width_m = 0.2;
  fp.wheel_bar_width_m = 0.05;
  fp.clearance_m = 0.05;
  return fp;
}

constexpr int kBins = 8;
constexpr int kCSpaceTile = 16;

// The followed grid equals CostFromOccupancy of the map cut from the tiles (whose cells are
// AssembleGlobalMap's, byte for byte: tiled_map_test), and has AssembleGlobalMap's geometry.
void ExpectFullRebuildGrid(const MapSnapshot& snapshot, const TiledMap& tiled,
                           const CostGrid& grid) {
  const absl::StatusOr<core::OccupancyGrid> cut = tiled.Assemble(std::nullopt, std::nullopt);
  ASSERT_TRUE(cut.ok()) << cut.status();
  GlobalMapOptions options;
  options.component = 0;
  const absl::StatusOr<core::OccupancyGrid> assembled = AssembleGlobalMap(snapshot, options);
  ASSERT_TRUE(assembled.ok()) << assembled.status();
  ASSERT_EQ(grid.geometry, assembled->geometry());
  const CostGrid full = CostFromOccupancy(*cut);
  ASSERT_EQ(grid.geometry, full.geometry);
  ASSERT_EQ(grid.cost, full.cost);
  ASSERT_EQ(grid.unknown, full.unknown);
}

// Every pose cost of `incremental` equals that of a C-space built from scratch on `grid`.
void ExpectSameAsFresh(CSpace* incremental, const std::shared_ptr<const CostGrid>& grid) {
  CSpace fresh(Footprint(), kBins, kCSpaceTile);
  fresh.Update(grid, 1);
  int lethal = 0, free = 0;
  for (int iy = 0; iy < grid->height(); ++iy) {
    for (int ix = 0; ix < grid->width(); ++ix) {
      for (int b = 0; b < kBins; ++b) {
        const uint8_t c = fresh.Cost(ix, iy, b);
        ASSERT_EQ(incremental->Cost(ix, iy, b), c) << "cell " << ix << "," << iy << " bin " << b;
        lethal += c == CSpace::kLethal;
        free += c == 0;
      }
    }
  }
  EXPECT_GT(lethal, 0);
  EXPECT_GT(free, 0);
}

TEST(TiledCostGrid, FollowsTheMapTileByTileAsAFullRebuildWould) {
  MapSnapshot snapshot;
  snapshot.version = 1;
  AddRoom(&snapshot, 0, core::Pose2(0, 0, 0), 1);
  AddRoom(&snapshot, 1, core::Pose2(2.6, 0.3, 0.2), 2);
  AddRoom(&snapshot, 2, core::Pose2(-1.1, -1.7, -0.4), 3);
  snapshot.robot_component = RobotComponents(snapshot);
  TiledMapBuilder builder(Tiles(), 0);
  TiledCostGrid costs;
  CSpace cspace(Footprint(), kBins, kCSpaceTile);

  std::shared_ptr<const TiledMap> tiled = builder.Update(snapshot);
  absl::StatusOr<TiledCostUpdate> update = costs.Follow(*tiled);
  ASSERT_TRUE(update.ok()) << update.status();
  EXPECT_FALSE(update->incremental);  // the first grid: nothing to compare with
  ExpectFullRebuildGrid(snapshot, *tiled, *update->grid);
  cspace.Update(update->grid, 1);
  cspace.BuildAll();

  // v2: a room added beyond the map's box (it grows), one moved by a few cells.
  snapshot.version = 2;
  AddRoom(&snapshot, 3, core::Pose2(5.4, 1.0, 0.1), 4);
  snapshot.submap_poses[{0, 2}] = core::Pose2(-1.0, -1.75, -0.4);
  snapshot.robot_component = RobotComponents(snapshot);
  tiled = builder.Update(snapshot);
  update = costs.Follow(*tiled);
  ASSERT_TRUE(update.ok()) << update.status();
  EXPECT_TRUE(update->incremental);
  EXPECT_GT(update->tiles_changed, 0);
  EXPECT_LT(update->tiles_changed, int64_t(tiled->tiles().size()));
  ExpectFullRebuildGrid(snapshot, *tiled, *update->grid);
  cspace.Update(update->grid, 2, update->changed);
  const int64_t before = cspace.tiles_built();
  cspace.BuildAll();
  CSpace full(Footprint(), kBins, kCSpaceTile);
  full.Update(update->grid, 2);
  full.BuildAll();
  EXPECT_GT(cspace.tiles_built() - before, 0);
  EXPECT_LT(cspace.tiles_built() - before, full.tiles_built());  // the untouched part is kept
  ExpectSameAsFresh(&cspace, update->grid);

  // v3: the room at the far corner removed (the box shrinks).
  snapshot.version = 3;
  snapshot.submaps.erase({0, 2});
  snapshot.submap_poses.erase({0, 2});
  snapshot.robot_component = RobotComponents(snapshot);
  tiled = builder.Update(snapshot);
  update = costs.Follow(*tiled);
  ASSERT_TRUE(update.ok()) << update.status();
  EXPECT_TRUE(update->incremental);
  ExpectFullRebuildGrid(snapshot, *tiled, *update->grid);
  cspace.Update(update->grid, 3, update->changed);
  ExpectSameAsFresh(&cspace, update->grid);

  // The same map again: nothing to rewrite, the same grid.
  const std::shared_ptr<const CostGrid> same = update->grid;
  update = costs.Follow(*tiled);
  ASSERT_TRUE(update.ok());
  EXPECT_EQ(update->tiles_changed, 0);
  EXPECT_EQ(update->grid, same);
  EXPECT_TRUE(update->changed.empty());
}

TEST(TiledCostGrid, NamingTooFewChangedCellsWouldShowInTheComparison) {
  // The check above can fail: a C-space told that nothing changed keeps stale tiles.
  MapSnapshot snapshot;
  snapshot.version = 1;
  AddRoom(&snapshot, 0, core::Pose2(0, 0, 0), 1);
  snapshot.robot_component = RobotComponents(snapshot);
  TiledMapBuilder builder(Tiles(), 0);
  TiledCostGrid costs;
  auto first = costs.Follow(*builder.Update(snapshot));
  ASSERT_TRUE(first.ok());
  CSpace cspace(Footprint(), kBins, kCSpaceTile);
  cspace.Update(first->grid, 1);
  cspace.BuildAll();
  snapshot.version = 2;
  snapshot.submap_poses[{0, 0}] = core::Pose2(0.3, 0.2, 0.3);
  auto second = costs.Follow(*builder.Update(snapshot));
  ASSERT_TRUE(second.ok());
  ASSERT_TRUE(second->incremental);
  ASSERT_FALSE(second->changed.empty());
  cspace.Update(second->grid, 2, {});  // wrongly: nothing changed
  CSpace fresh(Footprint(), kBins, kCSpaceTile);
  fresh.Update(second->grid, 2);
  int differ = 0;
  for (int iy = 0; iy < second->grid->height(); ++iy) {
    for (int ix = 0; ix < second->grid->width(); ++ix) {
      differ += cspace.Cost(ix, iy, 0) != fresh.Cost(ix, iy, 0);
    }
  }
  EXPECT_GT(differ, 0);
}

}  // namespace
}  // namespace adit::backend::planning
