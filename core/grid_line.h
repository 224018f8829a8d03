// Grid traversal of a segment between two cells (Bresenham's line algorithm), shared by the
// occupancy grids' ray insertion (core::OccupancyGrid, core::TiledOccupancyGrid).
// Thread-safety: a pure function.
#pragma once

#include <cstdlib>

#include <Eigen/Core>

namespace adit::core {

// Visits the cells of the segment a->b in order, both ends included: visit(x, y, last) with
// last = true for b only.
template <typename F>
void TraceLine(Eigen::Array2i a, Eigen::Array2i b, F&& visit) {
  const int dx = std::abs(b.x() - a.x()), sx = a.x() < b.x() ? 1 : -1;
  const int dy = -std::abs(b.y() - a.y()), sy = a.y() < b.y() ? 1 : -1;
  int err = dx + dy;
  int x = a.x(), y = a.y();
  while (true) {
    const bool last = x == b.x() && y == b.y();
    visit(x, y, last);
    if (last) break;
    const int e2 = 2 * err;
    if (e2 >= dy) { err += dy; x += sx; }
    if (e2 <= dx) { err += dx; y += sy; }
  }
}

}  // namespace adit::core
