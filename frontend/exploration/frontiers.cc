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

// The unknown cells a laser at `origin` would see within range_m: kRays rays, each stopped by
// the first occupied cell; each unknown cell counts once (stamped with `stamp`); cells beyond the
// raster are unknown and counted per step of one cell.
constexpr int kGainRays = 64;
int64_t VisibleUnknown(const ExplorationGrid& grid, const Eigen::Vector2d& origin, double range_m,
                       int stamp, std::vector<int>* stamps) {
  const double res = grid.resolution_m();
  const int steps = int(std::ceil(range_m / res));
  int64_t count = 0;
  for (int k = 0; k < kGainRays; ++k) {
    const double a = 2 * M_PI * k / kGainRays;
    const Eigen::Vector2d dir(std::cos(a), std::sin(a));
    for (int i = 1; i <= steps; ++i) {
      const Eigen::Array2i c = grid.CellOf(origin + (i * res) * dir);
      if (!grid.Contains(c.x(), c.y())) {
        ++count;
        continue;
      }
      const CellState state = grid.At(c.x(), c.y());
      if (state == CellState::kOccupied) break;
      if (state != CellState::kUnknown) continue;
      int& s = (*stamps)[grid.Index(c.x(), c.y())];
      if (s != stamp) s = stamp, ++count;
    }
  }
  return count;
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
  if (out.start_fits) out.start_m = grid.CellCenter(field.start_cell.x(), field.start_cell.y());
  std::vector<int> stamps(grid.cells().size(), -1);
  const double res = grid.resolution_m();
  const int tol = int(std::ceil(options.goal_tolerance_m / res));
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
      Eigen::Vector2d towards = Eigen::Vector2d::Zero();
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          if (grid.At(goal.x() + dx, goal.y() + dy) == CellState::kUnknown)
            towards += Eigen::Vector2d(dx, dy);
        }
      }
      f.facing_rad = std::atan2(towards.y(), towards.x());
      f.reachable = std::isfinite(best);
      f.path_cost_m = best;
      f.gain_m2 = double(VisibleUnknown(grid, f.goal_m, options.sensor_range_m,
                                        int(out.frontiers.size()), &stamps)) *
                  res * res;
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
