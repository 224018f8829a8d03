// Terrain cost grids for route planning (Groundhog §5): a 2.5-D terrain map from 3-D points, or
// the cost from a 2-D occupancy grid, both as one CostGrid that the C-space (cspace.h) reads.
//
// From 3-D points (map frame, z up; e.g. a tilting laser's cloud from sim/ or a robot): for each
// cell, over the overlapping region of the cell and its `region_radius_cells` neighbours,
// z_min = the lowest z; z̄ = the highest z not more than vehicle_height_m + height_margin_m above
// z_min (so a ceiling higher than the vehicle is ignored, a beam lower than it is not); the
// navigational coefficient is z̄ − z_min; cells whose region has no point are unknown.
// Cost = coefficient / body_clearance_m clamped to [0, 1]: 1 means the vehicle's body hits it
// anywhere under its footprint; smaller values are steps that only the wheels feel (a rail is
// lethal under a wheel bar — see FootprintOptions::max_wheel_step_m — but can be straddled).
// From a 2-D occupancy grid: occupied and unknown cells cost 1, free cells 0, greys between
// occupied and free thresholds cost in between (linear in p).
// Thread-safety: pure functions; CostGrid is a plain value.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "core/map_io.h"
#include "core/occupancy_grid.h"

namespace adit::backend::planning {

// Cost of a cell in [0, 1]; kLethalCost = the body collides.
inline constexpr float kLethalCost = 1.0f;

struct CostGrid {
  core::GridGeometry geometry;  // same cell convention as core::OccupancyGrid (iy = 0 bottom row)
  std::vector<float> cost;      // row-major, [0, 1]
  std::vector<uint8_t> unknown; // 1 where nothing was observed (cost is then kLethalCost)

  int width() const { return geometry.width; }
  int height() const { return geometry.height; }
  bool Contains(int ix, int iy) const {
    return ix >= 0 && iy >= 0 && ix < geometry.width && iy < geometry.height;
  }
  size_t Index(int ix, int iy) const { return size_t(iy) * size_t(geometry.width) + size_t(ix); }
  float At(int ix, int iy) const { return Contains(ix, iy) ? cost[Index(ix, iy)] : kLethalCost; }
  Eigen::Array2i CellOf(const Eigen::Vector2d& p_m) const;
  Eigen::Vector2d CellCenter(int ix, int iy) const;
};

struct TerrainOptions {
  double resolution_m = 0.05;
  int region_radius_cells = 1;     // overlapping regions: the cell and this many neighbours
  double vehicle_height_m = 1.0;   // points higher than this (+ margin) above z_min are ignored
  double height_margin_m = 0.1;
  double body_clearance_m = 0.25;  // a coefficient this large collides with the body: cost 1
  absl::Status Validate() const;
};

// The terrain of `points_m` (map frame). The grid covers the points' x-y box (with the region
// margin). InvalidArgument for bad options, non-finite points or an empty cloud.
absl::StatusOr<CostGrid> TerrainFromPoints(const std::vector<Eigen::Vector3d>& points_m,
                                           const TerrainOptions& options = {});

struct OccupancyCostOptions {
  double occupied_thresh = 0.65;  // p above: cost 1 (ROS map_server's default)
  double free_thresh = 0.196;     // p below: cost 0
  absl::Status Validate() const;
};

CostGrid CostFromOccupancy(const core::OccupancyGrid& grid, const OccupancyCostOptions& options = {});
// The same from a map_server image (0 occupied, 254 free, 205 unknown, greys between).
CostGrid CostFromMapImage(const core::MapImage& image, const OccupancyCostOptions& options = {});

}  // namespace adit::backend::planning
