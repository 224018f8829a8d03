#include "core/laser_scan.h"

#include <cmath>

namespace adit::core {

PointCloud2 ScanToPoints(const LaserScan& scan, double min_range_m, double max_range_m) {
  PointCloud2 points;
  points.reserve(scan.ranges_m.size());
  const double sensor_max = scan.max_range_m > 0 ? scan.max_range_m : max_range_m;
  const double limit = std::min(max_range_m, sensor_max - 1e-3);
  for (size_t i = 0; i < scan.ranges_m.size(); ++i) {
    const double r = scan.ranges_m[i];
    if (!std::isfinite(r) || r < min_range_m || r >= limit) continue;
    const double a = scan.angle(i);
    points.emplace_back(float(r * std::cos(a)), float(r * std::sin(a)));
  }
  return points;
}

}  // namespace adit::core
