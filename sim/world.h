// A 2-D simulated world: a fine boolean occupancy raster (default 1 cm cells) built from simple
// shapes (segments, rectangles, circles) or from an occupancy image, with exact ray casting
// (grid traversal of Amanatides & Woo 1987: the distance to the first occupied cell's boundary).
// Seed of the simulator (docs/design.md "sim/"). Worlds are drawn either additively (walls as shapes in
// free space) or subtractively (Fill, then ClearRectangle carves corridors and rooms out of rock).
// 3-D: this class stays the 2-D footprint that a planar laser sees; sim/world3d.h's World3 adds
// floor and ceiling heights beside it and casts 3-D beams through it, so the 2-D API and its
// users do not change.
// Thread-safety: build from one thread; const ray casting from many.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"

namespace adit::sim {

class World {
 public:
  // A world covering [min, max] (metres) with cells of `resolution_m`; everything free.
  World(const Eigen::Vector2d& min_m, const Eigen::Vector2d& max_m, double resolution_m = 0.01);

  // From an 8-bit image (row 0 = top, as images are stored): pixels darker than
  // `occupied_below` are occupied. The image's bottom-left corner is at `origin_m`.
  static absl::StatusOr<World> FromImage(const std::vector<uint8_t>& pixels, int width, int height,
                                         double resolution_m, const Eigen::Vector2d& origin_m,
                                         uint8_t occupied_below = 128);
  // From a ROS map_server YAML and its image (PGM or PNG, core/map_io.h), e.g. the map.yaml that
  // `adit run` writes: occupied where the occupancy probability (255 - v) / 255 exceeds
  // `occupied_thresh`; unknown (205) and free pixels are free space. Errors name the file.
  static absl::StatusOr<World> FromRosMap(const std::string& yaml_path,
                                          double occupied_thresh = 0.65);

  // Shapes are rasterised with the given wall thickness (at least one cell).
  void AddSegment(const Eigen::Vector2d& a_m, const Eigen::Vector2d& b_m, double thickness_m = 0.05);
  void AddRectangleOutline(const Eigen::Vector2d& min_m, const Eigen::Vector2d& max_m,
                           double thickness_m = 0.05);
  void AddFilledRectangle(const Eigen::Vector2d& min_m, const Eigen::Vector2d& max_m);
  void AddFilledCircle(const Eigen::Vector2d& center_m, double radius_m);
  // Every cell occupied (solid rock), to carve free space from with ClearRectangle.
  void Fill();
  void ClearRectangle(const Eigen::Vector2d& min_m, const Eigen::Vector2d& max_m);

  bool IsOccupied(const Eigen::Vector2d& p_m) const;
  // Distance along the ray from `origin` in direction `angle_rad` to the first occupied cell,
  // or max_range_m when there is none within it (or the ray leaves the world).
  double CastRay(const Eigen::Vector2d& origin_m, double angle_rad, double max_range_m) const;

  double resolution_m() const { return resolution_m_; }
  const Eigen::Vector2d& min_m() const { return origin_m_; }
  Eigen::Vector2d max_m() const {
    return origin_m_ + resolution_m_ * Eigen::Vector2d(width_, height_);
  }

 private:
  bool Cell(int ix, int iy) const {
    return ix >= 0 && iy >= 0 && ix < width_ && iy < height_ &&
           cells_[size_t(iy) * size_t(width_) + size_t(ix)] != 0;
  }
  void Set(int ix, int iy, uint8_t value = 1) {
    if (ix >= 0 && iy >= 0 && ix < width_ && iy < height_) {
      cells_[size_t(iy) * size_t(width_) + size_t(ix)] = value;
    }
  }
  void SetRectangle(const Eigen::Vector2d& lo, const Eigen::Vector2d& hi, uint8_t value);

  Eigen::Vector2d origin_m_;
  double resolution_m_;
  int width_ = 0, height_ = 0;
  std::vector<uint8_t> cells_;
};

// Built-in worlds for tests.
// A closed corridor along x: length × width (inner), walls 5 cm, centred at the origin.
World MakeCorridorWorld(double length_m = 30.0, double width_m = 2.0);
// A rectangular loop of corridors around a solid block (outer size × inner block), with a few
// pillars and boxes so that every place is distinguishable; the centre line is a loop of
// about 2·(w + h) metres.
World MakeLoopWorld();

}  // namespace adit::sim
