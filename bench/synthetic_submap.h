// A synthetic submap of a straight corridor for the server benchmarks (sizes by argument):
// a grid of side × side cells at 0.05 m with two walls and noisy posts, `points` points on a
// wall, 25 scan poses, 5 m from the previous submap.
// Header-only; thread-safety: pure function (the caller's rng).
#pragma once

#include <random>
#include <string>

#include "adit/v1/common.pb.h"

namespace adit::bench {

inline adit::v1::Submap MakeSubmap(const std::string& robot, int64_t index, int side, int points,
                            std::mt19937& rng) {
  adit::v1::Submap s;
  s.set_robot(robot);
  s.set_index(index);
  s.set_first_scan_time_s(10.0 * double(index));
  s.set_last_scan_time_s(10.0 * double(index) + 9.0);
  auto* g = s.mutable_grid()->mutable_geometry();
  const double res = 0.05;
  g->set_resolution_m(res);
  g->set_origin_x_m(-side * res / 2);
  g->set_origin_y_m(-side * res / 2);
  g->set_width(side);
  g->set_height(side);
  std::string cells(size_t(side) * size_t(side), '\0');
  std::uniform_int_distribution<int> noise(0, 9);
  for (int iy = side / 4; iy < 3 * side / 4; ++iy) {
    for (int ix = 0; ix < side; ++ix) {
      const bool wall = iy == side / 4 || iy == 3 * side / 4 - 1 || (ix % 37 == 0 && noise(rng) < 3);
      cells[size_t(iy) * size_t(side) + size_t(ix)] = char(wall ? 240 + noise(rng) : 10 + noise(rng));
    }
  }
  s.mutable_grid()->set_cells(cells);
  std::uniform_real_distribution<float> u(-float(side * res / 2), float(side * res / 2));
  for (int i = 0; i < points; ++i) {
    s.add_points_xy(u(rng));
    s.add_points_xy(float(side * res / 4));
  }
  for (int i = 0; i < 25; ++i) {
    auto* p = s.add_scan_poses();
    p->set_time_s(10.0 * double(index) + 0.36 * i);
    p->mutable_pose()->set_x_m(0.2 * i - 2.5);
  }
  s.mutable_previous_from_this()->set_x_m(index == 0 ? 0.0 : 5.0);
  const double cov[9] = {0.01, 0, 0, 0, 0.01, 0, 0, 0, 0.002};
  for (double v : cov) s.mutable_covariance()->add_values(v);
  s.mutable_local_pose()->set_x_m(5.0 * double(index));
  return s;
}

}  // namespace adit::bench
