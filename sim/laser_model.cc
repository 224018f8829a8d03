#include "sim/laser_model.h"

#include <algorithm>

#include "absl/strings/str_cat.h"

namespace adit::sim {

void LaserModelOptions::SetFieldOfView(int beams, double fov_rad) {
  num_beams = beams;
  angle_min_rad = -fov_rad / 2;
  angle_increment_rad = beams > 1 ? fov_rad / double(beams - 1) : 0.0;
}

absl::Status LaserModelOptions::Validate() const {
  auto bad = [](const char* field, double value, const char* want) {
    return absl::InvalidArgumentError(absl::StrCat("laser: ", field, " must be ", want, ", got ", value));
  };
  if (num_beams < 1 || num_beams > 100000) return bad("num_beams", num_beams, "in [1, 100000]");
  if (!(angle_increment_rad >= 0) || !std::isfinite(angle_min_rad)) {
    return bad("angle_increment_rad", angle_increment_rad, ">= 0 (and angle_min_rad finite)");
  }
  if (!(max_range_m > 0) || !std::isfinite(max_range_m)) return bad("max_range_m", max_range_m, "> 0");
  if (!(range_noise_sigma_m >= 0)) return bad("range_noise_sigma_m", range_noise_sigma_m, ">= 0");
  if (!(dropout_range_m >= 0 && dropout_range_m < max_range_m)) {
    return bad("dropout_range_m", dropout_range_m, "in [0, max_range_m)");
  }
  for (auto [field, p] : {std::pair{"p_dropout", p_dropout}, {"p_max_range", p_max_range},
                          {"p_spurious_long", p_spurious_long}}) {
    if (!(p >= 0 && p <= 1)) return bad(field, p, "in [0, 1]");
  }
  if (p_dropout + p_max_range + p_spurious_long > 1) {
    return bad("p_dropout + p_max_range + p_spurious_long", p_dropout + p_max_range + p_spurious_long,
               "<= 1");
  }
  return absl::OkStatus();
}

LaserModel::LaserModel(const LaserModelOptions& options) : options_(options), rng_(options.seed) {}

float LaserModel::Reading(double r, std::normal_distribution<double>& noise) {
  const double max_range = options_.max_range_m;
  const double p_error = options_.p_dropout + options_.p_max_range + options_.p_spurious_long;
  if (p_error > 0) {
    const double u = std::uniform_real_distribution<double>(0.0, 1.0)(rng_);
    if (u < options_.p_dropout) return float(options_.dropout_range_m);
    if (u < options_.p_dropout + options_.p_max_range) return float(max_range);
    if (u < p_error) {
      const double from = std::min(r, max_range);
      return float(std::uniform_real_distribution<double>(from, max_range)(rng_));
    }
  }
  if (r >= max_range) return float(max_range);
  if (options_.range_noise_sigma_m == 0) return float(std::min(r, max_range - 1e-3));
  return float(std::clamp(r + noise(rng_), 0.0, max_range - 1e-3));
}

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
  // One distribution per scan (it caches every second normal deviate).
  std::normal_distribution<double> noise(
      0.0, options_.range_noise_sigma_m > 0 ? options_.range_noise_sigma_m : 1.0);
  for (int i = 0; i < options_.num_beams; ++i) {
    const double angle = map_from_laser.theta() + scan.angle(size_t(i));
    scan.ranges_m[size_t(i)] =
        Reading(world.CastRay(map_from_laser.translation(), angle, options_.max_range_m), noise);
  }
  return scan;
}

}  // namespace adit::sim
