// How a submap is drawn into the global map's cells: shared by AssembleGlobalMap (one map of a
// region at any resolution) and the TiledMapBuilder (fixed tiles at one resolution), so both give
// the same cells. The map's cells lie on a lattice anchored at the map frame's origin: cell
// (ix, iy) covers [ix·res, (ix+1)·res) × [iy·res, (iy+1)·res); a map cell takes the log-odds of
// the submap cell under its centre (nearest neighbour), summed over submaps.
// Internal to the back-end. Thread-safety: pure functions.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <utility>

#include <Eigen/Core>

#include "core/occupancy_grid.h"
#include "core/pose2.h"

namespace adit::backend::map_draw {

struct Box {
  Eigen::Vector2d lo = Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector2d hi = Eigen::Vector2d::Constant(-std::numeric_limits<double>::infinity());
  void Add(const Eigen::Vector2d& p) { lo = lo.cwiseMin(p); hi = hi.cwiseMax(p); }
  bool Empty() const { return !(lo.x() <= hi.x() && lo.y() <= hi.y()); }
};

// The map-frame box of a submap's grid at its pose.
inline Box SubmapBoxInMap(const core::Pose2& map_from_submap, const core::GridGeometry& g) {
  Box box;
  const Eigen::Vector2d size(g.width * g.resolution_m, g.height * g.resolution_m);
  for (int cx = 0; cx <= 1; ++cx)
    for (int cy = 0; cy <= 1; ++cy)
      box.Add(map_from_submap * (g.origin_m + Eigen::Vector2d(cx * size.x(), cy * size.y())));
  return box;
}

// Log-odds of a submap cell's byte (probability clamped to [0.02, 0.98]); 0 for unknown.
inline const std::array<float, 256>& LogOddsOfByte() {
  static const std::array<float, 256> table = [] {
    std::array<float, 256> t{};
    for (int b = 1; b < 256; ++b) {
      const double p = std::clamp(core::OccupancyGrid::ByteToProbability(uint8_t(b)), 0.02, 0.98);
      t[b] = float(std::log(p / (1 - p)));
    }
    return t;
  }();
  return table;
}

// Calls visit(ix, iy, byte) for every lattice cell of [x0, x1] × [y0, y1] (inclusive, lattice
// indices at resolution res) whose centre falls in the submap's grid, with the byte of the
// submap cell under it (0: unknown). `cells` are the submap's decoded grid cells.
template <typename Visit>
void ForEachSubmapCell(const core::Pose2& map_from_submap, const core::GridGeometry& g,
                       const uint8_t* cells, double res, int64_t x0, int64_t y0, int64_t x1,
                       int64_t y1, Visit&& visit) {
  const Box b = SubmapBoxInMap(map_from_submap, g);
  // In double first: a far-flung submap must not overflow an index.
  const double lo_x = std::max(double(x0), std::floor(b.lo.x() / res));
  const double lo_y = std::max(double(y0), std::floor(b.lo.y() / res));
  const double hi_x = std::min(double(x1), std::floor(b.hi.x() / res));
  const double hi_y = std::min(double(y1), std::floor(b.hi.y() / res));
  if (!(lo_x <= hi_x && lo_y <= hi_y)) return;
  // The submap cell (in cell units) under lattice cell (x, y)'s centre is affine in (x, y):
  // c = k + x·ax + y·ay. Evaluated per cell from (x, y) alone, so every caller gets the same
  // value for the same cell whatever range it draws (tiles and whole maps agree exactly).
  const core::Pose2 submap_from_map = map_from_submap.inverse();
  const Eigen::Matrix2d r = submap_from_map.rotation();
  const Eigen::Vector2d t = submap_from_map.translation();
  const double inv = 1.0 / g.resolution_m;
  const Eigen::Vector2d ax = r.col(0) * (res * inv);
  const Eigen::Vector2d ay = r.col(1) * (res * inv);
  const Eigen::Vector2d k = (r * Eigen::Vector2d(0.5 * res, 0.5 * res) + t - g.origin_m) * inv;
  const double width = g.width, height = g.height;
  const int64_t stride = g.width;
  for (int64_t y = int64_t(lo_y); y <= int64_t(hi_y); ++y) {
    const Eigen::Vector2d row = k + double(y) * ay;
    // The row's cells whose centre falls in the submap grid: c.x and c.y are affine in x, so
    // the span is solved for, widened by a cell each side (the check below stays exact).
    double from = lo_x, to = hi_x;
    const auto clip = [&](double c0, double step, double size) {
      if (std::abs(step) < 1e-12) return;  // constant along the row: the check decides
      double a = (0.0 - c0) / step, b = (size - c0) / step;
      if (a > b) std::swap(a, b);
      from = std::max(from, std::floor(a) - 1);
      to = std::min(to, std::ceil(b) + 1);
    };
    clip(row.x(), ax.x(), width);
    clip(row.y(), ax.y(), height);
    if (!(from <= to)) continue;
    const double rx = row.x(), ry = row.y(), sx = ax.x(), sy = ax.y();
    for (int64_t x = int64_t(from); x <= int64_t(to); ++x) {
      const double cx = rx + double(x) * sx;
      const double cy = ry + double(x) * sy;
      if (!(cx >= 0 && cy >= 0 && cx < width && cy < height)) continue;
      // Non-negative and below the size: truncation to int64 is the floor.
      visit(x, y, cells[int64_t(cy) * stride + int64_t(cx)]);
    }
  }
}

// Calls add(ix, iy, log_odds) for every known submap cell under a lattice cell of
// [x0, x1] × [y0, y1] (inclusive, lattice indices at resolution res), within the submap's box.
// `cells` are the submap's decoded grid cells.
template <typename Add>
void DrawSubmap(const core::Pose2& map_from_submap, const core::GridGeometry& g,
                const uint8_t* cells, double res, int64_t x0, int64_t y0, int64_t x1, int64_t y1,
                Add&& add) {
  const std::array<float, 256>& log_odds = LogOddsOfByte();
  ForEachSubmapCell(map_from_submap, g, cells, res, x0, y0, x1, y1,
                    [&](int64_t x, int64_t y, uint8_t byte) {
                      if (byte != 0) add(x, y, log_odds[byte]);
                    });
}

// DrawSubmap into a window's buffers without a branch per cell (the tiles' redraw): for the
// lattice cells [x0, x0 + size) × [y0, y0 + size), sum[i] += log-odds and known[i] |= known,
// i = (y - y0)·size + (x - x0). The same cells and values as DrawSubmap (an unknown cell adds
// 0 and marks nothing).
inline void DrawSubmapSums(const core::Pose2& map_from_submap, const core::GridGeometry& g,
                           const uint8_t* cells, double res, int64_t x0, int64_t y0, int size,
                           float* sum, uint8_t* known) {
  const std::array<float, 256>& log_odds = LogOddsOfByte();  // log_odds[0] == 0
  ForEachSubmapCell(map_from_submap, g, cells, res, x0, y0, x0 + size - 1, y0 + size - 1,
                    [&](int64_t x, int64_t y, uint8_t byte) {
                      const int64_t i = (y - y0) * size + (x - x0);
                      sum[i] += log_odds[byte];
                      known[i] |= uint8_t(byte != 0);
                    });
}

// The clamp of the summed log-odds (the global map's OccupancyGridOptions).
inline constexpr float kMapLogOddsLimit = 50.f;

}  // namespace adit::backend::map_draw
