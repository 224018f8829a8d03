// Configuration space of the robot over (x, y, θ) (Groundhog §6): for every heading bin the
// terrain cost grid combined with an oriented kernel of the robot's footprint.
//
// Kernel (FootprintKernels): the cells whose centres lie within the robot rectangle (length along
// the heading, width across it) grown by clearance_m + half a cell diagonal (a pose is looked up
// by the centre of its cell, so the true clearance is at least clearance_m), at the bin's centre heading and at its two
// edges (so any heading inside the bin is covered). Weights: wheel_weight under the two wheel bars
// (the outer wheel_bar_width_m of each side), 1 between them and in the clearance ring.
// The C-space cost of a pose is max over the kernel of weight × terrain cost, clamped to 1
// (= lethal): a weighted *max* rather than a weighted sum, so that one wall cell is never diluted
// by free cells around it (Groundhog convolves; with occupancy-derived costs a sum lets the
// footprint overlap thin walls). Consequences: occupied and unknown cells (cost 1) are lethal
// anywhere under the footprint or within clearance_m of it; a low step such as a rail
// (cost 1/wheel_weight or more) is lethal under a wheel bar and passable between the wheels.
//
// CSpace stores costs as bytes (0..254 = cost × 254, kLethal = 255) in tiles of tile_cells ×
// tile_cells cells × all heading bins, built lazily on first access. Update() replaces the cost
// grid and keeps every tile whose source window (the tile grown by the kernel radius) has the
// same costs as before, so a map update rebuilds only the changed tiles; the caller that knows
// which cells changed (e.g. TiledCostGrid, from the map tiles' versions) names them instead and
// the comparison of the windows is skipped.
// Thread-safety: none (Cost() builds tiles); one user at a time, e.g. under the owner's mutex.
#pragma once

#include <cstdint>
#include <memory>
#include <algorithm>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "backend/planning/terrain.h"

namespace adit::backend::planning {

struct FootprintOptions {
  double length_m = 0.45;         // along the heading
  double width_m = 0.35;          // across it, wheel to wheel
  double wheel_bar_width_m = 0.08;
  double clearance_m = 0.15;      // kept free of obstacles and unknown space around the footprint
  double wheel_weight = 4.0;      // a terrain cost >= 1/4 under a wheel is lethal
  absl::Status Validate() const;
  double inscribed_radius_m() const { return 0.5 * std::min(length_m, width_m) + clearance_m; }
  double circumscribed_radius_m() const;
};

// Distance from the point u (robot frame) to the rectangle [-hx, hx] x [-hy, hy] (0 inside).
double DistanceToRectangle(const Eigen::Vector2d& u, double hx, double hy);

// The footprint rectangle (no clearance) at one exact pose against the cost grid.
struct FootprintContact {
  double distance_m = 0;  // to the centre of the nearest lethal cell (infinity: none within reach)
  int ix = 0, iy = 0;     // that cell
  float terrain = 0;      // max of weight × cost over the non-lethal cells within clearance_m
  // The rectangle reaches into an occupied (or unknown) cell: a lethal cell centre closer than
  // half a cell.
  bool Overlaps(double resolution_m) const { return distance_m < 0.5 * resolution_m; }
};
// Looks at the cells within the circumscribed radius (+ a cell) of (x, y).
FootprintContact ContactAt(const CostGrid& grid, const FootprintOptions& footprint,
                           double x_m, double y_m, double theta_rad);

// A box of grid cells [x0, x1] x [y0, y1] (inclusive; may reach outside the grid).
struct CellBox {
  int x0 = 0, y0 = 0, x1 = -1, y1 = -1;
  bool Intersects(const CellBox& o) const {
    return x0 <= o.x1 && o.x0 <= x1 && y0 <= o.y1 && o.y0 <= y1;
  }
};

struct KernelCell {
  int dx = 0, dy = 0;
  float weight = 1;
};

// Offsets per heading bin; bin k covers headings [2πk/n − π/n, 2πk/n + π/n).
class FootprintKernels {
 public:
  FootprintKernels(const FootprintOptions& footprint, int heading_bins, double resolution_m);
  int heading_bins() const { return int(kernels_.size()); }
  const std::vector<KernelCell>& Kernel(int bin) const { return kernels_[size_t(bin)]; }
  int radius_cells() const { return radius_cells_; }
  int BinOf(double theta_rad) const;
  double BinHeading(int bin) const;  // centre heading of the bin, in (−π, π]
  static double BinHeadingOf(int bin, int bins);

 private:
  std::vector<std::vector<KernelCell>> kernels_;  // heavy cells first (early exit on lethal)
  int radius_cells_ = 0;
};

class CSpace {
 public:
  static constexpr uint8_t kLethal = 255;

  CSpace(const FootprintOptions& footprint, int heading_bins = 64, int tile_cells = 64);

  // Replaces the cost grid. Tiles live on the world cell lattice of the first grid: a later grid
  // with the same resolution whose origin lies on that lattice (a grown or shifted map) keeps
  // every tile whose source window is unchanged; any other grid drops all tiles. version is the
  // caller's (e.g. the map snapshot's), reported by version().
  void Update(std::shared_ptr<const CostGrid> grid, uint64_t version);
  // The same when the caller knows what changed: `changed` (cells of the new grid) holds every
  // cell whose cost (CostGrid::At, so also a cell entering or leaving the grid) differs from the
  // previous grid's at the same map position. A tile whose source window meets none of the boxes
  // is kept without reading its window; the others are compared as above. A grid off the
  // lattice drops all tiles, as above.
  void Update(std::shared_ptr<const CostGrid> grid, uint64_t version,
              const std::vector<CellBox>& changed);

  const CostGrid& grid() const { return *grid_; }
  uint64_t version() const { return version_; }
  const FootprintKernels& kernels() const { return kernels_; }
  const FootprintOptions& footprint() const { return footprint_; }
  int heading_bins() const { return kernels_.heading_bins(); }

  // Cost byte of the pose (cell, heading bin); kLethal outside the grid.
  uint8_t Cost(int ix, int iy, int bin);
  // Lowest cost over all heading bins of the cell (kLethal: no heading fits there).
  uint8_t MinCost(int ix, int iy);
  // The cost at a metric pose.
  uint8_t CostAt(double x_m, double y_m, double theta_rad);
  // The cost of the exact pose with the clearance margin as a cost instead of lethal (like the
  // inflation zone of Nav2's costmaps): kLethal when the footprint overlaps a lethal cell (or a
  // wheel a step), else the largest of the terrain under it and 1 − d / (clearance_m + half a
  // cell diagonal) for the distance d to the nearest lethal cell, rising towards obstacles.
  // Computed on each call (not cached): for the few poses near a start or goal in the margin.
  uint8_t MarginCost(double x_m, double y_m, double theta_rad) const;

  // At most this many tiles are kept (0: no limit); building one more first drops them all
  // (they are rebuilt on demand), so a search over a large map holds bounded memory.
  void set_max_tiles(int64_t max_tiles) { max_tiles_ = max_tiles; }
  static int64_t TileBytes(int heading_bins, int tile_cells = 64) {
    return int64_t(tile_cells) * tile_cells * (heading_bins + 1);
  }
  int64_t tiles_dropped() const { return tiles_dropped_; }  // by max_tiles, since construction

  void BuildAll();                 // every tile (benchmarks, warm-up)
  int64_t tiles_built() const { return tiles_built_; }  // since construction (for tests)
  double build_seconds() const { return build_seconds_; }  // building tiles, since construction
  int tiles_cached() const;
  // Bytes held: the cost grid, the integral images and the tiles built.
  int64_t MemoryBytes() const;
  // The same before any tile is built, for a grid of `cells` cells (what Update() allocates).
  static int64_t GridBytes(int64_t cells);

 private:
  struct Tile {
    std::vector<uint8_t> cost;      // (cell in tile) * bins + bin
    std::vector<uint8_t> min_cost;  // per cell
    uint64_t source_hash = 0;
  };
  // tx, ty: dense tile index over the current grid (0 = the tile holding grid cell (0, 0));
  // returns the tile, building it first when needed.
  void UpdateImpl(std::shared_ptr<const CostGrid> grid, uint64_t version,
                  const std::vector<CellBox>* changed);
  CellBox SourceWindow(int tx, int ty) const;  // in cells of the current grid
  Tile* TileFor(int tx, int ty);
  void BuildTile(int tx, int ty, Tile* tile) const;
  uint64_t SourceHash(int tx, int ty) const;
  int64_t WorldKey(int tx, int ty) const;
  void Precompute();
  int64_t Count(const std::vector<int32_t>& integral, int x0, int y0, int x1, int y1) const;

  FootprintOptions footprint_;
  FootprintKernels kernels_;
  int tile_cells_;
  std::shared_ptr<const CostGrid> grid_;
  uint64_t version_ = 0;
  bool have_lattice_ = false;
  Eigen::Vector2d lattice_origin_m_ = Eigen::Vector2d::Zero();
  double lattice_resolution_m_ = 0;
  int offset_x_ = 0, offset_y_ = 0;   // world cell of grid cell (0, 0)
  int tile_x0_ = 0, tile_y0_ = 0;     // world tile of dense index 0
  int tiles_x_ = 0, tiles_y_ = 0;
  std::unordered_map<int64_t, std::unique_ptr<Tile>> tiles_;  // by world tile
  std::vector<Tile*> dense_;  // tiles over the current grid (nullptr: not built)
  // Integral images (width+1) x (height+1) of lethal cells and of cells with 0 < cost < 1.
  std::vector<int32_t> lethal_integral_, partial_integral_;
  int64_t tiles_built_ = 0;
  int64_t max_tiles_ = 0;
  int64_t tiles_dropped_ = 0;
  double build_seconds_ = 0;
};

}  // namespace adit::backend::planning
