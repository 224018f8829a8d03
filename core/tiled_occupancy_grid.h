// A copy-on-write tiled occupancy grid in log-odds (the particle maps of the RBPF mapper,
// seed 000 §4: "particle maps must share unchanged parts"). The plane is cut into 64 × 64-cell
// tiles in a core::TileTable; copying a grid copies only its table of tile pointers, so two
// copies share every tile, and the first write to a tile that is shared copies that tile alone
// (16.5 KiB). Cells are addressed in a fixed world lattice: cell (ix, iy) covers
// [ix*res, (ix+1)*res) × [iy*res, (iy+1)*res), indices may be negative, and the grid grows to
// whatever is written. Update rules (log-odds, clamping) and the probability of a cell are
// those of core::OccupancyGrid; ToOccupancyGrid converts for the map writers (core/map_io.h).
// Thread-safety: const access from many threads. Distinct grids may be written concurrently
// even when they share tiles (a shared tile is never written in place: the writer copies it
// first; the last holder of a tile writes it in place). One writer per grid object.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <memory>
#include <vector>

#include <Eigen/Core>

#include "core/laser_scan.h"
#include "core/occupancy_grid.h"
#include "core/pose2.h"
#include "core/tile_table.h"

namespace adit::core {

class TiledOccupancyGrid {
 public:
  static constexpr int kTileBits = 6;
  static constexpr int kTileSize = 1 << kTileBits;  // cells per tile side
  static constexpr int kTileCells = kTileSize * kTileSize;
  struct Tile {
    std::array<float, kTileCells> log_odds{};
    std::array<uint64_t, kTileCells / 64> known{};  // one bit per cell
  };

  explicit TiledOccupancyGrid(const OccupancyGridOptions& options = {});

  const OccupancyGridOptions& options() const { return options_; }
  double resolution_m() const { return options_.resolution_m; }

  Eigen::Array2i CellOf(const Eigen::Vector2d& p_m) const {
    return {int(std::floor(p_m.x() * inv_resolution_)), int(std::floor(p_m.y() * inv_resolution_))};
  }
  Eigen::Vector2d CellCenter(int ix, int iy) const {
    return options_.resolution_m * Eigen::Vector2d(ix + 0.5, iy + 0.5);
  }

  bool IsKnown(int ix, int iy) const {
    const Tile* t = TileAt(ix >> kTileBits, iy >> kTileBits);
    if (t == nullptr) return false;
    const int i = LocalIndex(ix, iy);
    return (t->known[i >> 6] >> (i & 63)) & 1u;
  }
  // 0 for unknown cells.
  float LogOdds(int ix, int iy) const {
    const Tile* t = TileAt(ix >> kTileBits, iy >> kTileBits);
    return t == nullptr ? 0.f : t->log_odds[LocalIndex(ix, iy)];
  }
  // Probability of occupancy; 0.5 for unknown cells.
  double Probability(int ix, int iy) const;

  // Adds `delta` to the cell's log-odds (clamped) and marks it known.
  void Update(int ix, int iy, float delta);
  // A scan seen from grid_from_sensor: `returns` (sensor frame) are hits, every cell on the way
  // to them a miss; `free_rays` (sensor frame) are end points of rays that are free all the way
  // (no-return beams cut at a usable range): misses only, end cell included. Misses first, then
  // hits, so a cell both crossed and hit in one scan ends more occupied.
  void InsertScan(const Pose2& grid_from_sensor, const PointCloud2& returns,
                  const PointCloud2& free_rays);

  // Known cells as a core::OccupancyGrid (geometry = bounding box of the known cells plus
  // `margin_cells`; an empty grid gives a 0 × 0 grid).
  OccupancyGrid ToOccupancyGrid(int margin_cells = 10) const;

  // Memory: tiles this grid refers to, and the bytes it would hold alone (tiles + table).
  int64_t tile_count() const;
  int64_t FullCopyBytes() const;
  // Bytes actually held by a set of grids: distinct tiles counted once, plus every table.
  static int64_t SharedBytes(const std::vector<const TiledOccupancyGrid*>& grids);

 private:
  static int LocalIndex(int ix, int iy) {
    return ((iy & (kTileSize - 1)) << kTileBits) | (ix & (kTileSize - 1));
  }
  const Tile* TileAt(int tx, int ty) const { return tiles_.Find(tx, ty); }
  // The tile, created or grown into the table if needed, and unshared (copied) if shared.
  Tile* MutableTile(int tx, int ty) { return tiles_.Mutable(tx, ty); }

  OccupancyGridOptions options_;
  double inv_resolution_;
  TileTable<Tile> tiles_;
};

}  // namespace adit::core
