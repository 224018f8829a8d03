// A 2-D laser range finder model: beams cast into a sim::World from a sensor pose, with seeded
// Gaussian range noise; beams without a return within max range report max_range (the
// sensor's "no return" reading, as in CARMEN logs). Produces core::LaserScan values.
// Thread-safety: a LaserModel holds its random engine: one thread at a time.
#pragma once

#include <cstdint>
#include <random>

#include "core/laser_scan.h"
#include "core/pose2.h"
#include "sim/world.h"

namespace adit::sim {

struct LaserModelOptions {
  int num_beams = 180;
  double angle_min_rad = -M_PI / 2;
  double angle_increment_rad = M_PI / 180;
  double max_range_m = 30.0;
  double range_noise_sigma_m = 0.01;
  uint64_t seed = 1;
};

class LaserModel {
 public:
  explicit LaserModel(const LaserModelOptions& options = {});

  // A scan taken at `map_from_laser`; laser_pose/odom_pose are set to `odometry_pose` (the
  // caller's noisy odometry, identity mount offset).
  core::LaserScan Scan(const World& world, const core::Pose2& map_from_laser,
                       const core::Pose2& odometry_pose, double time_s);

  const LaserModelOptions& options() const { return options_; }

 private:
  LaserModelOptions options_;
  std::mt19937_64 rng_;
  int64_t sequence_ = 0;
};

}  // namespace adit::sim
