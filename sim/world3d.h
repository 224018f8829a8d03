// A 3-D world for a tilting 2-D laser: sim::World as the footprint of full-height walls (pillars,
// corridor walls), and a floor and a ceiling given as heights over the plane (a mine's undulating
// floor and roof). The 2-D World and its users are unchanged; World3 only adds the vertical.
// Ray casting: the wall distance from the footprint's exact grid traversal (World::CastRay on
// the ray's horizontal projection); floor and ceiling by marching the ray in steps of the
// footprint resolution and bisecting the first step that leaves floor < z < ceiling, to 0.1 mm
// (exact for planes; for smooth height functions the error is that of the bisection, provided
// the surface does not fold within one step).
// TiltingLaser: a 2-D scanner nodding about its own y axis (pitch) through tilt_steps angles,
// one planar scan per angle (sim::LaserModel's range noise and max range), giving 3-D points in
// the world frame — the sensor of a 3-D mine map.
// Thread-safety: World3 is immutable after construction (const casts from many threads); a
// TiltingLaser holds its random engine: one thread at a time.
#pragma once

#include <cstdint>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "core/pose2.h"
#include "sim/builtin_worlds.h"
#include "sim/world.h"

namespace adit::sim {

class World3 {
 public:
  using HeightFn = std::function<double(const Eigen::Vector2d& p_m)>;

  enum class Surface { kNone, kWall, kFloor, kCeiling };
  struct Hit {
    double range_m = 0;          // along the ray; max range when kNone
    Surface surface = Surface::kNone;
  };

  World3(World footprint, HeightFn floor_m, HeightFn ceiling_m);

  const World& footprint() const { return footprint_; }
  double FloorAt(const Eigen::Vector2d& p_m) const { return floor_m_(p_m); }
  double CeilingAt(const Eigen::Vector2d& p_m) const { return ceiling_m_(p_m); }

  // `direction` need not be unit length. An origin outside free space (in a wall, below the floor
  // or above the ceiling) hits at range 0.
  Hit CastRay(const Eigen::Vector3d& origin_m, const Eigen::Vector3d& direction, double max_range_m) const;

 private:
  bool InsideVertically(const Eigen::Vector3d& p) const {
    const Eigen::Vector2d xy = p.head<2>();
    return p.z() > floor_m_(xy) && p.z() < ceiling_m_(xy);
  }

  World footprint_;
  HeightFn floor_m_, ceiling_m_;
};

struct MineWorld3Options {
  MineGridOptions grid;
  double roof_height_m = 3.0;
  double floor_undulation_m = 0.15;  // amplitude of the floor's waves
  double roof_undulation_m = 0.25;
};

struct SimWorld3 {
  std::string name;
  World3 world;
  core::Pose2 start;
  std::vector<Eigen::Vector2d> route;
};

// mine_grid (same footprint and route as MakeMineGrid) with a wavy floor around z = 0 and a wavy
// roof around roof_height_m; the seed sets the footprint's roughness and the waves' phases.
SimWorld3 MakeMineWorld3(const MineWorld3Options& options, uint64_t seed);

struct TiltingLaserOptions {
  int num_beams = 181;
  double fov_rad = M_PI;
  double max_range_m = 30.0;
  double range_noise_sigma_m = 0.01;
  double tilt_min_rad = -M_PI / 4;  // pitch: negative looks down
  double tilt_max_rad = M_PI / 4;
  int tilt_steps = 31;
  uint64_t seed = 1;
  absl::Status Validate() const;
};

class TiltingLaser {
 public:
  explicit TiltingLaser(const TiltingLaserOptions& options);

  // One sweep from a sensor at (x, y, yaw) of `map_from_sensor` and height `height_m`: the
  // world-frame points of every beam with a return within max range.
  std::vector<Eigen::Vector3d> Sweep(const World3& world, const core::Pose2& map_from_sensor,
                                     double height_m);

 private:
  TiltingLaserOptions options_;
  std::mt19937_64 rng_;
};

}  // namespace adit::sim
