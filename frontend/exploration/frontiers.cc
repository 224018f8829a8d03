#include "frontend/exploration/frontiers.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "absl/strings/str_cat.h"

namespace adit::exploration {
namespace {

bool IsFrontierCell(const ExplorationGrid& grid, int x, int y) {
  if (grid.At(x, y) != CellState::kFree) return false;
  return grid.At(x + 1, y) == CellState::kUnknown || grid.At(x - 1, y) == CellState::kUnknown ||
         grid.At(x, y + 1) == CellState::kUnknown || grid.At(x, y - 1) == CellState::kUnknown;
}

// Summed-area table of unknown cells, (w + 1) × (h + 1).
std::vector<int64_t> UnknownTable(const ExplorationGrid& grid) {
  const int w = grid.width(), h = grid.height();
  std::vector<int64_t> t(size_t(w + 1) * size_t(h + 1), 0);
  for (int y = 0; y < h; ++y) {
    int64_t row = 0;
    for (int x = 0; x < w; ++x) {
      row += grid.At(x, y) == CellState::kUnknown;
      t[size_t(y + 1) * size_t(w + 1) + size_t(x + 1)] =
          t[size_t(y) * size_t(w + 1) + size_t(x + 1)] + row;
    }
  }
  return t;
}

// Unknown cells in the square [x - r, x + r] × [y - r, y + r]; cells outside the raster count.
int64_t UnknownAround(const ExplorationGrid& grid, const std::vector<int64_t>& table, int x, int y,
                      int r) {
  const int w = grid.width(), h = grid.height();
  const int x0 = std::max(0, x - r), x1 = std::min(w, x + r + 1);
  const int y0 = std::max(0, y - r), y1 = std::min(h, y + r + 1);
  const int64_t all = int64_t(2 * r + 1) * int64_t(2 * r + 1);
  if (x0 >= x1 || y0 >= y1) return all;
  auto at = [&](int xx, int yy) { return table[size_t(yy) * size_t(w + 1) + size_t(xx)]; };
  const int64_t inside = at(x1, y1) - at(x0, y1) - at(x1, y0) + at(x0, y0);
  return inside + (all - int64_t(x1 - x0) * int64_t(y1 - y0));
}

// The cheapest way to a frontier cell: min over reached cells within `tol` cells of path cost +
// the straight step from there.
double ReachCost(const ExplorationGrid& grid, const PathField& field, int x, int y, int tol) {
  double best = std::numeric_limits<double>::infinity();
  for (int dy = -tol; dy <= tol; ++dy) {
    for (int dx = -tol; dx <= tol; ++dx) {
      if (dx * dx + dy * dy > tol * tol || !grid.Contains(x + dx, y + dy)) continue;
      const size_t i = grid.Index(x + dx, y + dy);
      if (!field.reachable(i)) continue;
      best = std::min(best, double(field.cost_m[i]) + grid.resolution_m() * std::hypot(dx, dy));
    }
  }
  return best;
}

}  // namespace

absl::Status FrontierOptions::Validate() const {
  auto bad = [](const char* name, const std::string& range, double v) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": must be in ", range, ", got ", v));
  };
  if (!(robot_radius_m >= 0 && robot_radius_m <= 5))
    return bad("robot_radius_m", "[0, 5] m", robot_radius_m);
  if (!(goal_tolerance_m >= 0 && goal_tolerance_m <= 5))
    return bad("goal_tolerance_m", "[0, 5] m", goal_tolerance_m);
  if (!(sensor_range_m > 0 && sensor_range_m <= 50))
    return bad("sensor_range_m", "(0, 50] m", sensor_range_m);
  if (!(min_cells >= 1 && min_cells <= 1000000)) return bad("min_cells", "[1, 1e6]", min_cells);
  if (!(cost_weight_m2_per_m >= 0 && cost_weight_m2_per_m <= 1e3)) {
    return bad("cost_weight_m2_per_m", "[0, 1e3]", cost_weight_m2_per_m);
  }
  if (!(start_snap_m >= 0 && start_snap_m <= 5))
    return bad("start_snap_m", "[0, 5] m", start_snap_m);
  return absl::OkStatus();
}

FrontierSearch FindFrontiers(const ExplorationGrid& grid, const Eigen::Vector2d& robot_m,
                             const FrontierOptions& options) {
  FrontierSearch out;
  const std::vector<float> clearance =
      Clearance(grid, options.robot_radius_m + grid.resolution_m());
  const PathField field =
      ComputePathField(grid, clearance, robot_m, options.robot_radius_m, options.start_snap_m);
  out.start_fits = field.start_cell.x() >= 0;
  const std::vector<int64_t> unknown = UnknownTable(grid);
  const double res = grid.resolution_m();
  const int tol = int(std::ceil(options.goal_tolerance_m / res));
  const int r = std::max(1, int(std::lround(options.sensor_range_m / res)));
  std::vector<uint8_t> seen(grid.cells().size(), 0);
  std::vector<Eigen::Array2i> stack, cluster;
  for (int y = 0; y < grid.height(); ++y) {
    for (int x = 0; x < grid.width(); ++x) {
      if (seen[grid.Index(x, y)] || !IsFrontierCell(grid, x, y)) continue;
      // One frontier: the 8-connected frontier cells of (x, y).
      cluster.clear();
      stack.assign(1, {x, y});
      seen[grid.Index(x, y)] = 1;
      while (!stack.empty()) {
        const Eigen::Array2i c = stack.back();
        stack.pop_back();
        cluster.push_back(c);
        for (int dy = -1; dy <= 1; ++dy) {
          for (int dx = -1; dx <= 1; ++dx) {
            const int nx = c.x() + dx, ny = c.y() + dy;
            if (!grid.Contains(nx, ny) || seen[grid.Index(nx, ny)] || !IsFrontierCell(grid, nx, ny))
              continue;
            seen[grid.Index(nx, ny)] = 1;
            stack.emplace_back(nx, ny);
          }
        }
      }
      out.frontier_cells += int64_t(cluster.size());
      if (int64_t(cluster.size()) < options.min_cells) continue;
      Frontier f;
      f.cells = int64_t(cluster.size());
      double best = std::numeric_limits<double>::infinity();
      Eigen::Array2i goal = cluster.front();
      for (const Eigen::Array2i& c : cluster) {
        f.centroid_m += grid.CellCenter(c.x(), c.y());
        const double cost = out.start_fits ? ReachCost(grid, field, c.x(), c.y(), tol) : best;
        if (cost < best) best = cost, goal = c;
      }
      f.centroid_m /= double(cluster.size());
      f.goal_m = grid.CellCenter(goal.x(), goal.y());
      f.reachable = std::isfinite(best);
      f.path_cost_m = best;
      f.gain_m2 = double(UnknownAround(grid, unknown, goal.x(), goal.y(), r)) * res * res;
      f.utility = f.reachable ? f.gain_m2 - options.cost_weight_m2_per_m * best
                              : -std::numeric_limits<double>::infinity();
      out.reachable += f.reachable;
      out.frontiers.push_back(f);
    }
  }
  std::stable_sort(out.frontiers.begin(), out.frontiers.end(),
                   [](const Frontier& a, const Frontier& b) { return a.utility > b.utility; });
  return out;
}

}  // namespace adit::exploration
