#include "backend/loop_closure/map_agreement.h"

#include <algorithm>
#include <cmath>
#include <deque>

namespace adit::backend {

namespace {

// Sliding-window maximum over n values at `in` with stride `stride`, window ±r, into `out`.
void MaxLine(const uint8_t* in, uint8_t* out, int n, size_t stride, int r, std::deque<int>* q) {
  q->clear();
  int next = 0;  // next index to enter the window
  for (int i = 0; i < n; ++i) {
    for (; next < n && next <= i + r; ++next) {
      while (!q->empty() && in[size_t(q->back()) * stride] <= in[size_t(next) * stride]) q->pop_back();
      q->push_back(next);
    }
    while (q->front() < i - r) q->pop_front();
    out[size_t(i) * stride] = in[size_t(q->front()) * stride];
  }
}

}  // namespace

std::vector<uint8_t> DilateCells(const core::GridGeometry& geometry, const std::vector<uint8_t>& cells,
                                 int radius_cells) {
  const int w = geometry.width, h = geometry.height;
  if (radius_cells <= 0 || w <= 0 || h <= 0 || cells.size() != size_t(w) * size_t(h)) return cells;
  std::vector<uint8_t> rows(cells.size()), out(cells.size());
  std::deque<int> q;
  for (int y = 0; y < h; ++y) {
    MaxLine(cells.data() + size_t(y) * size_t(w), rows.data() + size_t(y) * size_t(w), w, 1, radius_cells, &q);
  }
  for (int x = 0; x < w; ++x) MaxLine(rows.data() + x, out.data() + x, h, size_t(w), radius_cells, &q);
  return out;
}

MapAgreement EvaluateMapAgreement(const core::Pose2& old_from_new, const std::vector<PlacedPoints>& news,
                                  const std::vector<PlacedCells>& olds, double free_probability) {
  // Each old submap's frame from the old side's, and its bounds, once.
  struct Old {
    core::Pose2 submap_from_old;
    const core::GridGeometry* geometry;
    const uint8_t* cells;
  };
  std::vector<Old> old;
  old.reserve(olds.size());
  for (const PlacedCells& o : olds) {
    if (o.geometry == nullptr || o.cells == nullptr || o.geometry->width <= 0 || o.geometry->height <= 0) continue;
    old.push_back({o.pose.inverse(), o.geometry, o.cells});
  }
  // A byte at or below this is "free": probability (b - 1) / 254 < free_probability.
  const double free_byte = 1.0 + 254.0 * free_probability;
  MapAgreement a;
  for (const PlacedPoints& n : news) {
    if (n.points == nullptr) continue;
    const core::Pose2 old_from_submap = old_from_new * n.pose;
    for (const core::Point2& p : *n.points) {
      const Eigen::Vector2d w = old_from_submap * p.cast<double>();
      ++a.points;
      int best = 0;  // best byte among the old submaps that know the cell (0: none)
      for (const Old& o : old) {
        const Eigen::Vector2d q = o.submap_from_old * w;
        const core::GridGeometry& g = *o.geometry;
        const double fx = std::floor((q.x() - g.origin_m.x()) / g.resolution_m);
        const double fy = std::floor((q.y() - g.origin_m.y()) / g.resolution_m);
        if (!(fx >= 0 && fy >= 0 && fx < g.width && fy < g.height)) continue;
        const uint8_t b = o.cells[size_t(fy) * size_t(g.width) + size_t(fx)];
        if (b > best) best = b;
      }
      if (best == 0) continue;
      ++a.known;
      a.probability_sum += (best - 1) / 254.0;
      if (best < free_byte) ++a.contradicted;
    }
  }
  return a;
}

}  // namespace adit::backend
