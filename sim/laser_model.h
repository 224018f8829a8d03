// A 2-D laser range finder model: beams cast into a sim::World from a sensor pose (exact ray
// casting, World::CastRay), with seeded errors per beam, in this order:
//   dropout        with p_dropout: the reading is `dropout_range_m` (0: the "no data" value that
//                  readers drop below their min range);
//   max range      with p_max_range: a spurious "no return" (the reading is max_range_m);
//   long return    with p_spurious_long: uniform between the true distance and max range (a
//                  beam through glass or a specular reflection);
//   otherwise      the true distance + N(0, range_noise_sigma_m), clamped to [0, max range);
// beams without a return within max range report max_range_m (the sensor's "no return" reading,
// as in CARMEN logs). The error model is the beam model of Thrun et al., Probabilistic Robotics
// §6.3, without its short-return term. With every probability 0 no extra random numbers are
// drawn, so the noise stream is that of the plain Gaussian model. Produces core::LaserScan values.
// Thread-safety: a LaserModel holds its random engine: one thread at a time.
#pragma once

#include <cmath>
#include <cstdint>
#include <random>

#include "absl/status/status.h"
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
  double p_dropout = 0;
  double dropout_range_m = 0;
  double p_max_range = 0;
  double p_spurious_long = 0;
  uint64_t seed = 1;

  // num_beams beams evenly over fov_rad, centred on the heading, the end beams on its edges
  // (the ROBOTLASER1 convention: increment = fov / (n - 1)).
  void SetFieldOfView(int beams, double fov_rad);
  // InvalidArgument naming the field.
  absl::Status Validate() const;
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
  float Reading(double true_range_m, std::normal_distribution<double>& noise);

  LaserModelOptions options_;
  std::mt19937_64 rng_;
  int64_t sequence_ = 0;
};

}  // namespace adit::sim
