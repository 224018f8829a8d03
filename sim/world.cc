#include "sim/world.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "absl/strings/str_cat.h"
#include "core/map_io.h"

namespace adit::sim {

World::World(const Eigen::Vector2d& min_m, const Eigen::Vector2d& max_m, double resolution_m)
    : origin_m_(min_m), resolution_m_(resolution_m) {
  width_ = std::max(1, int(std::ceil((max_m.x() - min_m.x()) / resolution_m)));
  height_ = std::max(1, int(std::ceil((max_m.y() - min_m.y()) / resolution_m)));
  cells_.assign(size_t(width_) * size_t(height_), 0);
}

absl::StatusOr<World> World::FromImage(const std::vector<uint8_t>& pixels, int width, int height,
                                       double resolution_m, const Eigen::Vector2d& origin_m,
                                       uint8_t occupied_below) {
  if (width <= 0 || height <= 0 || pixels.size() != size_t(width) * size_t(height)) {
    return absl::InvalidArgumentError(
        absl::StrCat("image has ", pixels.size(), " pixels, expected ", width, "x", height));
  }
  if (!(resolution_m > 0)) return absl::InvalidArgumentError("resolution must be positive");
  World world(origin_m, origin_m + resolution_m * Eigen::Vector2d(width, height), resolution_m);
  for (int row = 0; row < height; ++row) {
    for (int x = 0; x < width; ++x) {
      if (pixels[size_t(row) * size_t(width) + size_t(x)] < occupied_below) {
        world.Set(x, height - 1 - row);
      }
    }
  }
  return world;
}

absl::StatusOr<World> World::FromRosMap(const std::string& yaml_path, double occupied_thresh) {
  if (!(occupied_thresh > 0 && occupied_thresh < 1)) {
    return absl::InvalidArgumentError(
        absl::StrCat(yaml_path, ": occupied_thresh must be in (0, 1), got ", occupied_thresh));
  }
  absl::StatusOr<core::MapImage> image = core::ReadRosMap(yaml_path);
  if (!image.ok()) return image.status();
  // p = (255 - v) / 255 > thresh  <=>  v < 255 (1 - thresh).
  const double below = 255.0 * (1.0 - occupied_thresh);
  const uint8_t occupied_below = uint8_t(std::clamp(std::ceil(below), 1.0, 255.0));
  absl::StatusOr<World> world = FromImage(image->pixels, image->width, image->height,
                                          image->resolution_m, image->origin_m, occupied_below);
  if (!world.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(yaml_path, ": ", world.status().message()));
  }
  return world;
}

void World::AddSegment(const Eigen::Vector2d& a, const Eigen::Vector2d& b, double thickness_m) {
  const double half = std::max(thickness_m, resolution_m_) / 2;
  const Eigen::Vector2d lo = a.cwiseMin(b).array() - half, hi = a.cwiseMax(b).array() + half;
  const int x0 = int(std::floor((lo.x() - origin_m_.x()) / resolution_m_));
  const int x1 = int(std::floor((hi.x() - origin_m_.x()) / resolution_m_));
  const int y0 = int(std::floor((lo.y() - origin_m_.y()) / resolution_m_));
  const int y1 = int(std::floor((hi.y() - origin_m_.y()) / resolution_m_));
  const Eigen::Vector2d d = b - a;
  const double len2 = std::max(d.squaredNorm(), 1e-12);
  for (int iy = y0; iy <= y1; ++iy) {
    for (int ix = x0; ix <= x1; ++ix) {
      const Eigen::Vector2d c = origin_m_ + resolution_m_ * Eigen::Vector2d(ix + 0.5, iy + 0.5);
      const double t = std::clamp((c - a).dot(d) / len2, 0.0, 1.0);
      if ((a + t * d - c).norm() <= half) Set(ix, iy);
    }
  }
}

void World::AddRectangleOutline(const Eigen::Vector2d& lo, const Eigen::Vector2d& hi,
                                double thickness_m) {
  AddSegment({lo.x(), lo.y()}, {hi.x(), lo.y()}, thickness_m);
  AddSegment({hi.x(), lo.y()}, {hi.x(), hi.y()}, thickness_m);
  AddSegment({hi.x(), hi.y()}, {lo.x(), hi.y()}, thickness_m);
  AddSegment({lo.x(), hi.y()}, {lo.x(), lo.y()}, thickness_m);
}

void World::SetRectangle(const Eigen::Vector2d& lo, const Eigen::Vector2d& hi, uint8_t value) {
  for (int iy = int(std::floor((lo.y() - origin_m_.y()) / resolution_m_));
       iy < int(std::ceil((hi.y() - origin_m_.y()) / resolution_m_)); ++iy) {
    for (int ix = int(std::floor((lo.x() - origin_m_.x()) / resolution_m_));
         ix < int(std::ceil((hi.x() - origin_m_.x()) / resolution_m_)); ++ix) {
      Set(ix, iy, value);
    }
  }
}

void World::AddFilledRectangle(const Eigen::Vector2d& lo, const Eigen::Vector2d& hi) {
  SetRectangle(lo, hi, 1);
}

void World::Fill() { std::fill(cells_.begin(), cells_.end(), uint8_t{1}); }

void World::ClearRectangle(const Eigen::Vector2d& lo, const Eigen::Vector2d& hi) {
  SetRectangle(lo, hi, 0);
}

void World::AddFilledCircle(const Eigen::Vector2d& center, double radius_m) {
  const int x0 = int(std::floor((center.x() - radius_m - origin_m_.x()) / resolution_m_));
  const int x1 = int(std::ceil((center.x() + radius_m - origin_m_.x()) / resolution_m_));
  const int y0 = int(std::floor((center.y() - radius_m - origin_m_.y()) / resolution_m_));
  const int y1 = int(std::ceil((center.y() + radius_m - origin_m_.y()) / resolution_m_));
  for (int iy = y0; iy <= y1; ++iy) {
    for (int ix = x0; ix <= x1; ++ix) {
      const Eigen::Vector2d c = origin_m_ + resolution_m_ * Eigen::Vector2d(ix + 0.5, iy + 0.5);
      if ((c - center).norm() <= radius_m) Set(ix, iy);
    }
  }
}

bool World::IsOccupied(const Eigen::Vector2d& p) const {
  return Cell(int(std::floor((p.x() - origin_m_.x()) / resolution_m_)),
              int(std::floor((p.y() - origin_m_.y()) / resolution_m_)));
}

double World::CastRay(const Eigen::Vector2d& origin, double angle_rad, double max_range_m) const {
  const Eigen::Vector2d o = (origin - origin_m_) / resolution_m_;
  const double dx = std::cos(angle_rad), dy = std::sin(angle_rad);
  int x = int(std::floor(o.x())), y = int(std::floor(o.y()));
  if (Cell(x, y)) return 0.0;
  const double inf = std::numeric_limits<double>::infinity();
  const int step_x = dx > 0 ? 1 : -1, step_y = dy > 0 ? 1 : -1;
  const double t_delta_x = dx != 0 ? std::abs(1.0 / dx) : inf;
  const double t_delta_y = dy != 0 ? std::abs(1.0 / dy) : inf;
  double t_max_x = dx > 0 ? (x + 1 - o.x()) * t_delta_x : (dx < 0 ? (o.x() - x) * t_delta_x : inf);
  double t_max_y = dy > 0 ? (y + 1 - o.y()) * t_delta_y : (dy < 0 ? (o.y() - y) * t_delta_y : inf);
  const double max_t = max_range_m / resolution_m_;
  while (true) {
    double t;
    if (t_max_x < t_max_y) {
      t = t_max_x;
      t_max_x += t_delta_x;
      x += step_x;
    } else {
      t = t_max_y;
      t_max_y += t_delta_y;
      y += step_y;
    }
    if (t > max_t || x < 0 || y < 0 || x >= width_ || y >= height_) return max_range_m;
    if (Cell(x, y)) return t * resolution_m_;
  }
}

World MakeCorridorWorld(double length_m, double width_m) {
  const double hl = length_m / 2, hw = width_m / 2;
  World world({-hl - 1, -hw - 1}, {hl + 1, hw + 1}, 0.01);
  world.AddRectangleOutline({-hl, -hw}, {hl, hw}, 0.05);
  return world;
}

World MakeLoopWorld() {
  // Outer walls 20 x 14 m, inner block 14 x 8 m: corridors 3 m wide all around.
  World world({-11, -8}, {11, 8}, 0.01);
  world.AddRectangleOutline({-10, -7}, {10, 7}, 0.05);
  world.AddFilledRectangle({-7, -4}, {7, 4});
  // Features so that places differ, all at least 0.6 m off the corridors' centre lines.
  world.AddFilledCircle({-9.3, 6.3}, 0.25);
  world.AddFilledCircle({3.0, -6.5}, 0.2);
  world.AddFilledRectangle({9.2, -2.0}, {10.0, -1.2});
  world.AddFilledRectangle({-1.0, 6.2}, {0.2, 7.0});
  world.AddFilledRectangle({-10.0, -1.0}, {-9.4, 0.5});
  world.AddFilledCircle({-4.0, -6.6}, 0.25);
  world.AddFilledRectangle({5.0, 4.0}, {5.6, 4.6});
  world.AddFilledRectangle({-7.6, -3.0}, {-7.0, -2.0});
  world.AddFilledCircle({9.3, 6.3}, 0.35);
  world.AddFilledRectangle({1.5, -4.6}, {2.5, -4.0});
  // Door recesses and cabinets along the walls, irregularly spaced as in an office corridor.
  for (double x : {-6.1, -2.7, 0.9, 4.6, 6.2}) world.AddFilledRectangle({x, -7.0}, {x + 0.4, -6.7});
  for (double x : {-5.3, -1.4, 3.3}) world.AddFilledRectangle({x, 6.75}, {x + 0.7, 7.0});
  for (double y : {-5.6, 1.7, 4.9}) world.AddFilledRectangle({9.7, y}, {10.0, y + 0.5});
  for (double y : {-6.2, 2.6}) world.AddFilledRectangle({-10.0, y}, {-9.65, y + 0.9});
  for (double x : {-3.4, 2.9}) world.AddFilledRectangle({x, -4.0}, {x + 0.3, -3.7});
  world.AddFilledCircle({-1.5, 4.3}, 0.2);
  return world;
}

}  // namespace adit::sim
