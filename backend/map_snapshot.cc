#include "backend/map_snapshot.h"

#include <set>

namespace adit::backend {

const char* ToString(ConstraintType type) {
  switch (type) {
    case ConstraintType::kSequential: return "sequential";
    case ConstraintType::kLoopClosure: return "loop_closure";
    case ConstraintType::kInterRobot: return "inter_robot";
    case ConstraintType::kPrior: return "prior";
  }
  return "unknown";
}

const char* ToString(ConstraintStatus status) {
  switch (status) {
    case ConstraintStatus::kActive: return "active";
    case ConstraintStatus::kRejected: return "rejected";
    case ConstraintStatus::kCandidate: return "candidate";
  }
  return "unknown";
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

}  // namespace adit::backend
