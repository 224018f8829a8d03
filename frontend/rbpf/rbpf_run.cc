#include "frontend/rbpf/rbpf_run.h"

#include <chrono>
#include <cmath>

namespace adit::frontend {

absl::StatusOr<RbpfRunResult> RunRbpf(const std::vector<core::LaserScan>& scans, const RbpfOptions& options,
                                      const std::function<void(int64_t, int64_t)>& progress) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (scans.empty()) return absl::InvalidArgumentError("rbpf: no laser scans");
  const auto t0 = std::chrono::steady_clock::now();
  RbpfRunResult result;
  RbpfMapper mapper(options);
  std::vector<char> processed(scans.size(), 0);
  core::Pose2 last_odom;
  constexpr int kMemorySampleSteps = 25;
  for (size_t i = 0; i < scans.size(); ++i) {
    const core::Pose2 moved = last_odom.between(scans[i].odom_pose);
    if (i == 0 || moved.translation().norm() >= options.linear_update_m ||
        std::abs(moved.theta()) >= options.angular_update_rad) {
      const RbpfStep step = mapper.Process(int64_t(i), PrepareScan(scans[i], options));
      result.steps.push_back(step);
      result.matched += step.matched;
      result.fallbacks += step.fallbacks;
      result.odometry_doubted += step.odometry_doubted;
      processed[i] = 1;
      last_odom = scans[i].odom_pose;
      if (result.steps.size() % kMemorySampleSteps == 0) {
        result.peak_map_bytes_held = std::max(result.peak_map_bytes_held, mapper.MapBytesHeld());
      }
    }
    if (progress) progress(int64_t(i + 1), mapper.resamplings());
  }
  result.resamplings = mapper.resamplings();
  result.map_bytes_held = mapper.MapBytesHeld();
  result.map_bytes_full_copies = mapper.MapBytesFullCopies();
  result.peak_map_bytes_held = std::max(result.peak_map_bytes_held, result.map_bytes_held);
  const int best = mapper.BestParticle();
  result.map = mapper.particles()[size_t(best)].map.ToOccupancyGrid();

  // Every scan's pose: processed scans their own; a scan between two processed ones the blend
  // of the odometry forward from the one before and back from the one after, weighted by the
  // odometry path travelled (so the correction the later scan's match made is spread over the
  // interval, not put on its last step); after the last processed scan, forward only.
  const std::vector<std::pair<int64_t, core::Pose2>> best_poses = mapper.BestTrajectory();
  result.trajectory.resize(scans.size());
  // Path length along the odometry: metres plus radians at the update thresholds' ratio.
  const double m_per_rad = options.angular_update_rad > 0 ? options.linear_update_m / options.angular_update_rad : 1;
  std::vector<double> path(scans.size(), 0);
  for (size_t i = 1; i < scans.size(); ++i) {
    const core::Pose2 d = scans[i - 1].odom_pose.between(scans[i].odom_pose);
    path[i] = path[i - 1] + d.translation().norm() + m_per_rad * std::abs(d.theta());
  }
  for (size_t k = 0; k < best_poses.size(); ++k) {
    const size_t a = size_t(best_poses[k].first);
    const core::Pose2& pose_a = best_poses[k].second;
    const size_t end = k + 1 < best_poses.size() ? size_t(best_poses[k + 1].first) : scans.size();
    const bool blend = options.interpolate_between_processed && k + 1 < best_poses.size();
    for (size_t i = (k == 0 ? 0 : a); i < end; ++i) {
      const core::Pose2 forward = pose_a * scans[a].odom_pose.between(scans[i].odom_pose);
      core::Pose2 pose = forward;
      if (blend && i > a) {
        const core::Pose2 backward = best_poses[k + 1].second * scans[end].odom_pose.between(scans[i].odom_pose);
        const double span = path[end] - path[a];
        const double f = span > 0 ? (path[i] - path[a]) / span : double(i - a) / double(end - a);
        pose = core::Pose2(forward.x() + f * (backward.x() - forward.x()), forward.y() + f * (backward.y() - forward.y()),
                           forward.theta() + f * core::NormalizeAngle(backward.theta() - forward.theta()));
      }
      result.trajectory[i] = {scans[i].time_s, pose};
    }
  }
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return result;
}

}  // namespace adit::frontend
