// The global map of one connected component in fixed-size tiles, kept current incrementally
// (the operator's live view, issue 12). Tiles lie on one lattice anchored at the map frame's
// origin: tile (tx, ty) holds cells [tx·S, (tx+1)·S) × [ty·S, (ty+1)·S) of size resolution_m, the
// same cells AssembleGlobalMap draws (its origin is a multiple of the resolution too), drawn the
// same way (the sum of the submaps' log-odds, nearest submap cell under each cell's centre).
// An update redraws only the tiles under a submap that was added, removed (a component split) or
// moved by more than `redraw_fraction_of_cell` of a cell at its farthest corner; every tile
// carries the snapshot version it was drawn at, and unchanged tiles are shared between versions
// (the tiles sit in a core::TileTable, the particles' maps' container: a new version's table is a
// copy of the previous one's pointers with the redrawn tiles replaced).
// A tile that no submap covers any more stays, empty (no cells), with the version it emptied at,
// so a watcher learns to clear it.
// Thread-safety: a TiledMap is immutable (share freely); a TiledMapBuilder is used by one thread;
// a DecodedCellsCache is thread-safe (its entries guarded by its mutex, checked by clang's
// -Wthread-safety).
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "backend/types/map_snapshot.h"
#include "core/grid_cells.h"
#include "core/occupancy_grid.h"
#include "core/submap.h"
#include "core/tile_table.h"

namespace adit::backend {

struct TiledMapOptions {
  double resolution_m = 0.05;
  int tile_size_cells = 256;
  // A drawn submap whose farthest corner moved by more than this fraction of a cell is redrawn.
  double redraw_fraction_of_cell = 0.25;
};

struct MapTile {
  int32_t tile_x = 0;
  int32_t tile_y = 0;
  uint64_t version = 0;  // the snapshot version it was drawn at
  // tile_size² bytes, row-major, row 0 at the bottom, in OccupancyGrid::ToBytes's encoding
  // (0 = unknown, 1..255 = round(1 + 254 p)); empty when no submap covers the tile any more.
  std::vector<uint8_t> cells;
  core::GridCells compressed;  // the same cells as a zlib stream (what watchers are sent)
  int64_t known_cells = 0;
};

using TileKey = core::TileKey;  // (tile_x, tile_y)
using MapTiles = core::TileTable<MapTile>;

// k when resolution_m is an integer multiple k >= 2 of tile_resolution_m (within 1e-9
// relative), i.e. a map TiledMap::AssembleCoarse can sample from the tiles; nullopt otherwise
// (the tiles' own resolution included: TiledMap::Assemble cuts that one).
std::optional<int> TileResolutionFactor(double tile_resolution_m, double resolution_m);

class TiledMap {
 public:
  // bounds_m: the box of the drawn submaps' grids (nullopt: none).
  TiledMap(const TiledMapOptions& options, int32_t component, uint64_t version,
           MapTiles tiles, std::optional<std::pair<Eigen::Vector2d, Eigen::Vector2d>> bounds_m);

  const TiledMapOptions& options() const { return options_; }
  int32_t component() const { return component_; }
  uint64_t version() const { return version_; }  // the snapshot version it shows
  // Every tile, in key order; tiles().Find(tx, ty) is O(1).
  const MapTiles& tiles() const { return tiles_; }
  // Tiles drawn (or emptied) after `since_version`, in key order; since 0 = every tile.
  std::vector<std::shared_ptr<const MapTile>> ChangedSince(uint64_t since_version) const;
  // World corner of a tile's cell (0, 0).
  Eigen::Vector2d TileOrigin(int32_t tile_x, int32_t tile_y) const;
  // Box [min, max] of the drawn submaps' grids in the map frame (nullopt: nothing drawn).
  const std::optional<std::pair<Eigen::Vector2d, Eigen::Vector2d>>& Bounds() const {
    return bounds_m_;
  }

  // The map of [region_min, region_max] (everything when absent) at options().resolution_m,
  // cut from the tiles: the geometry and cells AssembleGlobalMap would give for the same
  // snapshot, component and region (ResourceExhausted beyond max_cells, sizes in double).
  absl::StatusOr<core::OccupancyGrid> Assemble(std::optional<Eigen::Vector2d> region_min_m,
                                               std::optional<Eigen::Vector2d> region_max_m,
                                               int64_t max_cells = int64_t{64} << 20) const;

  // The same at a coarser resolution_m = k · options().resolution_m (k >= 2, from
  // TileResolutionFactor), sampled from the tiles: AssembleGlobalMap's geometry at resolution_m
  // (origin, width, height, refusals), each coarse cell (X, Y) the tiles' cell
  // (kX + ⌊k/2⌋, kY + ⌊k/2⌋). For odd k that cell's centre is the coarse cell's centre, where
  // AssembleGlobalMap samples: the same cells. For even k no tile cell is centred there (the
  // coarse centre is a corner of four), and the one taken is centred half a tile cell up and to
  // the right of it: the cells AssembleGlobalMap gives at resolution_m for the snapshot with
  // every submap moved by (−r/2, −r/2), r = options().resolution_m (0.025 m at 0.05 m tiles),
  // in the unshifted geometry. The cost is the region's cells, not the submaps drawn.
  absl::StatusOr<core::OccupancyGrid> AssembleCoarse(int factor, double resolution_m,
                                                     std::optional<Eigen::Vector2d> region_min_m,
                                                     std::optional<Eigen::Vector2d> region_max_m,
                                                     int64_t max_cells = int64_t{64} << 20) const;

 private:
  TiledMapOptions options_;
  int32_t component_;
  uint64_t version_;
  MapTiles tiles_;
  std::optional<std::pair<Eigen::Vector2d, Eigen::Vector2d>> bounds_m_;
};

// Submaps' decoded cells kept between redraws, so that a redraw (a loop closure moves every
// submap: all tiles) does not inflate every submap again. Bounded by max_bytes of cells: on a
// miss beyond it, the least recently used entries go, except those used since the `pass` the
// caller started (a full redraw touches every submap in turn: a plain LRU smaller than the map
// would evict each entry just before its next use); a miss that cannot make room is decoded
// and not kept. An entry is valid for the very submap it was decoded from (compared by
// identity; a submap replaced under the same id is decoded again).
// Thread-safety: thread-safe; the cells handed out are immutable and stay valid while held.
class DecodedCellsCache {
 public:
  explicit DecodedCellsCache(size_t max_bytes) : max_bytes_(max_bytes) {}
  DecodedCellsCache(const DecodedCellsCache&) = delete;
  DecodedCellsCache& operator=(const DecodedCellsCache&) = delete;

  // Starts a pass: entries used from now on are not evicted for this pass's misses.
  uint64_t BeginPass() ABSL_LOCKS_EXCLUDED(mutex_);
  // The submap's cells (decoded on a miss).
  std::shared_ptr<const std::vector<uint8_t>> Get(const std::shared_ptr<const core::Submap>& submap,
                                                  uint64_t pass) ABSL_LOCKS_EXCLUDED(mutex_);
  // Drops the entries of submaps that no longer exist.
  void DropExpired() ABSL_LOCKS_EXCLUDED(mutex_);

  struct Stats {
    int64_t hits = 0, misses = 0, evictions = 0, not_kept = 0;
    size_t bytes = 0, entries = 0;
  };
  Stats stats() const ABSL_LOCKS_EXCLUDED(mutex_);
  size_t max_bytes() const { return max_bytes_; }

 private:
  struct Entry {
    std::weak_ptr<const core::Submap> source;
    std::shared_ptr<const std::vector<uint8_t>> cells;
    uint64_t last_use = 0;
  };
  void DropExpiredLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex_);
  const size_t max_bytes_;
  mutable absl::Mutex mutex_;
  std::map<core::SubmapId, Entry> entries_ ABSL_GUARDED_BY(mutex_);
  uint64_t tick_ ABSL_GUARDED_BY(mutex_) = 0;
  Stats stats_ ABSL_GUARDED_BY(mutex_);
};

struct TiledMapUpdateStats {
  int64_t submaps_changed = 0;   // added, removed or moved beyond the threshold
  int64_t tiles_redrawn = 0;
  int64_t submaps_drawn = 0;     // submap draws into tiles (decodes, or cache look-ups)
  double seconds = 0;
  // Where the time went (sums over the update; seconds also holds the bookkeeping):
  double decode_s = 0;  // inflating submaps' cells
  double draw_s = 0;    // summing submaps into the tiles' cells
  double encode_s = 0;  // log-odds → bytes and the tiles' zlib streams
};

// Keeps one component's tiles current across snapshots.
class TiledMapBuilder {
 public:
  // cache: decoded submap cells shared between updates (and builders); nullptr: decode anew
  // every time. It must outlive the builder.
  TiledMapBuilder(const TiledMapOptions& options, int32_t component,
                  DecodedCellsCache* cache = nullptr);

  // Brings the tiles to `snapshot` (the component's submaps in it) and returns the new map;
  // tiles not redrawn are shared with the previous one. An update to the same version returns
  // the current map.
  std::shared_ptr<const TiledMap> Update(const MapSnapshot& snapshot);
  std::shared_ptr<const TiledMap> current() const { return current_; }
  const TiledMapUpdateStats& last_stats() const { return last_stats_; }

 private:
  struct Drawn {
    core::Pose2 map_from_submap;
    std::shared_ptr<const core::Submap> submap;
    std::vector<TileKey> tiles;  // the tiles its box covers
  };
  TiledMapOptions options_;
  int32_t component_;
  DecodedCellsCache* cache_;
  std::map<core::SubmapId, Drawn> drawn_;
  std::shared_ptr<const TiledMap> current_;
  TiledMapUpdateStats last_stats_;
};

}  // namespace adit::backend
