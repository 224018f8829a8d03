// Helpers for the planning tests: small cost grids drawn with rectangles (metres), and 3-D
// point clouds of a flat floor with features on it.
#pragma once

#include <cmath>
#include <memory>
#include <vector>

#include <Eigen/Core>

#include "backend/planning/terrain.h"

namespace adit::backend::planning::testing {

// A w_m x h_m grid at `res`, origin (0, 0), every cell free (cost 0, known).
inline CostGrid FreeGrid(double w_m, double h_m, double res = 0.05) {
  CostGrid g;
  g.geometry.resolution_m = res;
  g.geometry.width = int(std::lround(w_m / res));
  g.geometry.height = int(std::lround(h_m / res));
  g.cost.assign(size_t(g.width()) * g.height(), 0.0f);
  g.unknown.assign(g.cost.size(), 0);
  return g;
}

// Sets the cells whose centres are inside [x0, x1] x [y0, y1] to `cost` (1 = wall).
inline void Fill(CostGrid* g, double x0, double y0, double x1, double y1, float cost = 1.0f) {
  for (int iy = 0; iy < g->height(); ++iy) {
    for (int ix = 0; ix < g->width(); ++ix) {
      const Eigen::Vector2d c = g->CellCenter(ix, iy);
      if (c.x() >= x0 && c.x() <= x1 && c.y() >= y0 && c.y() <= y1) g->cost[g->Index(ix, iy)] = cost;
    }
  }
}

// A wall of `thickness` around the border of the grid.
inline void Border(CostGrid* g, double thickness = 0.1) {
  const double w = g->width() * g->geometry.resolution_m, h = g->height() * g->geometry.resolution_m;
  Fill(g, 0, 0, w, thickness);
  Fill(g, 0, h - thickness, w, h);
  Fill(g, 0, 0, thickness, h);
  Fill(g, w - thickness, 0, w, h);
}

// Points of a flat floor at z = 0 over [0, w] x [0, h], every `step` metres.
inline std::vector<Eigen::Vector3d> Floor(double w_m, double h_m, double step = 0.025) {
  std::vector<Eigen::Vector3d> points;
  for (double y = step / 2; y < h_m; y += step) {
    for (double x = step / 2; x < w_m; x += step) points.emplace_back(x, y, 0.0);
  }
  return points;
}

}  // namespace adit::backend::planning::testing
