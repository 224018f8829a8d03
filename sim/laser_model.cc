#include "sim/laser_model.h"

#include <algorithm>

namespace adit::sim {

LaserModel::LaserModel(const LaserModelOptions& options) : options_(options), rng_(options.seed) {}

core::LaserScan LaserModel::Scan(const World& world, const core::Pose2& map_from_laser,
                                 const core::Pose2& odometry_pose, double time_s) {
  core::LaserScan scan;
  scan.time_s = time_s;
  scan.sequence = sequence_++;
  scan.angle_min_rad = options_.angle_min_rad;
  scan.angle_increment_rad = options_.angle_increment_rad;
  scan.max_range_m = options_.max_range_m;
  scan.laser_pose = odometry_pose;
  scan.odom_pose = odometry_pose;
  scan.ranges_m.resize(size_t(options_.num_beams));
  std::normal_distribution<double> noise(0.0, options_.range_noise_sigma_m);
  for (int i = 0; i < options_.num_beams; ++i) {
    const double angle = map_from_laser.theta() + scan.angle(size_t(i));
    const double r = world.CastRay(map_from_laser.translation(), angle, options_.max_range_m);
    scan.ranges_m[size_t(i)] =
        r >= options_.max_range_m
            ? float(options_.max_range_m)
            : float(std::clamp(r + noise(rng_), 0.0, options_.max_range_m - 1e-3));
  }
  return scan;
}

}  // namespace adit::sim
