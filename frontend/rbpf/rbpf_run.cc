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

  // Every scan's pose: processed scans their own, the others forward from the last processed one.
  const std::vector<std::pair<int64_t, core::Pose2>> best_poses = mapper.BestTrajectory();
  result.trajectory.resize(scans.size());
  size_t next = 0;
  core::Pose2 anchor_pose, anchor_odom;
  for (size_t i = 0; i < scans.size(); ++i) {
    if (next < best_poses.size() && best_poses[next].first == int64_t(i)) {
      anchor_pose = best_poses[next].second;
      anchor_odom = scans[i].odom_pose;
      ++next;
    }
    result.trajectory[i] = {scans[i].time_s, anchor_pose * anchor_odom.between(scans[i].odom_pose)};
  }
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return result;
}

}  // namespace adit::frontend
