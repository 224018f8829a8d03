// Every scan's pose from the poses of the processed scans around it (RbpfOptions
// interpolate_between_processed): a scan between two processed ones gets the blend of the
// odometry forward from the one before and back from the one after, weighted by the odometry
// path travelled (metres plus radians at the update thresholds' ratio), so the correction the
// later scan's match made is spread over the interval, not put on its last step; after the last
// processed scan (or without interpolation) the odometry forward from the one before.
// Used for the trajectory of RunRbpf and for the poses of the RBPF's streamed submaps.
// Thread-safety: immutable after construction.
#pragma once

#include <cstdint>
#include <span>
#include <utility>
#include <vector>

#include "core/laser_scan.h"
#include "core/pose2.h"
#include "frontend/rbpf/rbpf_options.h"

namespace adit::frontend {

// A particle's poses of processed scans: (scan index, robot base in the map frame), oldest first.
using ProcessedPath = std::vector<std::pair<int64_t, core::Pose2>>;

class ScanPoseInterpolator {
 public:
  // `scans` must outlive the interpolator.
  ScanPoseInterpolator(std::span<const core::LaserScan> scans, const RbpfOptions& options);

  // Pose (robot base, map frame) of scan i from the processed scan a <= i at pose_a and the next
  // processed scan b > i at pose_b; b < 0: there is none (forward only).
  core::Pose2 Pose(size_t i, size_t a, const core::Pose2& pose_a, int64_t b, const core::Pose2& pose_b) const;
  // Pose of scan i from `path` (which must hold a processed scan at or before i).
  core::Pose2 PoseOnPath(size_t i, const ProcessedPath& path) const;

 private:
  std::span<const core::LaserScan> scans_;
  bool interpolate_;
  std::vector<double> path_;  // odometry path length up to each scan
};

}  // namespace adit::frontend
