#include "backend/planning/terrain.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "absl/strings/str_cat.h"

namespace adit::backend::planning {

Eigen::Array2i CostGrid::CellOf(const Eigen::Vector2d& p_m) const {
  const Eigen::Vector2d c = (p_m - geometry.origin_m) / geometry.resolution_m;
  return Eigen::Array2i(int(std::floor(c.x())), int(std::floor(c.y())));
}

Eigen::Vector2d CostGrid::CellCenter(int ix, int iy) const {
  return geometry.origin_m + geometry.resolution_m * Eigen::Vector2d(ix + 0.5, iy + 0.5);
}

absl::Status TerrainOptions::Validate() const {
  if (!(resolution_m > 0) || !std::isfinite(resolution_m)) {
    return absl::InvalidArgumentError("resolution_m: must be > 0");
  }
  if (region_radius_cells < 0 || region_radius_cells > 16) {
    return absl::InvalidArgumentError("region_radius_cells: must be in [0, 16]");
  }
  if (!(vehicle_height_m > 0)) return absl::InvalidArgumentError("vehicle_height_m: must be > 0");
  if (!(height_margin_m >= 0)) return absl::InvalidArgumentError("height_margin_m: must be >= 0");
  if (!(body_clearance_m > 0)) return absl::InvalidArgumentError("body_clearance_m: must be > 0");
  return absl::OkStatus();
}

absl::StatusOr<CostGrid> TerrainFromPoints(const std::vector<Eigen::Vector3d>& points_m,
                                           const TerrainOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (points_m.empty()) return absl::InvalidArgumentError("points: the cloud is empty");
  Eigen::Vector2d lo = Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector2d hi = -lo;
  for (size_t i = 0; i < points_m.size(); ++i) {
    if (!points_m[i].allFinite()) {
      return absl::InvalidArgumentError(absl::StrCat("points[", i, "]: not finite"));
    }
    lo = lo.cwiseMin(points_m[i].head<2>());
    hi = hi.cwiseMax(points_m[i].head<2>());
  }
  const double res = options.resolution_m;
  const int r = options.region_radius_cells;
  CostGrid grid;
  grid.geometry.resolution_m = res;
  grid.geometry.origin_m = (lo / res).array().floor().matrix() * res -
                           Eigen::Vector2d::Constant(r * res);
  grid.geometry.width = int(std::floor((hi.x() - grid.geometry.origin_m.x()) / res)) + 1 + r;
  grid.geometry.height = int(std::floor((hi.y() - grid.geometry.origin_m.y()) / res)) + 1 + r;
  if (int64_t(grid.geometry.width) * grid.geometry.height > (int64_t{1} << 28)) {
    return absl::ResourceExhaustedError("points: the cloud spans too many cells");
  }
  const int w = grid.geometry.width, h = grid.geometry.height;
  // Points per cell (counting sort), so each region reads its cells' z values.
  std::vector<int> start(size_t(w) * h + 1, 0);
  std::vector<size_t> cell_of(points_m.size());
  for (size_t i = 0; i < points_m.size(); ++i) {
    const Eigen::Array2i c = grid.CellOf(points_m[i].head<2>());
    cell_of[i] = grid.Index(std::clamp(c.x(), 0, w - 1), std::clamp(c.y(), 0, h - 1));
    ++start[cell_of[i] + 1];
  }
  for (size_t i = 1; i < start.size(); ++i) start[i] += start[i - 1];
  std::vector<double> z(points_m.size());
  {
    std::vector<int> fill(start.begin(), start.end() - 1);
    for (size_t i = 0; i < points_m.size(); ++i) z[size_t(fill[cell_of[i]]++)] = points_m[i].z();
  }
  // Lowest z per cell, then z_min per region.
  std::vector<double> cell_min(size_t(w) * h, std::numeric_limits<double>::infinity());
  for (size_t c = 0; c + 1 < start.size(); ++c) {
    for (int k = start[c]; k < start[c + 1]; ++k) cell_min[c] = std::min(cell_min[c], z[size_t(k)]);
  }
  const double reach_m = options.vehicle_height_m + options.height_margin_m;
  grid.cost.assign(size_t(w) * h, kLethalCost);
  grid.unknown.assign(size_t(w) * h, 1);
  for (int iy = 0; iy < h; ++iy) {
    for (int ix = 0; ix < w; ++ix) {
      double z_min = std::numeric_limits<double>::infinity();
      for (int y = std::max(0, iy - r); y <= std::min(h - 1, iy + r); ++y) {
        for (int x = std::max(0, ix - r); x <= std::min(w - 1, ix + r); ++x) {
          z_min = std::min(z_min, cell_min[grid.Index(x, y)]);
        }
      }
      if (!std::isfinite(z_min)) continue;  // no point in the region: unknown
      double z_bar = z_min;
      for (int y = std::max(0, iy - r); y <= std::min(h - 1, iy + r); ++y) {
        for (int x = std::max(0, ix - r); x <= std::min(w - 1, ix + r); ++x) {
          const size_t c = grid.Index(x, y);
          for (int k = start[c]; k < start[c + 1]; ++k) {
            const double zk = z[size_t(k)];
            if (zk <= z_min + reach_m) z_bar = std::max(z_bar, zk);
          }
        }
      }
      const size_t c = grid.Index(ix, iy);
      grid.unknown[c] = 0;
      grid.cost[c] = float(std::clamp((z_bar - z_min) / options.body_clearance_m, 0.0, 1.0));
    }
  }
  return grid;
}

absl::Status OccupancyCostOptions::Validate() const {
  if (!(free_thresh >= 0 && free_thresh < occupied_thresh && occupied_thresh <= 1)) {
    return absl::InvalidArgumentError(
        "occupied_thresh/free_thresh: need 0 <= free_thresh < occupied_thresh <= 1");
  }
  return absl::OkStatus();
}

namespace {

float CostOfProbability(double p, const OccupancyCostOptions& options) {
  if (p >= options.occupied_thresh) return kLethalCost;
  if (p <= options.free_thresh) return 0.0f;
  // Greys: below lethal, rising with p (an uncertain cell is avoided but may be crossed).
  return float(0.9 * (p - options.free_thresh) / (options.occupied_thresh - options.free_thresh));
}

}  // namespace

CostGrid CostFromOccupancy(const core::OccupancyGrid& grid, const OccupancyCostOptions& options) {
  CostGrid out;
  out.geometry = grid.geometry();
  out.cost.assign(size_t(grid.width()) * grid.height(), kLethalCost);
  out.unknown.assign(out.cost.size(), 1);
  for (int iy = 0; iy < grid.height(); ++iy) {
    for (int ix = 0; ix < grid.width(); ++ix) {
      if (!grid.IsKnown(ix, iy)) continue;
      const size_t c = out.Index(ix, iy);
      out.unknown[c] = 0;
      out.cost[c] = CostOfProbability(grid.Probability(ix, iy), options);
    }
  }
  return out;
}

CostGrid CostFromMapImage(const core::MapImage& image, const OccupancyCostOptions& options) {
  CostGrid out;
  out.geometry.resolution_m = image.resolution_m;
  out.geometry.origin_m = image.origin_m;
  out.geometry.width = image.width;
  out.geometry.height = image.height;
  out.cost.assign(size_t(image.width) * image.height, kLethalCost);
  out.unknown.assign(out.cost.size(), 1);
  for (int r = 0; r < image.height; ++r) {
    const int iy = image.height - 1 - r;  // image rows are top first
    for (int ix = 0; ix < image.width; ++ix) {
      const uint8_t v = image.pixels[size_t(r) * image.width + ix];
      if (v == 205) continue;  // unknown
      const size_t c = out.Index(ix, iy);
      out.unknown[c] = 0;
      out.cost[c] = CostOfProbability((255.0 - v) / 255.0, options);
    }
  }
  return out;
}

}  // namespace adit::backend::planning
