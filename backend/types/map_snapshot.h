// An immutable view of the server's map: every submap, its optimised pose in the map frame,
// and the constraints with their type and status. The graph worker publishes a new snapshot
// after each update; readers (map, trajectory and graph queries) hold a shared_ptr to one and
// never wait for an optimisation.
// Thread-safety: immutable once published; share freely.
#pragma once

#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <vector>

#include <Eigen/Core>

#include "backend/types/constraint.h"
#include "core/ids.h"
#include "core/pose2.h"
#include "core/submap.h"

namespace adit::backend {

// The data-association search's effort and state (cumulative).
struct AssociationStats {
  int64_t levels = 0;
  int64_t hypotheses = 0;
  int64_t accepted = 0;            // currently active
  int64_t rejected = 0;            // currently rejected
  int64_t accepted_by_upper_bound = 0;
  int64_t rejected_by_lower_bound = 0;
  int64_t exact_evaluations = 0;
  int64_t local_solves = 0;            // solves over a window of the graph (backlog only)
  int64_t accepted_by_local_solve = 0;
  int64_t solves = 0;
  int64_t conflicts = 0;
  int64_t expansions = 0;
  int64_t switches = 0;            // expansions whose leaf beat the chosen one
  int64_t reaccepted = 0;          // rejected hypotheses accepted later because they came to fit
  int64_t waiting = 0;             // candidates waiting for a consistent partner (not acting)
  int64_t supported = 0;           // decided after a partner arrived
  int64_t bound_cuts = 0;          // updates whose backtracking the work bound cut short
  int64_t joins = 0;               // components joined (one moved rigidly onto the other)
  int64_t cluster_tests = 0;       // leave-one-cluster-out solves of the group judgement
  int64_t clusters_rejected = 0;   // clusters of accepted hypotheses rejected as a whole
  int64_t join_reviews = 0;        // joins contradicted on several members, tested as a whole
  int64_t joins_revised = 0;       // joins whose members were rejected as a whole
  int64_t rejoins = 0;             // revised joins re-joined elsewhere on other matches
  double seconds = 0;
  double leaf_score = 0;           // the chosen leaf's score after the last update
  double variance_factor = 1;      // σ̂²: χ² per redundant dof of the accepted graph (with prior)
};

struct UpdateStats {
  double last_update_s = 0;     // wall time of the last AddSubmap (matching + optimisation)
  double last_optimize_s = 0;   // of which the optimiser
  int last_iterations = 0;
  double final_chi2 = 0;        // Σ eᵀΩe over active constraints after the last update
  bool last_solve_failed = false;  // the optimiser failed; poses are those before the solve
  AssociationStats association;
};

struct MapSnapshot {
  uint64_t version = 0;  // increases with every published update
  // When the builder published it (the end of its optimisation); the live view's latency.
  std::chrono::steady_clock::time_point published_at{};
  // map_from_submap. Each connected component of the graph (robots joined by active inter-robot
  // constraints) has its own map frame: poses of different components are unrelated.
  std::map<core::SubmapId, core::Pose2> submap_poses;
  std::map<core::SubmapId, std::shared_ptr<const core::Submap>> submaps;
  std::vector<Constraint> constraints;
  // Every robot with a submap → its component: the smallest robot id among the robots joined to
  // it by active constraints (a robot alone is its own component). Robots of one component share
  // one map frame; a robot joined to none has the frame of its first submap (its odometry frame).
  std::map<int32_t, int32_t> robot_component;
  UpdateStats stats;

  // The component of `robot` (the robot itself when it has no submap yet).
  int32_t ComponentOf(int32_t robot) const {
    const auto it = robot_component.find(robot);
    return it == robot_component.end() ? robot : it->second;
  }
  bool SameFrame(int32_t robot_a, int32_t robot_b) const {
    return ComponentOf(robot_a) == ComponentOf(robot_b);
  }
};

// robot → component (smallest robot id of its connected component) from the submaps present and
// the active constraints.
std::map<int32_t, int32_t> RobotComponents(const MapSnapshot& snapshot);

// Per-scan trajectory of one robot: map_from_scan = map_from_submap * submap_from_scan,
// in scan order. Each scan belongs to exactly one submap's `scan_poses` (core/submap.h).
std::vector<core::TimedPose2> ScanTrajectory(const MapSnapshot& snapshot, int32_t robot);
// The last `max_poses` poses of ScanTrajectory (oldest first), reading only the last submaps.
std::vector<core::TimedPose2> ScanTrajectoryTail(const MapSnapshot& snapshot, int32_t robot,
                                                 size_t max_poses);

}  // namespace adit::backend
