// The geometry of a grid on a lattice (GridGeometry), and the one rule that lays a grid over a
// box of the map frame with a cap on its cells. The global map (backend/global_map.cc), the live
// view's tiled map (backend/tiled_map.cc) and the planning cost grid of the tiles
// (backend/planning/tiled_costs.cc) all lay their grids out with it, so they agree cell for cell.
// Thread-safety: plain values and pure functions; safe from any thread.
#pragma once

#include <cstdint>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace adit::core {

struct GridGeometry {
  double resolution_m = 0.05;
  Eigen::Vector2d origin_m = Eigen::Vector2d::Zero();  // world position of cell (0,0)'s corner
  int width = 0;
  int height = 0;
  bool operator==(const GridGeometry&) const = default;
};

// The grid on the lattice of `resolution_m` (cell corners at its multiples) that covers the box
// [lo_m, hi_m] (lo_m <= hi_m; what an empty box gives is the caller's choice): origin_m =
// ⌊lo_m / resolution_m⌋ · resolution_m, width = ⌈(hi_m.x − origin_m.x) / resolution_m⌉ + 1 and
// height likewise, so that hi_m lies inside even on a cell border. The sizes are computed in
// double and refused before they are cast, so a tiny resolution or a far-flung box never wraps
// around int: ResourceExhausted "<what> of WxH cells at R m exceeds the limit of N cells" when
// width × height, width or height is above max_cells (or is not a number).
absl::StatusOr<GridGeometry> GridCoveringBox(const Eigen::Vector2d& lo_m, const Eigen::Vector2d& hi_m,
                                             double resolution_m, int64_t max_cells,
                                             absl::string_view what);

// The lattice index of the grid's cell (0, 0): origin_m / resolution_m, rounded (exact for an
// origin that GridCoveringBox laid out).
struct LatticeCell {
  int64_t x = 0, y = 0;
};
LatticeCell LatticeOrigin(const GridGeometry& geometry);

}  // namespace adit::core
