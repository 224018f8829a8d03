#include "frontend/rbpf/scan_pose_interpolator.h"

#include <algorithm>
#include <cmath>
#include <iterator>

namespace adit::frontend {

ScanPoseInterpolator::ScanPoseInterpolator(std::span<const core::LaserScan> scans, const RbpfOptions& options)
    : scans_(scans), interpolate_(options.processing.interpolate_between_processed), path_(scans.size(), 0) {
  // Path length along the odometry: metres plus radians at the update thresholds' ratio.
  const double m_per_rad = options.processing.angular_update_rad > 0 ? options.processing.linear_update_m / options.processing.angular_update_rad : 1;
  for (size_t i = 1; i < scans.size(); ++i) {
    const core::Pose2 d = scans[i - 1].odom_pose.between(scans[i].odom_pose);
    path_[i] = path_[i - 1] + d.translation().norm() + m_per_rad * std::abs(d.theta());
  }
}

core::Pose2 ScanPoseInterpolator::Pose(size_t i, size_t a, const core::Pose2& pose_a, int64_t b,
                                       const core::Pose2& pose_b) const {
  const core::Pose2 forward = pose_a * scans_[a].odom_pose.between(scans_[i].odom_pose);
  if (!interpolate_ || b < 0 || i <= a) return forward;
  const size_t end = size_t(b);
  const core::Pose2 backward = pose_b * scans_[end].odom_pose.between(scans_[i].odom_pose);
  const double span = path_[end] - path_[a];
  const double f = span > 0 ? (path_[i] - path_[a]) / span : double(i - a) / double(end - a);
  return core::Pose2(forward.x() + f * (backward.x() - forward.x()), forward.y() + f * (backward.y() - forward.y()),
                     forward.theta() + f * core::NormalizeAngle(backward.theta() - forward.theta()));
}

core::Pose2 ScanPoseInterpolator::PoseOnPath(size_t i, const ProcessedPath& path) const {
  // The last processed scan at or before i.
  auto after = std::upper_bound(path.begin(), path.end(), int64_t(i),
                                [](int64_t v, const std::pair<int64_t, core::Pose2>& n) { return v < n.first; });
  const auto at = after == path.begin() ? path.begin() : std::prev(after);
  if (after == path.end()) return Pose(i, size_t(at->first), at->second, -1, core::Pose2());
  return Pose(i, size_t(at->first), at->second, after->first, after->second);
}

}  // namespace adit::frontend
