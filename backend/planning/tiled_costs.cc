#include "backend/planning/tiled_costs.h"

#include <algorithm>
#include <cmath>
#include <set>

#include "absl/strings/str_cat.h"
#include "backend/map_draw.h"
#include "core/occupancy_grid.h"

namespace adit::backend::planning {
namespace {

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
    const auto it = applied_.find(key);
    if (it == applied_.end() || it->second != tile) rewrite.insert(key);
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
    const auto it = map.tiles().find(key);
    return it != map.tiles().end() && !it->second->cells.empty() ? it->second->cells.data()
                                                                  : nullptr;
  };
  // Writes the tile's cells inside `box` (map cells) into the new grid; true when one of them
  // is not lethal (it differs from a cell outside the grid).
  auto write = [&](const backend::TileKey& key, const Box& box) {
    const int64_t ox = int64_t(key.first) * s, oy = int64_t(key.second) * s;
    const uint8_t* bytes = tile_bytes(key);
    bool passable = false;
    for (int64_t y = box.y0; y <= box.y1; ++y) {
      const size_t row = size_t(y - extent.y0) * geometry->width;
      for (int64_t x = box.x0; x <= box.x1; ++x) {
        const uint8_t b = bytes != nullptr ? bytes[size_t(y - oy) * s + size_t(x - ox)] : 0;
        const size_t c = row + size_t(x - extent.x0);
        grid->cost[c] = cost_of_byte_[b];
        grid->unknown[c] = b == 0;
        passable |= cost_of_byte_[b] < kLethalCost;
      }
    }
    return passable;
  };
  auto report = [&](const backend::TileKey& key) {
    const int64_t ox = int64_t(key.first) * s, oy = int64_t(key.second) * s;
    update.changed.push_back({int(ox - extent.x0), int(oy - extent.y0), int(ox + s - 1 - extent.x0),
                              int(oy + s - 1 - extent.y0)});
    ++update.tiles_changed;
  };
  for (const backend::TileKey& key : rewrite) {
    const int64_t ox = int64_t(key.first) * s, oy = int64_t(key.second) * s;
    const Box inside = Box{ox, oy, ox + s - 1, oy + s - 1}.Intersect(extent);
    if (!inside.empty()) write(key, inside);
    report(key);
  }
  // A grid that grew or shrank: the cells that entered it come from their (unchanged) tiles,
  // and a tile changed for the C-space only where a cell that entered or left is not lethal
  // (an unknown cell costs what the outside of the grid costs).
  if (same_lattice && moved) {
    const Box all{std::min(extent.empty() ? old_extent.x0 : extent.x0,
                           old_extent.empty() ? extent.x0 : old_extent.x0),
                  std::min(extent.empty() ? old_extent.y0 : extent.y0,
                           old_extent.empty() ? extent.y0 : old_extent.y0),
                  std::max(extent.x1, old_extent.x1), std::max(extent.y1, old_extent.y1)};
    for (int64_t ty = FloorDiv(all.y0, s); ty <= FloorDiv(all.y1, s) && !all.empty(); ++ty) {
      for (int64_t tx = FloorDiv(all.x0, s); tx <= FloorDiv(all.x1, s); ++tx) {
        const backend::TileKey key{int32_t(tx), int32_t(ty)};
        if (rewrite.count(key)) continue;
        const Box cells{tx * s, ty * s, tx * s + s - 1, ty * s + s - 1};
        const Box in_new = cells.Intersect(extent), in_old = cells.Intersect(old_extent);
        if (in_new == in_old) continue;
        bool changed = false;
        // Entered: in the new box, outside the old one (at most four strips; written cell by
        // cell through 1-row boxes for simplicity).
        for (int64_t y = in_new.y0; y <= in_new.y1 && !in_new.empty(); ++y) {
          for (int64_t x = in_new.x0; x <= in_new.x1; ++x) {
            if (x >= in_old.x0 && x <= in_old.x1 && y >= in_old.y0 && y <= in_old.y1) {
              x = in_old.x1;  // skip the overlap
              continue;
            }
            changed |= write(key, Box{x, y, x, y});
          }
        }
        // Left: in the old box, outside the new one.
        for (int64_t y = in_old.y0; y <= in_old.y1 && !in_old.empty() && !changed; ++y) {
          for (int64_t x = in_old.x0; x <= in_old.x1; ++x) {
            if (x >= in_new.x0 && x <= in_new.x1 && y >= in_new.y0 && y <= in_new.y1) {
              x = in_new.x1;
              continue;
            }
            const size_t c = size_t(y - old_extent.y0) * grid_->width() + size_t(x - old_extent.x0);
            if (grid_->cost[c] < kLethalCost) {
              changed = true;
              break;
            }
          }
        }
        if (changed) report(key);
      }
    }
  }
  grid_ = std::move(grid);
  resolution_m_ = map.options().resolution_m;
  tile_size_ = s;
  applied_ = map.tiles();
  update.grid = grid_;
  return update;
}

}  // namespace adit::backend::planning
