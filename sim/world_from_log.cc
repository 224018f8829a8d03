#include "sim/world_from_log.h"

#include <algorithm>
#include <cmath>
#include <deque>
#include <limits>

#include "absl/strings/str_cat.h"
#include "core/occupancy_grid.h"

namespace adit::sim {
namespace {

constexpr uint8_t kSolid = 0;
constexpr uint8_t kFree = 254;
constexpr int kBorderCells = 4;  // solid cells around the free space's box

// The box of every laser origin and return, so the grid is allocated once.
void Bounds(const std::vector<core::PointCloud2>& points, const std::vector<core::Pose2>& poses,
            Eigen::Vector2d* lo, Eigen::Vector2d* hi) {
  *lo = Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity());
  *hi = -*lo;
  for (size_t i = 0; i < poses.size(); ++i) {
    *lo = lo->cwiseMin(poses[i].translation());
    *hi = hi->cwiseMax(poses[i].translation());
    for (const auto& p : points[i]) {
      const Eigen::Vector2d w = poses[i] * p.cast<double>();
      *lo = lo->cwiseMin(w);
      *hi = hi->cwiseMax(w);
    }
  }
}

// Separable square erosion (`keep_if_all` true) or dilation (false) of a 0/1 mask by r cells:
// a cell of the result is set when all (erosion) or any (dilation) cells within r in x and in y
// are set. Outside the grid counts as unset.
std::vector<uint8_t> Morph(const std::vector<uint8_t>& in, int width, int height, int r,
                           bool erode) {
  auto pass = [&](const std::vector<uint8_t>& src, bool along_x) {
    std::vector<uint8_t> dst(src.size(), 0);
    const int n = along_x ? width : height, lines = along_x ? height : width;
    for (int line = 0; line < lines; ++line) {
      auto at = [&](int k) {
        return src[along_x ? size_t(line) * size_t(width) + size_t(k)
                           : size_t(k) * size_t(width) + size_t(line)];
      };
      // Running count of set cells in the window [k - r, k + r].
      int count = 0;
      for (int k = 0; k < std::min(r, n); ++k) count += at(k);
      for (int k = 0; k < n; ++k) {
        if (k + r < n) count += at(k + r);
        if (k - r - 1 >= 0) count -= at(k - r - 1);
        const bool set = erode ? count == 2 * r + 1 : count > 0;
        dst[along_x ? size_t(line) * size_t(width) + size_t(k)
                    : size_t(k) * size_t(width) + size_t(line)] = set ? 1 : 0;
      }
    }
    return dst;
  };
  return pass(pass(in, true), false);
}

// Flood fill (4-connected) of the cells marked `free` from the seeds; returns the reached mask.
std::vector<uint8_t> ConnectedFree(const std::vector<uint8_t>& free, int width, int height,
                                   const std::vector<Eigen::Array2i>& seeds) {
  std::vector<uint8_t> reached(free.size(), 0);
  std::deque<Eigen::Array2i> queue;
  auto push = [&](int x, int y) {
    if (x < 0 || y < 0 || x >= width || y >= height) return;
    const size_t i = size_t(y) * size_t(width) + size_t(x);
    if (!free[i] || reached[i]) return;
    reached[i] = 1;
    queue.emplace_back(x, y);
  };
  for (const Eigen::Array2i& s : seeds) push(s.x(), s.y());
  while (!queue.empty()) {
    const Eigen::Array2i c = queue.front();
    queue.pop_front();
    push(c.x() + 1, c.y());
    push(c.x() - 1, c.y());
    push(c.x(), c.y() + 1);
    push(c.x(), c.y() - 1);
  }
  return reached;
}

// The robot drove between consecutive laser poses, so that strip is free space whatever the
// scans say (people beside it, glass, a gap thinner than the opening): a band of
// path_clearance_m each side of each step shorter than max_path_step_m.
void CarvePath(const core::OccupancyGrid& grid, const std::vector<core::Pose2>& poses,
               const WorldFromScansOptions& options, std::vector<uint8_t>* free) {
  const int r = int(std::lround(options.path_clearance_m / options.resolution_m));
  if (options.path_clearance_m <= 0) return;
  auto clear = [&](const Eigen::Vector2d& p) {
    const Eigen::Array2i c = grid.CellOf(p);
    for (int y = c.y() - r; y <= c.y() + r; ++y) {
      for (int x = c.x() - r; x <= c.x() + r; ++x) {
        if (grid.Contains(x, y)) (*free)[size_t(y) * size_t(grid.width()) + size_t(x)] = 1;
      }
    }
  };
  for (size_t i = 0; i < poses.size(); ++i) {
    const Eigen::Vector2d a = poses[i].translation();
    const Eigen::Vector2d b = i + 1 < poses.size() ? poses[i + 1].translation() : a;
    const double length = (b - a).norm();
    if (length > options.max_path_step_m) {
      clear(a);
      continue;
    }
    const int steps = 1 + int(std::ceil(length / options.resolution_m));
    for (int k = 0; k <= steps; ++k) clear(a + (b - a) * (double(k) / steps));
  }
}

}  // namespace

absl::Status WorldFromScansOptions::Validate() const {
  if (!(resolution_m >= 0.01 && resolution_m <= 1.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("resolution_m: must be in [0.01, 1] m, got ", resolution_m));
  }
  if (!(min_range_m >= 0 && min_range_m <= 10)) {
    return absl::InvalidArgumentError(
        absl::StrCat("min_range_m: must be in [0, 10] m, got ", min_range_m));
  }
  if (!(opening_m >= 0 && opening_m <= 2)) {
    return absl::InvalidArgumentError(
        absl::StrCat("opening_m: must be in [0, 2] m, got ", opening_m));
  }
  if (!(path_clearance_m >= 0 && path_clearance_m <= 2)) {
    return absl::InvalidArgumentError(
        absl::StrCat("path_clearance_m: must be in [0, 2] m, got ", path_clearance_m));
  }
  if (!(max_path_step_m > 0 && max_path_step_m <= 100)) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_path_step_m: must be in (0, 100] m, got ", max_path_step_m));
  }
  if (!(free_below > 0 && free_below <= 0.5)) {
    return absl::InvalidArgumentError(
        absl::StrCat("free_below: must be in (0, 0.5], got ", free_below));
  }
  return absl::OkStatus();
}

absl::StatusOr<DrawnWorld> DrawWorldFromScans(const std::vector<core::LaserScan>& scans,
                                              const std::vector<core::Pose2>& map_from_laser,
                                              const WorldFromScansOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (scans.size() != map_from_laser.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat(scans.size(), " scans but ", map_from_laser.size(), " laser poses"));
  }
  if (scans.empty()) return absl::InvalidArgumentError("no scans to draw a world from");
  std::vector<core::PointCloud2> points(scans.size());
  for (size_t i = 0; i < scans.size(); ++i) {
    // Max range 0 = unknown: every reading is a return (core/carmen_reader.h).
    const double max_range =
        scans[i].max_range_m > 0 ? scans[i].max_range_m : std::numeric_limits<double>::infinity();
    points[i] = core::ScanToPoints(scans[i], options.min_range_m, max_range);
  }
  core::OccupancyGridOptions grid_options;
  grid_options.resolution_m = options.resolution_m;
  core::OccupancyGrid grid(grid_options);
  Eigen::Vector2d lo, hi;
  Bounds(points, map_from_laser, &lo, &hi);
  grid.EnsureContains(lo, hi);
  DrawnWorld out;
  std::vector<Eigen::Array2i> seeds;
  for (size_t i = 0; i < scans.size(); ++i) {
    if (points[i].empty()) continue;
    grid.InsertScan(map_from_laser[i], points[i]);
    seeds.push_back(grid.CellOf(map_from_laser[i].translation()));
    ++out.scans;
  }
  if (out.scans == 0) return absl::InvalidArgumentError("no scan has a return to draw");
  const int width = grid.width(), height = grid.height();
  std::vector<uint8_t> free(size_t(width) * size_t(height), 0);
  int64_t observed_free = 0;
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      if (grid.IsKnown(x, y) && grid.Probability(x, y) < options.free_below) {
        free[size_t(y) * size_t(width) + size_t(x)] = 1;
        ++observed_free;
      }
    }
  }
  // Opening: free space narrower than 2 r + 1 cells (rays through windows and door gaps) is
  // removed; what is wider keeps its shape.
  const int r = int(std::lround(options.opening_m / options.resolution_m));
  if (r > 0) {
    std::vector<uint8_t> opened =
        Morph(Morph(free, width, height, r, true), width, height, r, false);
    for (size_t i = 0; i < free.size(); ++i) free[i] = free[i] && opened[i];
  }
  CarvePath(grid, map_from_laser, options, &free);
  const std::vector<uint8_t> reached = ConnectedFree(free, width, height, seeds);
  for (const Eigen::Array2i& s : seeds) {
    if (grid.Contains(s.x(), s.y()) && reached[size_t(s.y()) * size_t(width) + size_t(s.x())]) {
      ++out.poses_on_free;
    }
  }
  if (out.poses_on_free == 0) {
    return absl::InvalidArgumentError("no laser pose lies on observed free space");
  }
  // The image: the free space's box with a solid border of kBorderCells.
  int x0 = width, y0 = height, x1 = -1, y1 = -1;
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      if (!reached[size_t(y) * size_t(width) + size_t(x)]) continue;
      x0 = std::min(x0, x), x1 = std::max(x1, x), y0 = std::min(y0, y), y1 = std::max(y1, y);
    }
  }
  x0 -= kBorderCells, y0 -= kBorderCells, x1 += kBorderCells, y1 += kBorderCells;
  out.image.width = x1 - x0 + 1;
  out.image.height = y1 - y0 + 1;
  out.image.resolution_m = grid.resolution_m();
  out.image.origin_m = grid.geometry().origin_m + grid.resolution_m() * Eigen::Vector2d(x0, y0);
  out.image.pixels.assign(size_t(out.image.width) * size_t(out.image.height), kSolid);
  for (int y = std::max(y0, 0); y <= std::min(y1, height - 1); ++y) {
    const size_t row = size_t(y1 - y) * size_t(out.image.width);  // image rows: top first
    for (int x = std::max(x0, 0); x <= std::min(x1, width - 1); ++x) {
      if (reached[size_t(y) * size_t(width) + size_t(x)]) {
        out.image.pixels[row + size_t(x - x0)] = kFree;
        ++out.free_cells;
      }
    }
  }
  out.dropped_free_cells = observed_free - out.free_cells;
  out.free_area_m2 = double(out.free_cells) * out.image.resolution_m * out.image.resolution_m;
  return out;
}

}  // namespace adit::sim
