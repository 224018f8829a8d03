// The map an explorer decides on (docs/design.md "Exploration"): a dense three-state raster
// (unknown, free, occupied) over a core::GridGeometry, made from an occupancy grid (the graph
// mapper's global map, or the RBPF's best particle's map) by thresholds; the clearance of every
// cell (distance to the nearest occupied cell, an 8-neighbour chamfer distance: at most 8 % long);
// and the path-cost field from the robot (Dijkstra over the cells a disc robot fits on), the
// distance along a grid path, not the straight line, that the frontier utility charges.
// Cells outside the raster are unknown. Thread-safety: values; const use from many threads.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "core/grid_geometry.h"

namespace adit::core {
class OccupancyGrid;
}  // namespace adit::core

namespace adit::exploration {

enum class CellState : uint8_t { kUnknown = 0, kFree = 1, kOccupied = 2 };

struct CellThresholds {
  double free_below = 0.35;      // occupancy probability of a free cell
  double occupied_above = 0.65;  // of an occupied cell; between the two: unknown
};

class ExplorationGrid {
 public:
  ExplorationGrid() = default;
  ExplorationGrid(const core::GridGeometry& geometry, std::vector<CellState> cells);
  static ExplorationGrid FromOccupancyGrid(const core::OccupancyGrid& grid,
                                           const CellThresholds& thresholds = {});

  const core::GridGeometry& geometry() const { return geometry_; }
  int width() const { return geometry_.width; }
  int height() const { return geometry_.height; }
  double resolution_m() const { return geometry_.resolution_m; }
  bool Contains(int x, int y) const { return x >= 0 && y >= 0 && x < width() && y < height(); }
  size_t Index(int x, int y) const { return size_t(y) * size_t(width()) + size_t(x); }
  CellState At(int x, int y) const {
    return Contains(x, y) ? cells_[Index(x, y)] : CellState::kUnknown;
  }
  Eigen::Array2i CellOf(const Eigen::Vector2d& p_m) const;
  Eigen::Vector2d CellCenter(int x, int y) const;
  int64_t known_cells() const { return known_; }
  const std::vector<CellState>& cells() const { return cells_; }

 private:
  core::GridGeometry geometry_;
  std::vector<CellState> cells_;
  int64_t known_ = 0;
};

// Distance (m) from each cell to the nearest occupied cell (8-neighbour chamfer); cells farther
// than `cap_m` hold cap_m. An empty map holds cap_m everywhere.
std::vector<float> Clearance(const ExplorationGrid& grid, double cap_m);

// Path cost (m) from `start_m` to every free cell whose clearance is at least `radius_m`, over
// 8-connected moves between such cells (no corner cutting past a blocked cell); +inf elsewhere.
// A start on a cell the robot does not fit on (inside the clearance margin, or unknown) starts
// from the nearest such cell within `start_snap_m`, paying the straight distance to it; none
// within it: every cell is +inf. With a finite `max_cost_m` the search stops there (cells
// farther along a path stay +inf): a local field, much cheaper on a large map.
struct PathField {
  std::vector<float> cost_m;
  Eigen::Array2i start_cell{-1, -1};  // the cell the search started from (-1: none)
  bool reachable(size_t index) const { return cost_m[index] < kUnreached; }
  static constexpr float kUnreached = 1e30f;
};
PathField ComputePathField(const ExplorationGrid& grid, const std::vector<float>& clearance_m,
                           const Eigen::Vector2d& start_m, double radius_m, double start_snap_m,
                           double max_cost_m = PathField::kUnreached);

}  // namespace adit::exploration
