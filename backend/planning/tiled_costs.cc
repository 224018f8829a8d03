#include "backend/planning/tiled_costs.h"

#include <algorithm>
#include <cmath>
#include <set>

#include "backend/map_draw.h"
#include "core/grid_geometry.h"
#include "core/occupancy_grid.h"

namespace adit::backend::planning {
namespace {

constexpr int kBlockCells = 16;

int64_t FloorDiv(int64_t a, int64_t b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }

// Map cells [x0, x1] x [y0, y1] (inclusive) on the map frame's lattice.
struct Box {
  int64_t x0 = 0, y0 = 0, x1 = -1, y1 = -1;
  bool empty() const { return x0 > x1 || y0 > y1; }
  Box Intersect(const Box& o) const {
    return {std::max(x0, o.x0), std::max(y0, o.y0), std::min(x1, o.x1), std::min(y1, o.y1)};
  }
  bool operator==(const Box& o) const {
    return (empty() && o.empty()) || (x0 == o.x0 && y0 == o.y0 && x1 == o.x1 && y1 == o.y1);
  }
};

Box ExtentOf(const core::GridGeometry& g) {
  const core::LatticeCell origin = core::LatticeOrigin(g);
  return {origin.x, origin.y, origin.x + g.width - 1, origin.y + g.height - 1};
}

}  // namespace

TiledCostGrid::TiledCostGrid(const OccupancyCostOptions& options) {
  // The cost of each cell byte, through the same decoding TiledMap::Assemble uses and the same
  // CostFromOccupancy: identical floats to a full rebuild.
  core::OccupancyGridOptions grid_options;
  grid_options.min_log_odds = -map_draw::kMapLogOddsLimit;
  grid_options.max_log_odds = map_draw::kMapLogOddsLimit;
  core::GridGeometry geometry;
  geometry.resolution_m = grid_options.resolution_m;
  geometry.width = 256;
  geometry.height = 1;
  std::vector<uint8_t> bytes(256);
  for (int b = 0; b < 256; ++b) bytes[size_t(b)] = uint8_t(b);
  const CostGrid costs =
      CostFromOccupancy(core::OccupancyGrid::FromBytes(grid_options, geometry, bytes), options);
  for (int b = 0; b < 256; ++b) cost_of_byte_[b] = costs.cost[size_t(b)];
}

absl::StatusOr<core::GridGeometry> TiledCostGrid::GeometryOf(const backend::TiledMap& map,
                                                             int64_t max_cells) {
  // TiledMap::Assemble's geometry for the whole component.
  const double res = map.options().resolution_m;
  core::GridGeometry geometry;
  geometry.resolution_m = res;
  if (!map.Bounds()) return geometry;
  return core::GridCoveringBox(map.Bounds()->first, map.Bounds()->second, res, max_cells,
                               "planning map");
}

namespace {

// The tiles to rewrite: redrawn since `applied` (another object than the one drawn, or gone);
// without a previous grid on the lattice every tile (and the C-space compares its windows).
std::set<backend::TileKey> TilesToRewrite(const backend::TiledMap& map,
                                          const backend::MapTiles& applied, bool same_lattice) {
  std::set<backend::TileKey> rewrite;
  for (const auto& [key, tile] : map.tiles()) {
    if (applied.Get(key) != tile) rewrite.insert(key);
  }
  for (const auto& [key, tile] : applied) {
    if (!map.tiles().count(key)) rewrite.insert(key);
  }
  if (!same_lattice) {
    rewrite.clear();
    for (const auto& [key, tile] : map.tiles()) rewrite.insert(key);
  }
  return rewrite;
}

// The new grid over `extent`: the old grid's cells (`old` over `old_extent`, null for none) where
// it covers them, lethal and unknown elsewhere.
std::shared_ptr<CostGrid> StartGrid(const core::GridGeometry& geometry, const Box& extent,
                                    const CostGrid* old, const Box& old_extent, bool moved) {
  const bool same_lattice = old != nullptr;
  auto grid = std::make_shared<CostGrid>();
  grid->geometry = geometry;
  const size_t n = size_t(geometry.width) * size_t(geometry.height);
  if (same_lattice && !moved) {
    grid->cost = old->cost;
    grid->unknown = old->unknown;
    return grid;
  }
  grid->cost.assign(n, kLethalCost);
  grid->unknown.assign(n, 1);
  const Box overlap = extent.Intersect(old_extent);
  if (same_lattice && !overlap.empty()) {
    const int ow = old->width();
    for (int64_t y = overlap.y0; y <= overlap.y1; ++y) {
      const size_t from = size_t(y - old_extent.y0) * ow + size_t(overlap.x0 - old_extent.x0);
      const size_t to = size_t(y - extent.y0) * geometry.width + size_t(overlap.x0 - extent.x0);
      const size_t len = size_t(overlap.x1 - overlap.x0 + 1);
      std::copy_n(old->cost.begin() + long(from), len, grid->cost.begin() + long(to));
      std::copy_n(old->unknown.begin() + long(from), len, grid->unknown.begin() + long(to));
    }
  }
  return grid;
}

// The tiles (of size s) whose cells inside the grid changed when its extent moved from
// old_extent to extent (the cells that entered it come from their unchanged tiles).
void AddMovedTiles(const Box& extent, const Box& old_extent, int s, std::set<backend::TileKey>* visit) {
  const Box all =
      old_extent.empty()
          ? extent
          : (extent.empty() ? old_extent
                            : Box{std::min(extent.x0, old_extent.x0), std::min(extent.y0, old_extent.y0),
                                  std::max(extent.x1, old_extent.x1), std::max(extent.y1, old_extent.y1)});
  if (all.empty()) return;
  for (int64_t ty = FloorDiv(all.y0, s); ty <= FloorDiv(all.y1, s); ++ty) {
    for (int64_t tx = FloorDiv(all.x0, s); tx <= FloorDiv(all.x1, s); ++tx) {
      const Box cells{tx * s, ty * s, tx * s + s - 1, ty * s + s - 1};
      if (!(cells.Intersect(extent) == cells.Intersect(old_extent))) {
        visit->insert({int32_t(tx), int32_t(ty)});
      }
    }
  }
}

// Writes map tiles' cells into the new grid (`grid` over `extent`) and names, in `update`, the
// blocks of a tile (kBlock² cells) whose costs changed from the old grid (`old` over
// `old_extent`; null: no previous grid on the lattice, every block written is named). A redrawn
// tile whose free cells only changed their probability a little changes nothing for the C-space.
class TileWriter {
 public:
  TileWriter(const backend::TiledMap& map, const float* cost_of_byte, const CostGrid* old,
             const Box& old_extent, CostGrid* grid, const Box& extent, TiledCostUpdate* update)
      : map_(map),
        cost_of_byte_(cost_of_byte),
        old_(old),
        old_extent_(old_extent),
        grid_(grid),
        extent_(extent),
        update_(update),
        s_(map.options().tile_size_cells),
        block_(s_ % kBlockCells == 0 ? kBlockCells : s_),
        blocks_(s_ / block_),
        flagged_(size_t(blocks_) * blocks_) {}

  // Brings the tile's cells in the grid up to date (all of them for a rewritten tile, else the
  // ones that entered the grid) and names its changed blocks.
  void Visit(const backend::TileKey& key, bool rewritten) {
    const bool same_lattice = old_ != nullptr;
    const int s = s_;
    const int64_t ox = int64_t(key.first) * s, oy = int64_t(key.second) * s;
    const Box cells{ox, oy, ox + s - 1, oy + s - 1};
    const Box in_new = cells.Intersect(extent_);
    const Box in_old = same_lattice ? cells.Intersect(old_extent_) : Box{};
    std::fill(flagged_.begin(), flagged_.end(), uint8_t{0});
    if (rewritten) {
      ++update_->tiles_changed;
      if (!in_new.empty()) Write(key, in_new);
    } else if (!in_new.empty()) {
      // Only the entered cells (outside the old box) are written: rows above and below it,
      // and the parts left and right of it.
      for (int64_t y = in_new.y0; y <= in_new.y1; ++y) {
        const bool row_in_old = !in_old.empty() && y >= in_old.y0 && y <= in_old.y1;
        if (!row_in_old) {
          Write(key, Box{in_new.x0, y, in_new.x1, y});
          continue;
        }
        if (in_new.x0 < in_old.x0) Write(key, Box{in_new.x0, y, std::min(in_new.x1, in_old.x0 - 1), y});
        if (in_new.x1 > in_old.x1) Write(key, Box{std::max(in_new.x0, in_old.x1 + 1), y, in_new.x1, y});
      }
    }
    if (same_lattice && !(in_new == in_old)) Left(key, in_old, in_new);
    Report(key);
  }

 private:
  const uint8_t* TileBytes(const backend::TileKey& key) const {
    const backend::MapTile* tile = map_.tiles().Find(key.first, key.second);
    return tile != nullptr && !tile->cells.empty() ? tile->cells.data() : nullptr;
  }

  // Writes the tile's cells inside `box` (map cells) into the new grid, flagging the blocks
  // where a cost differs from what the cell had (the copied old cost, or lethal outside the old
  // grid: exactly the old CostGrid::At). Without a previous grid every block is flagged.
  void Write(const backend::TileKey& key, const Box& box) {
    const bool same_lattice = old_ != nullptr;
    const int s = s_;
    const int64_t ox = int64_t(key.first) * s, oy = int64_t(key.second) * s;
    const uint8_t* bytes = TileBytes(key);
    for (int64_t y = box.y0; y <= box.y1; ++y) {
      const size_t row = size_t(y - extent_.y0) * grid_->geometry.width;
      uint8_t* flags = &flagged_[size_t((y - oy) / block_) * blocks_];
      for (int64_t x = box.x0; x <= box.x1; ++x) {
        const uint8_t b = bytes != nullptr ? bytes[size_t(y - oy) * s + size_t(x - ox)] : 0;
        const size_t c = row + size_t(x - extent_.x0);
        const float cost = cost_of_byte_[b];
        if (grid_->cost[c] != cost || !same_lattice) flags[(x - ox) / block_] = 1;
        grid_->cost[c] = cost;
        grid_->unknown[c] = b == 0;
      }
    }
  }

  // Flags the blocks of the tile's cells that left the grid (in the old box, not in the new
  // one) where the old cost was not lethal (lethal is what the outside of the grid costs).
  void Left(const backend::TileKey& key, const Box& in_old, const Box& in_new) {
    const int s = s_;
    const int64_t ox = int64_t(key.first) * s, oy = int64_t(key.second) * s;
    for (int64_t y = in_old.y0; y <= in_old.y1 && !in_old.empty(); ++y) {
      for (int64_t x = in_old.x0; x <= in_old.x1; ++x) {
        if (x >= in_new.x0 && x <= in_new.x1 && y >= in_new.y0 && y <= in_new.y1) continue;
        const size_t c = size_t(y - old_extent_.y0) * old_->width() + size_t(x - old_extent_.x0);
        if (old_->cost[c] < kLethalCost) flagged_[size_t((y - oy) / block_) * blocks_ + (x - ox) / block_] = 1;
      }
    }
  }

  // Names the flagged blocks of the tile, a run of them along a row as one box.
  void Report(const backend::TileKey& key) {
    const int s = s_;
    const int block = block_, blocks = blocks_;
    const int64_t ox = int64_t(key.first) * s, oy = int64_t(key.second) * s;
    for (int by = 0; by < blocks; ++by) {
      for (int bx = 0; bx < blocks; ++bx) {
        if (!flagged_[size_t(by) * blocks + bx]) continue;
        int run = bx;
        while (run + 1 < blocks && flagged_[size_t(by) * blocks + run + 1]) ++run;
        const int64_t x0 = ox + int64_t(bx) * block, y0 = oy + int64_t(by) * block;
        update_->changed.push_back({int(x0 - extent_.x0), int(y0 - extent_.y0),
                                    int(ox + int64_t(run + 1) * block - 1 - extent_.x0),
                                    int(y0 + block - 1 - extent_.y0)});
        update_->blocks_changed += run - bx + 1;
        bx = run;
      }
    }
  }

  const backend::TiledMap& map_;
  const float* cost_of_byte_;
  const CostGrid* old_;
  const Box old_extent_;
  CostGrid* grid_;
  const Box extent_;
  TiledCostUpdate* update_;
  const int s_;
  const int block_;
  const int blocks_;
  std::vector<uint8_t> flagged_;  // the tile's blocks whose costs changed
};

}  // namespace

absl::StatusOr<TiledCostUpdate> TiledCostGrid::Follow(const backend::TiledMap& map,
                                                      int64_t max_cells) {
  absl::StatusOr<core::GridGeometry> geometry = GeometryOf(map, max_cells);
  if (!geometry.ok()) return geometry.status();
  const int s = map.options().tile_size_cells;
  const bool same_lattice =
      grid_ != nullptr && resolution_m_ == map.options().resolution_m && tile_size_ == s;
  if (!same_lattice) applied_.clear();
  const Box extent = ExtentOf(*geometry);
  const Box old_extent = same_lattice ? ExtentOf(grid_->geometry) : Box{};
  const std::set<backend::TileKey> rewrite = TilesToRewrite(map, applied_, same_lattice);

  TiledCostUpdate update;
  update.version = map.version();
  update.incremental = same_lattice;
  const bool moved = !(extent == old_extent);
  if (same_lattice && rewrite.empty() && !moved) {
    update.grid = grid_;
    return update;
  }
  const CostGrid* old = same_lattice ? grid_.get() : nullptr;
  std::shared_ptr<CostGrid> grid = StartGrid(*geometry, extent, old, old_extent, moved);
  std::set<backend::TileKey> visit = rewrite;
  if (same_lattice && moved) AddMovedTiles(extent, old_extent, s, &visit);
  TileWriter writer(map, cost_of_byte_, old, old_extent, grid.get(), extent, &update);
  for (const backend::TileKey& key : visit) writer.Visit(key, rewrite.count(key) > 0);
  grid_ = std::move(grid);
  resolution_m_ = map.options().resolution_m;
  tile_size_ = s;
  applied_ = map.tiles();
  update.grid = grid_;
  return update;
}

}  // namespace adit::backend::planning
