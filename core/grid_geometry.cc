#include "core/grid_geometry.h"

#include <cmath>

#include "absl/strings/str_cat.h"

namespace adit::core {

// Off a cell border the grid has one column (row) beyond the cell of hi_m: the rule the global
// map, the tiled map and the planning grid always had, kept so that their cells do not move.
absl::StatusOr<GridGeometry> GridCoveringBox(const Eigen::Vector2d& lo_m, const Eigen::Vector2d& hi_m,
                                             double resolution_m, int64_t max_cells,
                                             absl::string_view what) {
  const double res = resolution_m;
  GridGeometry geometry;
  geometry.resolution_m = res;
  geometry.origin_m = (lo_m / res).array().floor().matrix() * res;
  const double width = std::ceil((hi_m.x() - geometry.origin_m.x()) / res) + 1;
  const double height = std::ceil((hi_m.y() - geometry.origin_m.y()) / res) + 1;
  if (!(width * height <= double(max_cells)) || !(width <= double(max_cells)) ||
      !(height <= double(max_cells))) {
    return absl::ResourceExhaustedError(absl::StrCat(
        what, " of ", absl::SixDigits(width), "x", absl::SixDigits(height), " cells at ", res,
        " m exceeds the limit of ", max_cells, " cells"));
  }
  geometry.width = int(width);
  geometry.height = int(height);
  return geometry;
}

LatticeCell LatticeOrigin(const GridGeometry& geometry) {
  return {std::llround(geometry.origin_m.x() / geometry.resolution_m),
          std::llround(geometry.origin_m.y() / geometry.resolution_m)};
}

}  // namespace adit::core
