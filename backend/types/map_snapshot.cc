#include "backend/types/map_snapshot.h"

#include <limits>
#include <set>

namespace adit::backend {

std::map<int32_t, int32_t> RobotComponents(const MapSnapshot& snapshot) {
  std::map<int32_t, int32_t> parent;
  for (const auto& [id, submap] : snapshot.submaps) parent.try_emplace(id.robot, id.robot);
  const auto find = [&](int32_t r) {
    while (parent[r] != r) r = parent[r] = parent[parent[r]];
    return r;
  };
  for (const Constraint& c : snapshot.constraints) {
    if (c.status != ConstraintStatus::kActive || c.from.robot == c.to.robot) continue;
    if (!parent.count(c.from.robot) || !parent.count(c.to.robot)) continue;
    const int32_t a = find(c.from.robot), b = find(c.to.robot);
    if (a != b) parent[std::max(a, b)] = std::min(a, b);  // the root is the smallest id
  }
  std::map<int32_t, int32_t> out;
  for (const auto& [robot, unused] : parent) out[robot] = find(robot);
  return out;
}

std::vector<core::TimedPose2> ScanTrajectory(const MapSnapshot& snapshot, int32_t robot) {
  std::vector<core::TimedPose2> out;
  const auto begin = snapshot.submaps.lower_bound(core::SubmapId{robot, 0});
  for (auto it = begin; it != snapshot.submaps.end() && it->first.robot == robot; ++it) {
    const auto pose_it = snapshot.submap_poses.find(it->first);
    if (pose_it == snapshot.submap_poses.end()) continue;
    const core::Pose2& map_from_submap = pose_it->second;
    for (const core::TimedPose2& scan : it->second->scan_poses) {
      out.push_back({scan.time_s, map_from_submap * scan.pose});
    }
  }
  return out;
}

std::vector<core::TimedPose2> ScanTrajectoryTail(const MapSnapshot& snapshot, int32_t robot,
                                                 size_t max_poses) {
  std::vector<core::TimedPose2> reversed;
  if (max_poses == 0) return reversed;
  auto it = snapshot.submaps.upper_bound(core::SubmapId{robot, std::numeric_limits<int64_t>::max()});
  while (it != snapshot.submaps.begin() && reversed.size() < max_poses) {
    --it;
    if (it->first.robot != robot) break;
    const auto pose_it = snapshot.submap_poses.find(it->first);
    if (pose_it == snapshot.submap_poses.end()) continue;
    const std::vector<core::TimedPose2>& scans = it->second->scan_poses;
    for (auto scan = scans.rbegin(); scan != scans.rend() && reversed.size() < max_poses; ++scan) {
      reversed.push_back({scan->time_s, pose_it->second * scan->pose});
    }
  }
  return {reversed.rbegin(), reversed.rend()};
}

}  // namespace adit::backend
