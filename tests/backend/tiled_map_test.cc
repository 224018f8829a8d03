// The tiled global map gives the cells AssembleGlobalMap gives, redraws only the tiles that
// changed (sharing the others with the previous version), and clears the tiles a component lost.
// The decoded-cells cache is bounded, survives a full redraw and gives the same tiles; the
// submap drawing's per-row span clipping finds every cell a brute-force scan finds.
#include "backend/tiled_map.h"

#include <random>

#include <gtest/gtest.h>

#include "backend/global_map.h"
#include "backend/map_draw.h"

namespace adit::backend {
namespace {

// A 2 m x 1.5 m submap (0.05 m cells) of seeded random cells, some unknown.
void AddSubmap(MapSnapshot* snapshot, int32_t robot, int64_t index, const core::Pose2& pose,
               uint32_t seed) {
  auto submap = std::make_shared<core::Submap>();
  submap->id = core::SubmapId{robot, index};
  submap->grid_geometry.resolution_m = 0.05;
  submap->grid_geometry.origin_m = Eigen::Vector2d(-1.0, -0.5);
  submap->grid_geometry.width = 40;
  submap->grid_geometry.height = 30;
  std::mt19937 rng(seed);
  std::vector<uint8_t> cells(40 * 30);
  for (uint8_t& c : cells) c = (rng() % 4 == 0) ? 0 : uint8_t(1 + rng() % 255);
  submap->grid_cells = core::GridCells(std::move(cells));
  snapshot->submaps[submap->id] = submap;
  snapshot->submap_poses[submap->id] = pose;
}

MapSnapshot Scene() {
  MapSnapshot snapshot;
  snapshot.version = 1;
  AddSubmap(&snapshot, 0, 0, core::Pose2(0, 0, 0), 1);
  AddSubmap(&snapshot, 0, 1, core::Pose2(1.3, 0.4, 0.3), 2);
  AddSubmap(&snapshot, 0, 2, core::Pose2(-2.2, -1.1, -1.2), 3);  // negative tile indices
  AddSubmap(&snapshot, 0, 3, core::Pose2(0.7, -0.9, 2.5), 4);
  snapshot.robot_component = RobotComponents(snapshot);
  return snapshot;
}

TiledMapOptions SmallTiles() {
  TiledMapOptions options;
  options.resolution_m = 0.05;
  options.tile_size_cells = 16;  // many tiles on a small scene
  options.redraw_fraction_of_cell = 0;
  return options;
}

// The tiled map's cut equals AssembleGlobalMap's map: geometry and every cell's byte.
void ExpectSameAsAssembled(const MapSnapshot& snapshot, const TiledMap& tiled,
                           std::optional<Eigen::Vector2d> lo = std::nullopt,
                           std::optional<Eigen::Vector2d> hi = std::nullopt) {
  GlobalMapOptions options;
  options.resolution_m = tiled.options().resolution_m;
  options.component = tiled.component();
  options.region_min_m = lo;
  options.region_max_m = hi;
  const absl::StatusOr<core::OccupancyGrid> expected = AssembleGlobalMap(snapshot, options);
  ASSERT_TRUE(expected.ok()) << expected.status();
  const absl::StatusOr<core::OccupancyGrid> cut = tiled.Assemble(lo, hi);
  ASSERT_TRUE(cut.ok()) << cut.status();
  EXPECT_EQ(cut->geometry(), expected->geometry());
  const std::vector<uint8_t> a = cut->ToBytes(), b = expected->ToBytes();
  ASSERT_EQ(a.size(), b.size());
  int64_t known = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    ASSERT_EQ(a[i], b[i]) << "cell " << i % cut->width() << "," << i / cut->width();
    known += a[i] != 0;
  }
  if (!a.empty()) {
    EXPECT_GT(known, 0);
  }
}

TEST(TiledMapTest, CutsTheCellsAssembleGlobalMapDraws) {
  const MapSnapshot snapshot = Scene();
  TiledMapBuilder builder(SmallTiles(), 0);
  const std::shared_ptr<const TiledMap> tiled = builder.Update(snapshot);
  EXPECT_EQ(tiled->version(), 1u);
  EXPECT_GT(tiled->tiles().size(), 20u);
  EXPECT_TRUE(tiled->tiles().count(TileKey(-4, -3)));  // the submap at (-2.2, -1.1)
  ExpectSameAsAssembled(snapshot, *tiled);
  ExpectSameAsAssembled(snapshot, *tiled, Eigen::Vector2d(-1.23, -0.77), Eigen::Vector2d(0.91, 1.3));
  // A region beyond the map: empty, like AssembleGlobalMap.
  ExpectSameAsAssembled(snapshot, *tiled, Eigen::Vector2d(40, 40), Eigen::Vector2d(41, 41));
  // The cell budget is checked before anything is cut.
  EXPECT_EQ(tiled->Assemble(std::nullopt, std::nullopt, 100).status().code(),
            absl::StatusCode::kResourceExhausted);
}

// A coarse map sampled from the tiles against AssembleGlobalMap at that resolution: the same
// geometry always; for an odd factor the same cells; for an even one the cells of the snapshot
// with every submap moved by half a tile cell down and to the left (drawn in its own geometry
// and compared cell by cell on the lattice; outside it the sampled map is unknown).
void ExpectCoarseAsDocumented(const MapSnapshot& snapshot, const TiledMap& tiled, int factor,
                              std::optional<Eigen::Vector2d> lo = std::nullopt,
                              std::optional<Eigen::Vector2d> hi = std::nullopt) {
  const double f = tiled.options().resolution_m, r = factor * f;
  GlobalMapOptions options;
  options.resolution_m = r;
  options.component = tiled.component();
  options.region_min_m = lo;
  options.region_max_m = hi;
  const absl::StatusOr<core::OccupancyGrid> plain = AssembleGlobalMap(snapshot, options);
  ASSERT_TRUE(plain.ok()) << plain.status();
  const absl::StatusOr<core::OccupancyGrid> coarse = tiled.AssembleCoarse(factor, r, lo, hi);
  ASSERT_TRUE(coarse.ok()) << coarse.status();
  EXPECT_EQ(coarse->geometry(), plain->geometry());
  MapSnapshot moved = snapshot;
  if (factor % 2 == 0) {
    for (auto& [id, pose] : moved.submap_poses) pose = core::Pose2(-0.5 * f, -0.5 * f, 0) * pose;
  }
  const absl::StatusOr<core::OccupancyGrid> expected = AssembleGlobalMap(moved, options);
  ASSERT_TRUE(expected.ok()) << expected.status();
  const std::vector<uint8_t> a = coarse->ToBytes(), b = expected->ToBytes();
  const auto lattice = [&](const core::OccupancyGrid& g) {
    return std::make_pair(std::llround(g.geometry().origin_m.x() / r),
                          std::llround(g.geometry().origin_m.y() / r));
  };
  const auto [ax, ay] = lattice(*coarse);
  const auto [bx, by] = lattice(*expected);
  int64_t known = 0, compared = 0;
  for (int y = 0; y < coarse->height(); ++y) {
    for (int x = 0; x < coarse->width(); ++x) {
      const uint8_t got = a[size_t(y) * coarse->width() + x];
      known += got != 0;
      const int64_t ex = ax + x - bx, ey = ay + y - by;
      if (ex < 0 || ey < 0 || ex >= expected->width() || ey >= expected->height()) {
        ASSERT_EQ(got, 0) << "cell " << x << "," << y << " outside the moved map";
        continue;
      }
      ++compared;
      ASSERT_EQ(got, b[size_t(ey) * expected->width() + size_t(ex)]) << "cell " << x << "," << y;
    }
  }
  if (!a.empty()) {
    EXPECT_GT(known, 0);
    EXPECT_GT(compared, int64_t(a.size()) * 9 / 10);
  }
}

TEST(TiledMapTest, SamplesCoarserMapsFromTheTilesAsDocumented) {
  const MapSnapshot snapshot = Scene();
  TiledMapBuilder builder(SmallTiles(), 0);
  const std::shared_ptr<const TiledMap> tiled = builder.Update(snapshot);
  for (int factor : {2, 3, 4, 5}) {
    SCOPED_TRACE(factor);
    ExpectCoarseAsDocumented(snapshot, *tiled, factor);
    ExpectCoarseAsDocumented(snapshot, *tiled, factor, Eigen::Vector2d(-1.23, -0.77),
                             Eigen::Vector2d(0.91, 1.3));
    ExpectCoarseAsDocumented(snapshot, *tiled, factor, Eigen::Vector2d(40, 40), Eigen::Vector2d(41, 41));
  }
  // An even factor is not the plain map: the half-cell shift shows in some cells.
  GlobalMapOptions options;
  options.resolution_m = 0.1;
  const absl::StatusOr<core::OccupancyGrid> plain = AssembleGlobalMap(snapshot, options);
  const absl::StatusOr<core::OccupancyGrid> coarse = tiled->AssembleCoarse(2, 0.1, std::nullopt, std::nullopt);
  ASSERT_TRUE(plain.ok() && coarse.ok());
  EXPECT_NE(plain->ToBytes(), coarse->ToBytes());
  // Which resolutions qualify, and the refusals.
  EXPECT_EQ(TileResolutionFactor(0.05, 0.1), 2);
  EXPECT_EQ(TileResolutionFactor(0.05, 0.15), 3);
  EXPECT_EQ(TileResolutionFactor(0.05, 0.05), std::nullopt);
  EXPECT_EQ(TileResolutionFactor(0.05, 0.07), std::nullopt);
  EXPECT_EQ(TileResolutionFactor(0.05, 0.025), std::nullopt);
  EXPECT_EQ(tiled->AssembleCoarse(2, 0.15, std::nullopt, std::nullopt).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(tiled->AssembleCoarse(2, 0.1, std::nullopt, std::nullopt, 100).status().code(),
            absl::StatusCode::kResourceExhausted);
}

TEST(TiledMapTest, RedrawsOnlyTheTilesThatChanged) {
  MapSnapshot snapshot = Scene();
  TiledMapBuilder builder(SmallTiles(), 0);
  const std::shared_ptr<const TiledMap> first = builder.Update(snapshot);
  EXPECT_EQ(builder.last_stats().submaps_changed, 4);
  EXPECT_EQ(builder.Update(snapshot), first);  // same version: nothing to do

  // A new submap far away: only the tiles under it are drawn; the others are the same objects.
  snapshot.version = 2;
  AddSubmap(&snapshot, 0, 4, core::Pose2(10, 10, 0.1), 5);
  const std::shared_ptr<const TiledMap> second = builder.Update(snapshot);
  EXPECT_EQ(builder.last_stats().submaps_changed, 1);
  EXPECT_EQ(builder.last_stats().submaps_drawn, 1);
  EXPECT_LE(builder.last_stats().tiles_redrawn, 9);
  int64_t shared = 0;
  for (const auto& [key, tile] : first->tiles()) shared += second->tiles().at(key) == tile;
  EXPECT_EQ(shared, int64_t(first->tiles().size()));
  EXPECT_EQ(second->ChangedSince(1).size(), size_t(builder.last_stats().tiles_redrawn));
  EXPECT_EQ(second->ChangedSince(0).size(), second->tiles().size());
  for (const auto& tile : second->ChangedSince(1)) EXPECT_EQ(tile->version, 2u);
  ExpectSameAsAssembled(snapshot, *second);

  // One submap moved by 1 cm: its old and new tiles are redrawn, and the cut is still exact.
  snapshot.version = 3;
  snapshot.submap_poses[core::SubmapId{0, 1}] = core::Pose2(1.31, 0.4, 0.3);
  const std::shared_ptr<const TiledMap> third = builder.Update(snapshot);
  EXPECT_EQ(builder.last_stats().submaps_changed, 1);
  EXPECT_GT(builder.last_stats().tiles_redrawn, 0);
  EXPECT_LT(builder.last_stats().tiles_redrawn, int64_t(third->tiles().size()));
  ExpectSameAsAssembled(snapshot, *third);
}

TEST(TiledMapTest, MotionBelowTheThresholdKeepsTheTiles) {
  MapSnapshot snapshot = Scene();
  TiledMapOptions options = SmallTiles();
  options.redraw_fraction_of_cell = 0.25;  // 12.5 mm at 5 cm cells
  TiledMapBuilder builder(options, 0);
  const std::shared_ptr<const TiledMap> first = builder.Update(snapshot);
  snapshot.version = 2;
  snapshot.submap_poses[core::SubmapId{0, 1}] = core::Pose2(1.305, 0.4, 0.3);  // 5 mm
  const std::shared_ptr<const TiledMap> second = builder.Update(snapshot);
  EXPECT_EQ(builder.last_stats().submaps_changed, 0);
  EXPECT_EQ(builder.last_stats().tiles_redrawn, 0);
  EXPECT_EQ(second->version(), 2u);
  EXPECT_TRUE(second->ChangedSince(1).empty());
  snapshot.version = 3;
  snapshot.submap_poses[core::SubmapId{0, 1}] = core::Pose2(1.32, 0.4, 0.3);  // 20 mm
  builder.Update(snapshot);
  EXPECT_EQ(builder.last_stats().submaps_changed, 1);
}

TEST(TiledMapTest, ClearsTheTilesOfSubmapsThatLeftTheComponent) {
  // Robot 1's submap is drawn into robot 0's map while an active inter-robot constraint joins
  // them; when the join is undone, its tiles are emptied (with the new version) or redrawn.
  MapSnapshot snapshot = Scene();
  AddSubmap(&snapshot, 1, 0, core::Pose2(6, 0, 0), 9);
  Constraint join;
  join.from = core::SubmapId{0, 0};
  join.to = core::SubmapId{1, 0};
  join.from_to = core::Pose2(6, 0, 0);
  join.type = ConstraintType::kInterRobot;
  snapshot.constraints.push_back(join);
  snapshot.robot_component = RobotComponents(snapshot);
  ASSERT_EQ(snapshot.ComponentOf(1), 0);
  TiledMapBuilder builder(SmallTiles(), 0);
  const std::shared_ptr<const TiledMap> joined = builder.Update(snapshot);
  ExpectSameAsAssembled(snapshot, *joined);
  const size_t tiles_joined = joined->tiles().size();

  snapshot.version = 2;
  snapshot.constraints.back().status = ConstraintStatus::kRejected;
  snapshot.robot_component = RobotComponents(snapshot);
  ASSERT_EQ(snapshot.ComponentOf(1), 1);
  const std::shared_ptr<const TiledMap> split = builder.Update(snapshot);
  EXPECT_EQ(builder.last_stats().submaps_changed, 1);
  EXPECT_EQ(split->tiles().size(), tiles_joined);  // the emptied tiles stay, empty
  int64_t emptied = 0;
  for (const auto& tile : split->ChangedSince(1)) {
    EXPECT_EQ(tile->version, 2u);
    emptied += tile->cells.empty();
  }
  EXPECT_GT(emptied, 0);
  ExpectSameAsAssembled(snapshot, *split);
}


// Every submap moved beyond the threshold (a loop closure): all tiles are redrawn.
void MoveAll(MapSnapshot* snapshot, double dx) {
  ++snapshot->version;
  for (auto& [id, pose] : snapshot->submap_poses) pose = core::Pose2(pose.x() + dx, pose.y(), pose.theta());
}

TEST(TiledMapTest, TheDecodedCellsCacheSurvivesAFullRedrawAndGivesTheSameTiles) {
  MapSnapshot snapshot = Scene();
  DecodedCellsCache cache(size_t{1} << 20);
  TiledMapBuilder cached(SmallTiles(), 0, &cache), plain(SmallTiles(), 0);
  for (int round = 0; round < 3; ++round) {
    const std::shared_ptr<const TiledMap> a = cached.Update(snapshot);
    const std::shared_ptr<const TiledMap> b = plain.Update(snapshot);
    ASSERT_EQ(a->tiles().size(), b->tiles().size());
    for (const auto& [key, tile] : a->tiles()) {
      ASSERT_EQ(tile->cells, b->tiles().at(key)->cells) << key.first << "," << key.second;
      EXPECT_EQ(tile->compressed, b->tiles().at(key)->compressed);
    }
    ExpectSameAsAssembled(snapshot, *a);
    for (const auto& [key, tile] : a->tiles()) {  // every drawn tile is new
      if (!tile->cells.empty()) EXPECT_EQ(tile->version, snapshot.version);
    }
    MoveAll(&snapshot, 0.3);
  }
  // Each of the 4 submaps was inflated once; every other draw of the 3 full redraws was a hit.
  const DecodedCellsCache::Stats stats = cache.stats();
  EXPECT_EQ(stats.misses, 4);
  EXPECT_GT(stats.hits, 3 * 4 - 4);
  EXPECT_EQ(stats.entries, 4u);
  EXPECT_EQ(stats.bytes, 4u * 40 * 30);
}

TEST(DecodedCellsCacheTest, IsBoundedKeepsWhatAPassUsesAndDecodesAReplacedSubmapAgain) {
  MapSnapshot snapshot = Scene();  // 4 submaps of 1200 cells
  std::vector<std::shared_ptr<const core::Submap>> submaps;
  for (const auto& [id, submap] : snapshot.submaps) submaps.push_back(submap);
  DecodedCellsCache cache(2 * 1200 + 100);  // room for two
  uint64_t pass = cache.BeginPass();
  const auto first = cache.Get(submaps[0], pass);
  EXPECT_EQ(*first, submaps[0]->grid_cells.Decode());
  EXPECT_EQ(cache.Get(submaps[0], pass), first);  // a hit: the same cells
  cache.Get(submaps[1], pass);
  // A third in the same pass: both held entries were used in it, so it is decoded, not kept.
  EXPECT_EQ(*cache.Get(submaps[2], pass), submaps[2]->grid_cells.Decode());
  DecodedCellsCache::Stats stats = cache.stats();
  EXPECT_EQ(stats.hits, 1);
  EXPECT_EQ(stats.misses, 2 + 1);
  EXPECT_EQ(stats.not_kept, 1);
  EXPECT_EQ(stats.entries, 2u);
  EXPECT_LE(stats.bytes, cache.max_bytes());
  // A new pass may evict: the least recently used (submap 0's... used twice, last before 1's).
  pass = cache.BeginPass();
  cache.Get(submaps[1], pass);  // used in this pass: stays
  cache.Get(submaps[3], pass);  // evicts submap 0
  stats = cache.stats();
  EXPECT_EQ(stats.evictions, 1);
  EXPECT_EQ(stats.entries, 2u);
  EXPECT_LE(stats.bytes, cache.max_bytes());
  cache.Get(submaps[1], pass);
  EXPECT_EQ(cache.stats().hits, 3);
  // A submap replaced under the same id (other cells) is not answered from the old entry.
  auto replaced = std::make_shared<core::Submap>(*submaps[3]);
  replaced->grid_cells = core::GridCells(std::vector<uint8_t>(1200, 7));
  EXPECT_EQ(*cache.Get(replaced, pass), std::vector<uint8_t>(1200, 7));
  // Entries of submaps nobody holds any more are dropped.
  submaps.clear();
  snapshot.submaps.clear();
  replaced.reset();
  cache.DropExpired();
  EXPECT_EQ(cache.stats().entries, 0u);
  EXPECT_EQ(cache.stats().bytes, 0u);
}

TEST(MapDrawTest, TheRowSpanFindsEveryCellABruteForceScanFinds) {
  // Random submap poses (every rotation, off-lattice positions) and lattice windows: the drawn
  // cells and values equal those of a scan of every cell of the window.
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> pos(-3, 3), angle(-3.2, 3.2);
  core::GridGeometry g;
  g.resolution_m = 0.05;
  g.origin_m = Eigen::Vector2d(-1.0, -0.5);
  g.width = 40;
  g.height = 30;
  std::vector<uint8_t> cells(40 * 30);
  for (uint8_t& c : cells) c = (rng() % 4 == 0) ? 0 : uint8_t(1 + rng() % 255);
  const std::array<float, 256>& log_odds = map_draw::LogOddsOfByte();
  for (int trial = 0; trial < 200; ++trial) {
    const core::Pose2 pose(pos(rng), pos(rng), trial % 10 == 0 ? 0.0 : angle(rng));
    const double res = trial % 3 == 0 ? 0.05 : 0.037;
    const int64_t x0 = int64_t(rng() % 120) - 90, y0 = int64_t(rng() % 120) - 90;
    const int64_t x1 = x0 + 80, y1 = y0 + 80;
    std::map<std::pair<int64_t, int64_t>, float> drawn, expected;
    map_draw::DrawSubmap(pose, g, cells.data(), res, x0, y0, x1, y1,
                         [&](int64_t x, int64_t y, float v) { drawn[{x, y}] = v; });
    const core::Pose2 inv = pose.inverse();
    for (int64_t y = y0; y <= y1; ++y) {
      for (int64_t x = x0; x <= x1; ++x) {
        const Eigen::Vector2d c =
            (inv * Eigen::Vector2d((double(x) + 0.5) * res, (double(y) + 0.5) * res) - g.origin_m) /
            g.resolution_m;
        // Cells within 1e-9 of a submap cell's edge may go either way in rounding: skipped.
        const double fx = c.x() - std::floor(c.x()), fy = c.y() - std::floor(c.y());
        if (fx < 1e-9 || fx > 1 - 1e-9 || fy < 1e-9 || fy > 1 - 1e-9) {
          drawn.erase({x, y});
          continue;
        }
        if (!(c.x() >= 0 && c.y() >= 0 && c.x() < g.width && c.y() < g.height)) continue;
        const uint8_t byte = cells[size_t(c.y()) * g.width + size_t(c.x())];
        if (byte != 0) expected[{x, y}] = log_odds[byte];
      }
    }
    ASSERT_EQ(drawn, expected) << "trial " << trial;
  }
}

}  // namespace
}  // namespace adit::backend
