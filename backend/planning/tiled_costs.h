// The planning cost grid of a tiled global map (backend::TiledMap, the live view's tiles), kept
// current tile by tile: a new map version rewrites only the cells of the tiles that were redrawn
// (the tiles are shared between versions, so an unchanged tile is the same object) and of the
// tiles the map's box grew into or left, and names the blocks of cells whose cost changed so
// that CSpace::Update rebuilds only the C-space tiles whose source window meets them (issue 10:
// the C-space follows map updates without a full rebuild). A redrawn tile where only the
// probabilities of free cells moved a little changes no cost and no C-space tile.
// The grid has the geometry TiledMap::Assemble (and AssembleGlobalMap) gives the whole
// component, and the costs CostFromOccupancy gives that map: the same grid a full rebuild makes.
// Thread-safety: none; one user at a time (the server's per-component planner mutex).
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "backend/planning/cspace.h"
#include "backend/planning/terrain.h"
#include "backend/tiled_map.h"

namespace adit::backend::planning {

struct TiledCostUpdate {
  std::shared_ptr<const CostGrid> grid;
  // false: no previous grid on the same lattice (the C-space compares its windows instead).
  bool incremental = false;
  // Cells of `grid` whose cost changed (or that entered or left the grid not lethal), as
  // boxes of whole 16 x 16-cell blocks of the map tiles (runs along a row merged).
  std::vector<CellBox> changed;
  int64_t tiles_changed = 0;     // map tiles rewritten (redrawn since the last grid)
  int64_t blocks_changed = 0;    // 16 x 16-cell blocks in `changed`
  uint64_t version = 0;          // of the map followed
};

class TiledCostGrid {
 public:
  explicit TiledCostGrid(const OccupancyCostOptions& options = {});

  // Brings the grid to `map` (any version; an unchanged map changes nothing). ResourceExhausted
  // beyond max_cells (the grid is then left as it was).
  absl::StatusOr<TiledCostUpdate> Follow(const backend::TiledMap& map,
                                         int64_t max_cells = int64_t{64} << 20);
  // The geometry Follow(map) gives (Assemble's for the whole component).
  static absl::StatusOr<core::GridGeometry> GeometryOf(const backend::TiledMap& map,
                                                       int64_t max_cells = int64_t{64} << 20);
  std::shared_ptr<const CostGrid> grid() const { return grid_; }

 private:
  float cost_of_byte_[256];
  std::shared_ptr<const CostGrid> grid_;
  double resolution_m_ = 0;
  int tile_size_ = 0;
  backend::MapTiles applied_;  // what grid_ shows
};

}  // namespace adit::backend::planning
