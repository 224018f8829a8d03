#include "frontend/exploration/exploration_grid.h"

#include <cmath>
#include <limits>
#include <queue>
#include <utility>

#include "core/occupancy_grid.h"

namespace adit::exploration {
namespace {

constexpr float kSqrt2 = 1.41421356f;
constexpr int kDx[8] = {1, -1, 0, 0, 1, 1, -1, -1};
constexpr int kDy[8] = {0, 0, 1, -1, 1, -1, 1, -1};

using QueueEntry = std::pair<float, uint32_t>;  // (cost, cell index)
using MinQueue = std::priority_queue<QueueEntry, std::vector<QueueEntry>, std::greater<>>;

}  // namespace

ExplorationGrid::ExplorationGrid(const core::GridGeometry& geometry, std::vector<CellState> cells)
    : geometry_(geometry), cells_(std::move(cells)) {
  for (CellState c : cells_) known_ += c != CellState::kUnknown;
}

ExplorationGrid ExplorationGrid::FromOccupancyGrid(const core::OccupancyGrid& grid,
                                                   const CellThresholds& thresholds) {
  std::vector<CellState> cells(size_t(grid.width()) * size_t(grid.height()), CellState::kUnknown);
  for (int y = 0; y < grid.height(); ++y) {
    for (int x = 0; x < grid.width(); ++x) {
      if (!grid.IsKnown(x, y)) continue;
      const double p = grid.Probability(x, y);
      CellState& c = cells[size_t(y) * size_t(grid.width()) + size_t(x)];
      if (p < thresholds.free_below)
        c = CellState::kFree;
      else if (p > thresholds.occupied_above)
        c = CellState::kOccupied;
    }
  }
  return ExplorationGrid(grid.geometry(), std::move(cells));
}

Eigen::Array2i ExplorationGrid::CellOf(const Eigen::Vector2d& p_m) const {
  const Eigen::Vector2d c = (p_m - geometry_.origin_m) / geometry_.resolution_m;
  return {int(std::floor(c.x())), int(std::floor(c.y()))};
}

Eigen::Vector2d ExplorationGrid::CellCenter(int x, int y) const {
  return geometry_.origin_m + geometry_.resolution_m * Eigen::Vector2d(x + 0.5, y + 0.5);
}

std::vector<float> Clearance(const ExplorationGrid& grid, double cap_m) {
  // Borgefors' two-pass chamfer transform with the 3 × 3 mask (1, √2): exactly the 8-neighbour
  // path distance, in two raster scans instead of a priority queue.
  const float res = float(grid.resolution_m()), diag = res * kSqrt2, cap = float(cap_m);
  const int w = grid.width(), h = grid.height();
  std::vector<float> d(grid.cells().size(), cap);
  for (size_t i = 0; i < d.size(); ++i) {
    if (grid.cells()[i] == CellState::kOccupied) d[i] = 0;
  }
  auto relax = [&](int x, int y, int nx, int ny, float step) {
    if (nx < 0 || ny < 0 || nx >= w || ny >= h) return;
    float& here = d[grid.Index(x, y)];
    here = std::min(here, d[grid.Index(nx, ny)] + step);
  };
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      relax(x, y, x - 1, y, res), relax(x, y, x, y - 1, res);
      relax(x, y, x - 1, y - 1, diag), relax(x, y, x + 1, y - 1, diag);
    }
  }
  for (int y = h - 1; y >= 0; --y) {
    for (int x = w - 1; x >= 0; --x) {
      relax(x, y, x + 1, y, res), relax(x, y, x, y + 1, res);
      relax(x, y, x + 1, y + 1, diag), relax(x, y, x - 1, y + 1, diag);
    }
  }
  for (float& v : d) v = std::min(v, cap);
  return d;
}

PathField ComputePathField(const ExplorationGrid& grid, const std::vector<float>& clearance_m,
                           const Eigen::Vector2d& start_m, double radius_m, double start_snap_m,
                           double max_cost_m) {
  PathField field;
  field.cost_m.assign(grid.cells().size(), PathField::kUnreached);
  const float res = float(grid.resolution_m());
  auto fits = [&](int x, int y) {
    return grid.At(x, y) == CellState::kFree && clearance_m[grid.Index(x, y)] >= float(radius_m);
  };
  // The start: the robot's cell, or the nearest cell it fits on within start_snap_m.
  const Eigen::Array2i robot = grid.CellOf(start_m);
  const int snap = int(std::ceil(start_snap_m / grid.resolution_m()));
  double best = std::numeric_limits<double>::infinity();
  for (int dy = -snap; dy <= snap; ++dy) {
    for (int dx = -snap; dx <= snap; ++dx) {
      const int x = robot.x() + dx, y = robot.y() + dy;
      if (!fits(x, y)) continue;
      const double dist = (grid.CellCenter(x, y) - start_m).norm();
      if (dist <= std::max(start_snap_m, 0.5 * grid.resolution_m()) && dist < best) {
        best = dist;
        field.start_cell = {x, y};
      }
    }
  }
  if (field.start_cell.x() < 0) return field;
  MinQueue queue;
  const size_t s = grid.Index(field.start_cell.x(), field.start_cell.y());
  field.cost_m[s] = float(best);
  queue.emplace(float(best), uint32_t(s));
  while (!queue.empty()) {
    const auto [cost, index] = queue.top();
    queue.pop();
    if (cost > field.cost_m[index]) continue;
    const int x = int(index % uint32_t(grid.width())), y = int(index / uint32_t(grid.width()));
    for (int k = 0; k < 8; ++k) {
      const int nx = x + kDx[k], ny = y + kDy[k];
      if (!fits(nx, ny)) continue;
      if (k >= 4 && (!fits(x + kDx[k], y) || !fits(x, y + kDy[k]))) continue;  // no corner cutting
      const float next = cost + res * (k < 4 ? 1.0f : kSqrt2);
      if (next > max_cost_m) continue;
      const size_t n = grid.Index(nx, ny);
      if (next < field.cost_m[n]) {
        field.cost_m[n] = next;
        queue.emplace(next, uint32_t(n));
      }
    }
  }
  return field;
}

}  // namespace adit::exploration
