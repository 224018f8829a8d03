// A finished submap as the robot sends it and the server stores it (Groundhog's local map,
// docs/design.md "Scan matching and submaps"). Everything is in the submap frame except
// `previous_from_this`, the sequential constraint to the previous submap of the same robot.
// Thread-safety: plain value type.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "core/grid_cells.h"
#include "core/ids.h"
#include "core/laser_scan.h"
#include "core/occupancy_grid.h"
#include "core/pose2.h"

namespace adit::core {

struct Submap {
  SubmapId id;
  double first_scan_time_s = 0;        // earliest and latest timestamp of its scans
  double last_scan_time_s = 0;
  GridGeometry grid_geometry;          // in the submap frame
  GridCells grid_cells;                // OccupancyGrid::ToBytes() encoding, row-major, compressed
  PointCloud2 points;                  // scan end points in the submap frame
  // submap_from_scan of each scan that belongs to this submap, in scan order, with its
  // timestamp. Every scan belongs to exactly one submap (even if the front-end also inserted
  // it into the next submap's grid), so concatenating them gives the per-scan trajectory.
  std::vector<TimedPose2> scan_poses;
  // Pose of this submap in the previous submap's frame (the sequential constraint) and its
  // covariance; for index 0 the pose in the robot's odometry frame.
  Pose2 previous_from_this;
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Identity();
  // The submap's pose in the robot's local (front-end) frame: a first guess for the server.
  Pose2 local_pose;
};

}  // namespace adit::core
