// A 2-D laser scan as read from a log or a live sensor, and the point type used by
// matchers and submaps. Frames: the scan's ranges are in the laser frame; `laser_pose`
// is the laser in the odometry frame, `odom_pose` the robot base in the odometry frame
// (they differ by the laser mount offset on some robots).
// Thread-safety: plain value types.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "core/pose2.h"

namespace adit::core {

using Point2 = Eigen::Vector2f;
using PointCloud2 = std::vector<Point2>;

struct LaserScan {
  double time_s = 0;            // the message's own timestamp (identity for the relations metric)
  int64_t sequence = 0;         // position in the source (file order)
  std::vector<float> ranges_m;  // one per beam
  double angle_min_rad = 0;     // angle of beam 0 in the laser frame
  double angle_increment_rad = 0;
  double max_range_m = 0;       // readings >= this are "no return"
  Pose2 laser_pose;             // laser in the odometry frame (raw odometry)
  Pose2 odom_pose;              // robot base in the odometry frame (raw odometry)
  Pose2 base_from_laser;        // mount offset: laser_pose = odom_pose * base_from_laser

  double angle(size_t beam) const { return angle_min_rad + angle_increment_rad * double(beam); }
};

// Converts the valid returns (min_range_m <= r < max_range) to points in the laser frame.
// Beams at or beyond the sensor's max range are dropped (they carry no obstacle).
PointCloud2 ScanToPoints(const LaserScan& scan, double min_range_m, double max_range_m);

}  // namespace adit::core
