#include "backend/planning/tiled_costs.h"

#include <algorithm>
#include <cmath>
#include <set>

#include "absl/strings/str_cat.h"
#include "backend/map_draw.h"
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
  const int64_t x0 = std::llround(g.origin_m.x() / g.resolution_m);
  const int64_t y0 = std::llround(g.origin_m.y() / g.resolution_m);
  return {x0, y0, x0 + g.width - 1, y0 + g.height - 1};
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
  const Eigen::Vector2d lo = map.Bounds()->first, hi = map.Bounds()->second;
  geometry.origin_m = (lo / res).array().floor().matrix() * res;
  const double width = std::ceil((hi.x() - geometry.origin_m.x()) / res) + 1;
  const double height = std::ceil((hi.y() - geometry.origin_m.y()) / res) + 1;
  if (!(width * height <= double(max_cells)) || !(width <= double(max_cells)) ||
      !(height <= double(max_cells))) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "planning map of ", absl::SixDigits(width), "x", absl::SixDigits(height), " cells at ",
        res, " m exceeds the limit of ", max_cells, " cells"));
  }
  geometry.width = int(width);
  geometry.height = int(height);
  return geometry;
}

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

  // The tiles to rewrite: redrawn (another object than the one drawn, or gone).
  std::set<backend::TileKey> rewrite;
  for (const auto& [key, tile] : map.tiles()) {
    if (applied_.Get(key) != tile) rewrite.insert(key);
  }
  for (const auto& [key, tile] : applied_) {
    if (!map.tiles().count(key)) rewrite.insert(key);
  }
  // Without a previous grid every tile is written (and the C-space compares its windows).
  if (!same_lattice) {
    rewrite.clear();
    for (const auto& [key, tile] : map.tiles()) rewrite.insert(key);
  }

  TiledCostUpdate update;
  update.version = map.version();
  update.incremental = same_lattice;
  const bool moved = !(extent == old_extent);
  if (same_lattice && rewrite.empty() && !moved) {
    update.grid = grid_;
    return update;
  }
  auto grid = std::make_shared<CostGrid>();
  grid->geometry = *geometry;
  const size_t n = size_t(geometry->width) * size_t(geometry->height);
  if (same_lattice && !moved) {
    grid->cost = grid_->cost;
    grid->unknown = grid_->unknown;
  } else {
    grid->cost.assign(n, kLethalCost);
    grid->unknown.assign(n, 1);
    const Box overlap = extent.Intersect(old_extent);
    if (same_lattice && !overlap.empty()) {
      const int ow = grid_->width();
      for (int64_t y = overlap.y0; y <= overlap.y1; ++y) {
        const size_t from = size_t(y - old_extent.y0) * ow + size_t(overlap.x0 - old_extent.x0);
        const size_t to = size_t(y - extent.y0) * geometry->width + size_t(overlap.x0 - extent.x0);
        const size_t len = size_t(overlap.x1 - overlap.x0 + 1);
        std::copy_n(grid_->cost.begin() + long(from), len, grid->cost.begin() + long(to));
        std::copy_n(grid_->unknown.begin() + long(from), len, grid->unknown.begin() + long(to));
      }
    }
  }
  auto tile_bytes = [&](const backend::TileKey& key) -> const uint8_t* {
    const backend::MapTile* tile = map.tiles().Find(key.first, key.second);
    return tile != nullptr && !tile->cells.empty() ? tile->cells.data() : nullptr;
  };
  // Changes are named per block of a tile (kBlock² cells) whose costs changed: a redrawn tile
  // whose free cells only changed their probability a little changes nothing for the C-space.
  const int block = s % kBlockCells == 0 ? kBlockCells : s;
  const int blocks = s / block;
  std::vector<uint8_t> flagged(size_t(blocks) * blocks);
  // Writes the tile's cells inside `box` (map cells) into the new grid, flagging the blocks
  // where a cost differs from what the cell had (the copied old cost, or lethal outside the old
  // grid: exactly the old CostGrid::At). Without a previous grid every block is flagged.
  auto write = [&](const backend::TileKey& key, const Box& box) {
    const int64_t ox = int64_t(key.first) * s, oy = int64_t(key.second) * s;
    const uint8_t* bytes = tile_bytes(key);
    for (int64_t y = box.y0; y <= box.y1; ++y) {
      const size_t row = size_t(y - extent.y0) * geometry->width;
      uint8_t* flags = &flagged[size_t((y - oy) / block) * blocks];
      for (int64_t x = box.x0; x <= box.x1; ++x) {
        const uint8_t b = bytes != nullptr ? bytes[size_t(y - oy) * s + size_t(x - ox)] : 0;
        const size_t c = row + size_t(x - extent.x0);
        const float cost = cost_of_byte_[b];
        if (grid->cost[c] != cost || !same_lattice) flags[(x - ox) / block] = 1;
        grid->cost[c] = cost;
        grid->unknown[c] = b == 0;
      }
    }
  };
  // Flags the blocks of the tile's cells that left the grid (in the old box, not in the new
  // one) where the old cost was not lethal (lethal is what the outside of the grid costs).
  auto left = [&](const backend::TileKey& key, const Box& in_old, const Box& in_new) {
    const int64_t ox = int64_t(key.first) * s, oy = int64_t(key.second) * s;
    for (int64_t y = in_old.y0; y <= in_old.y1 && !in_old.empty(); ++y) {
      for (int64_t x = in_old.x0; x <= in_old.x1; ++x) {
        if (x >= in_new.x0 && x <= in_new.x1 && y >= in_new.y0 && y <= in_new.y1) continue;
        const size_t c = size_t(y - old_extent.y0) * grid_->width() + size_t(x - old_extent.x0);
        if (grid_->cost[c] < kLethalCost) flagged[size_t((y - oy) / block) * blocks + (x - ox) / block] = 1;
      }
    }
  };
  auto report = [&](const backend::TileKey& key) {
    const int64_t ox = int64_t(key.first) * s, oy = int64_t(key.second) * s;
    for (int by = 0; by < blocks; ++by) {
      for (int bx = 0; bx < blocks; ++bx) {
        if (!flagged[size_t(by) * blocks + bx]) continue;
        // Merge a run of flagged blocks along the row into one box.
        int run = bx;
        while (run + 1 < blocks && flagged[size_t(by) * blocks + run + 1]) ++run;
        const int64_t x0 = ox + int64_t(bx) * block, y0 = oy + int64_t(by) * block;
        update.changed.push_back({int(x0 - extent.x0), int(y0 - extent.y0),
                                  int(ox + int64_t(run + 1) * block - 1 - extent.x0),
                                  int(y0 + block - 1 - extent.y0)});
        update.blocks_changed += run - bx + 1;
        bx = run;
      }
    }
  };
  const Box all =
      !same_lattice || old_extent.empty()
          ? extent
          : (extent.empty() ? old_extent
                            : Box{std::min(extent.x0, old_extent.x0), std::min(extent.y0, old_extent.y0),
                                  std::max(extent.x1, old_extent.x1), std::max(extent.y1, old_extent.y1)});
  std::set<backend::TileKey> visit = rewrite;
  if (same_lattice && moved && !all.empty()) {
    // A grid that grew or shrank: the cells that entered it come from their (unchanged) tiles.
    for (int64_t ty = FloorDiv(all.y0, s); ty <= FloorDiv(all.y1, s); ++ty) {
      for (int64_t tx = FloorDiv(all.x0, s); tx <= FloorDiv(all.x1, s); ++tx) {
        const Box cells{tx * s, ty * s, tx * s + s - 1, ty * s + s - 1};
        if (!(cells.Intersect(extent) == cells.Intersect(old_extent))) {
          visit.insert({int32_t(tx), int32_t(ty)});
        }
      }
    }
  }
  for (const backend::TileKey& key : visit) {
    const int64_t ox = int64_t(key.first) * s, oy = int64_t(key.second) * s;
    const Box cells{ox, oy, ox + s - 1, oy + s - 1};
    const Box in_new = cells.Intersect(extent);
    const Box in_old = same_lattice ? cells.Intersect(old_extent) : Box{};
    std::fill(flagged.begin(), flagged.end(), uint8_t{0});
    if (rewrite.count(key)) {
      ++update.tiles_changed;
      if (!in_new.empty()) write(key, in_new);
    } else if (!in_new.empty()) {
      // Only the entered cells (outside the old box) are written: rows above and below it,
      // and the parts left and right of it.
      for (int64_t y = in_new.y0; y <= in_new.y1; ++y) {
        const bool row_in_old = !in_old.empty() && y >= in_old.y0 && y <= in_old.y1;
        if (!row_in_old) {
          write(key, Box{in_new.x0, y, in_new.x1, y});
          continue;
        }
        if (in_new.x0 < in_old.x0) write(key, Box{in_new.x0, y, std::min(in_new.x1, in_old.x0 - 1), y});
        if (in_new.x1 > in_old.x1) write(key, Box{std::max(in_new.x0, in_old.x1 + 1), y, in_new.x1, y});
      }
    }
    if (same_lattice && !(in_new == in_old)) left(key, in_old, in_new);
    report(key);
  }
  grid_ = std::move(grid);
  resolution_m_ = map.options().resolution_m;
  tile_size_ = s;
  applied_ = map.tiles();
  update.grid = grid_;
  return update;
}

}  // namespace adit::backend::planning
