#include "core/tiled_occupancy_grid.h"

#include <algorithm>
#include <cmath>

#include "core/grid_line.h"

namespace adit::core {

TiledOccupancyGrid::TiledOccupancyGrid(const OccupancyGridOptions& options)
    : options_(options), inv_resolution_(1.0 / options.resolution_m) {}

double TiledOccupancyGrid::Probability(int ix, int iy) const {
  if (!IsKnown(ix, iy)) return 0.5;
  return 1.0 - 1.0 / (1.0 + std::exp(double(LogOdds(ix, iy))));
}

void TiledOccupancyGrid::Update(int ix, int iy, float delta) {
  Tile* t = MutableTile(ix >> kTileBits, iy >> kTileBits);
  const int i = LocalIndex(ix, iy);
  t->log_odds[i] = std::clamp(t->log_odds[i] + delta, float(options_.min_log_odds),
                              float(options_.max_log_odds));
  t->known[i >> 6] |= uint64_t{1} << (i & 63);
}

void TiledOccupancyGrid::InsertScan(const Pose2& grid_from_sensor, const PointCloud2& returns,
                                    const PointCloud2& free_rays) {
  const Eigen::Array2i origin = CellOf(grid_from_sensor.translation());
  const float miss = float(options_.miss_log_odds), hit = float(options_.hit_log_odds);
  const float lo = float(options_.min_log_odds), hi = float(options_.max_log_odds);
  // The tile of the previous cell is kept: consecutive cells of a ray are mostly in one tile,
  // so the table lookup and the copy-on-write check run once per tile crossing.
  int last_tx = 0, last_ty = 0;
  Tile* tile = nullptr;
  auto update = [&](int x, int y, float delta) {
    const int tx = x >> kTileBits, ty = y >> kTileBits;
    if (tile == nullptr || tx != last_tx || ty != last_ty) {
      tile = MutableTile(tx, ty);
      last_tx = tx, last_ty = ty;
    }
    const int i = LocalIndex(x, y);
    tile->log_odds[i] = std::clamp(tile->log_odds[i] + delta, lo, hi);
    tile->known[i >> 6] |= uint64_t{1} << (i & 63);
  };
  std::vector<Eigen::Array2i> ends;
  ends.reserve(returns.size());
  for (const Point2& p : returns) {
    ends.push_back(CellOf(grid_from_sensor * p.cast<double>()));
    TraceLine(origin, ends.back(), [&](int x, int y, bool last) {
      if (!last) update(x, y, miss);
    });
  }
  for (const Point2& p : free_rays) {
    TraceLine(origin, CellOf(grid_from_sensor * p.cast<double>()),
              [&](int x, int y, bool) { update(x, y, miss); });
  }
  for (const Eigen::Array2i& e : ends) update(e.x(), e.y(), hit);
}

OccupancyGrid TiledOccupancyGrid::ToOccupancyGrid(int margin_cells) const {
  int min_x = 0, min_y = 0, max_x = -1, max_y = -1;
  bool any = false;
  for (const auto& [key, t] : tiles_) {
    for (int i = 0; i < kTileCells; ++i) {
      if (!((t->known[i >> 6] >> (i & 63)) & 1u)) continue;
      const int x = key.first * kTileSize + (i & (kTileSize - 1));
      const int y = key.second * kTileSize + (i >> kTileBits);
      if (!any) {
        min_x = max_x = x, min_y = max_y = y, any = true;
      } else {
        min_x = std::min(min_x, x), max_x = std::max(max_x, x);
        min_y = std::min(min_y, y), max_y = std::max(max_y, y);
      }
    }
  }
  GridGeometry geometry;
  geometry.resolution_m = options_.resolution_m;
  if (!any) return OccupancyGrid(options_, geometry);
  min_x -= margin_cells, min_y -= margin_cells, max_x += margin_cells, max_y += margin_cells;
  geometry.origin_m = options_.resolution_m * Eigen::Vector2d(min_x, min_y);
  geometry.width = max_x - min_x + 1;
  geometry.height = max_y - min_y + 1;
  OccupancyGrid grid(options_, geometry);
  for (int y = min_y; y <= max_y; ++y) {
    for (int x = min_x; x <= max_x; ++x) {
      if (IsKnown(x, y)) grid.SetLogOdds(x - min_x, y - min_y, LogOdds(x, y));
    }
  }
  return grid;
}

int64_t TiledOccupancyGrid::tile_count() const { return int64_t(tiles_.size()); }

int64_t TiledOccupancyGrid::FullCopyBytes() const {
  return tile_count() * int64_t(sizeof(Tile)) + tiles_.TableBytes();
}

int64_t TiledOccupancyGrid::SharedBytes(const std::vector<const TiledOccupancyGrid*>& grids) {
  std::vector<const TileTable<Tile>*> tables;
  tables.reserve(grids.size());
  for (const TiledOccupancyGrid* g : grids) tables.push_back(&g->tiles_);
  return TileTable<Tile>::SharedBytes(tables);
}

}  // namespace adit::core
