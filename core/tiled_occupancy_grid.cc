#include "core/tiled_occupancy_grid.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <unordered_set>

#include "core/grid_line.h"

namespace adit::core {

namespace {
constexpr int kGrowMarginTiles = 2;  // extra tiles on each side when the table grows
}  // namespace

TiledOccupancyGrid::TiledOccupancyGrid(const OccupancyGridOptions& options)
    : options_(options), inv_resolution_(1.0 / options.resolution_m) {}

double TiledOccupancyGrid::Probability(int ix, int iy) const {
  if (!IsKnown(ix, iy)) return 0.5;
  return 1.0 - 1.0 / (1.0 + std::exp(double(LogOdds(ix, iy))));
}

TiledOccupancyGrid::Tile* TiledOccupancyGrid::MutableTile(int tx, int ty) {
  int cx = tx - tile_x0_, cy = ty - tile_y0_;
  if (cx < 0 || cy < 0 || cx >= tiles_x_ || cy >= tiles_y_) {
    const int x0 = tiles_x_ == 0 ? tx - kGrowMarginTiles : std::min(tile_x0_, tx - kGrowMarginTiles);
    const int y0 = tiles_y_ == 0 ? ty - kGrowMarginTiles : std::min(tile_y0_, ty - kGrowMarginTiles);
    const int x1 = tiles_x_ == 0 ? tx + kGrowMarginTiles + 1
                                 : std::max(tile_x0_ + tiles_x_, tx + kGrowMarginTiles + 1);
    const int y1 = tiles_y_ == 0 ? ty + kGrowMarginTiles + 1
                                 : std::max(tile_y0_ + tiles_y_, ty + kGrowMarginTiles + 1);
    std::vector<std::shared_ptr<Tile>> grown(size_t(x1 - x0) * size_t(y1 - y0));
    for (int y = 0; y < tiles_y_; ++y) {
      for (int x = 0; x < tiles_x_; ++x) {
        grown[size_t(y + tile_y0_ - y0) * size_t(x1 - x0) + size_t(x + tile_x0_ - x0)] =
            std::move(tiles_[size_t(y) * size_t(tiles_x_) + size_t(x)]);
      }
    }
    tiles_ = std::move(grown);
    tile_x0_ = x0, tile_y0_ = y0, tiles_x_ = x1 - x0, tiles_y_ = y1 - y0;
    cx = tx - tile_x0_, cy = ty - tile_y0_;
  }
  std::shared_ptr<Tile>& slot = tiles_[size_t(cy) * size_t(tiles_x_) + size_t(cx)];
  if (slot == nullptr) {
    slot = std::make_shared<Tile>();
  } else if (slot.use_count() != 1) {
    slot = std::make_shared<Tile>(*slot);  // copy on write: the other holders keep the original
  } else {
    // Sole holder: pairs with the release of the other holders' reference drops, so their reads
    // of this tile happen before our writes.
    std::atomic_thread_fence(std::memory_order_acquire);
  }
  return slot.get();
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
  for (int cy = 0; cy < tiles_y_; ++cy) {
    for (int cx = 0; cx < tiles_x_; ++cx) {
      const Tile* t = tiles_[size_t(cy) * size_t(tiles_x_) + size_t(cx)].get();
      if (t == nullptr) continue;
      for (int i = 0; i < kTileCells; ++i) {
        if (!((t->known[i >> 6] >> (i & 63)) & 1u)) continue;
        const int x = (cx + tile_x0_) * kTileSize + (i & (kTileSize - 1));
        const int y = (cy + tile_y0_) * kTileSize + (i >> kTileBits);
        if (!any) {
          min_x = max_x = x, min_y = max_y = y, any = true;
        } else {
          min_x = std::min(min_x, x), max_x = std::max(max_x, x);
          min_y = std::min(min_y, y), max_y = std::max(max_y, y);
        }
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

int64_t TiledOccupancyGrid::tile_count() const {
  return std::count_if(tiles_.begin(), tiles_.end(), [](const auto& t) { return t != nullptr; });
}

int64_t TiledOccupancyGrid::FullCopyBytes() const {
  return tile_count() * int64_t(sizeof(Tile)) + int64_t(tiles_.size() * sizeof(tiles_[0]));
}

int64_t TiledOccupancyGrid::SharedBytes(const std::vector<const TiledOccupancyGrid*>& grids) {
  std::unordered_set<const Tile*> distinct;
  int64_t bytes = 0;
  for (const TiledOccupancyGrid* g : grids) {
    bytes += int64_t(g->tiles_.size() * sizeof(g->tiles_[0]));
    for (const auto& t : g->tiles_) {
      if (t != nullptr) distinct.insert(t.get());
    }
  }
  return bytes + int64_t(distinct.size()) * int64_t(sizeof(Tile));
}

}  // namespace adit::core
