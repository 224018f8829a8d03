#include "sim/world3d.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "absl/strings/str_cat.h"

namespace adit::sim {

World3::World3(World footprint, HeightFn floor_m, HeightFn ceiling_m)
    : footprint_(std::move(footprint)), floor_m_(std::move(floor_m)), ceiling_m_(std::move(ceiling_m)) {}

World3::Hit World3::CastRay(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction,
                            double max_range_m) const {
  const Eigen::Vector3d d = direction.normalized();
  if (footprint_.IsOccupied(origin.head<2>())) return {0.0, Surface::kWall};
  if (!InsideVertically(origin)) {
    return {0.0, origin.z() <= floor_m_(origin.head<2>()) ? Surface::kFloor : Surface::kCeiling};
  }
  // The wall: the 2-D cast of the horizontal projection, scaled back to the 3-D ray.
  const double h = d.head<2>().norm();
  double wall = std::numeric_limits<double>::infinity();
  if (h > 1e-9) {
    const double r2 = footprint_.CastRay(origin.head<2>(), std::atan2(d.y(), d.x()), max_range_m * h);
    if (r2 < max_range_m * h) wall = r2 / h;
  }
  const double end = std::min(wall, max_range_m);
  const double step = footprint_.resolution_m();
  double previous = 0;
  for (double t = std::min(step, end);; t = std::min(t + step, end)) {
    const Eigen::Vector3d p = origin + t * d;
    if (!InsideVertically(p)) {
      double lo = previous, hi = t;  // inside at lo, outside at hi
      while (hi - lo > 1e-4) {
        const double mid = (lo + hi) / 2;
        (InsideVertically(origin + mid * d) ? lo : hi) = mid;
      }
      const Eigen::Vector3d q = origin + hi * d;
      return {hi, q.z() <= floor_m_(q.head<2>()) ? Surface::kFloor : Surface::kCeiling};
    }
    if (t >= end) break;
    previous = t;
  }
  if (wall <= max_range_m) return {wall, Surface::kWall};
  return {max_range_m, Surface::kNone};
}

SimWorld3 MakeMineWorld3(const MineWorld3Options& o, uint64_t seed) {
  SimWorld grid = MakeMineGrid(o.grid, seed);
  std::mt19937_64 rng(seed ^ 0x3D3D3D3Dull);
  std::uniform_real_distribution<double> phase(0, 2 * M_PI);
  const double p1 = phase(rng), p2 = phase(rng), p3 = phase(rng), p4 = phase(rng);
  const double fa = o.floor_undulation_m, ra = o.roof_undulation_m, roof = o.roof_height_m;
  World3::HeightFn floor = [=](const Eigen::Vector2d& p) {
    return fa * std::sin(p.x() / 7.0 + p1) * std::cos(p.y() / 5.0 + p2);
  };
  World3::HeightFn ceiling = [=](const Eigen::Vector2d& p) {
    return roof + ra * std::sin(p.x() / 4.0 + p3) * std::sin(p.y() / 6.0 + p4);
  };
  return SimWorld3{grid.name, World3(std::move(grid.world), std::move(floor), std::move(ceiling)),
                   grid.start, grid.route};
}

absl::Status TiltingLaserOptions::Validate() const {
  if (num_beams < 1 || tilt_steps < 1) {
    return absl::InvalidArgumentError("tilting laser: num_beams and tilt_steps must be >= 1");
  }
  if (!(fov_rad >= 0) || !(max_range_m > 0) || !(range_noise_sigma_m >= 0)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "tilting laser: fov_rad must be >= 0, max_range_m > 0, range_noise_sigma_m >= 0, got ",
        fov_rad, ", ", max_range_m, ", ", range_noise_sigma_m));
  }
  if (!(tilt_min_rad <= tilt_max_rad) || std::abs(tilt_min_rad) >= M_PI / 2 ||
      std::abs(tilt_max_rad) >= M_PI / 2) {
    return absl::InvalidArgumentError("tilting laser: need -90° < tilt_min_rad <= tilt_max_rad < 90°");
  }
  return absl::OkStatus();
}

TiltingLaser::TiltingLaser(const TiltingLaserOptions& options) : options_(options), rng_(options.seed) {}

std::vector<Eigen::Vector3d> TiltingLaser::Sweep(const World3& world, const core::Pose2& map_from_sensor,
                                                 double height_m) {
  const TiltingLaserOptions& o = options_;
  std::normal_distribution<double> noise(0.0, o.range_noise_sigma_m > 0 ? o.range_noise_sigma_m : 1.0);
  const Eigen::Vector3d origin(map_from_sensor.x(), map_from_sensor.y(), height_m);
  const double cy = std::cos(map_from_sensor.theta()), sy = std::sin(map_from_sensor.theta());
  std::vector<Eigen::Vector3d> points;
  for (int k = 0; k < o.tilt_steps; ++k) {
    const double tilt = o.tilt_steps > 1
                            ? o.tilt_min_rad + (o.tilt_max_rad - o.tilt_min_rad) * k / (o.tilt_steps - 1)
                            : o.tilt_min_rad;
    const double ct = std::cos(tilt), st = std::sin(tilt);
    for (int i = 0; i < o.num_beams; ++i) {
      const double a = o.num_beams > 1 ? -o.fov_rad / 2 + o.fov_rad * i / (o.num_beams - 1) : 0.0;
      // The beam in the scanner's plane, the plane pitched by `tilt` (positive looks up), then
      // turned by the sensor's yaw.
      const Eigen::Vector3d s(std::cos(a) * ct, std::sin(a), std::cos(a) * st);
      const Eigen::Vector3d d(cy * s.x() - sy * s.y(), sy * s.x() + cy * s.y(), s.z());
      const World3::Hit hit = world.CastRay(origin, d, o.max_range_m);
      if (hit.surface == World3::Surface::kNone) continue;
      const double r = o.range_noise_sigma_m > 0 ? hit.range_m + noise(rng_) : hit.range_m;
      if (r <= 0 || r >= o.max_range_m) continue;
      points.push_back(origin + r * d);
    }
  }
  return points;
}

}  // namespace adit::sim
