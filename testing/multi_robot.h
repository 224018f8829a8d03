// Several robots with unknown relative starts through one map server, the way the product runs
// them: the parts of a log (core/log_split.h: consecutive pieces, each re-based to its own
// odometry frame) each go through their own front-end and gRPC sink (frontend::RunRobotsConcurrently
// + client::UploaderSink), concurrently, into one embedded server::MapServer on 127.0.0.1:0;
// each robot then finishes its trajectory (final optimisation) and the merged per-scan trajectory
// of all robots is read back through the public API. While it runs, a sampler records the graph
// worker's queue (submaps acknowledged but not yet in the graph), the process's resident memory
// and the number of components, and when the robots became one component.
// Used by bench/multi_robot_bench and tests/server/multi_robot_test.
// RunRobotsInterleaved is the deterministic counterpart (bench/join_bench): each part through
// its own front-end, one after the other, then their submaps into one backend::MapBuilder (with
// the loop-closure finder) round-robin by submap index (r0's 0, r1's 0, ..., r0's 1, ...), as if
// the robots ran at the same pace into a graph worker that keeps up (a solve per submap, no
// deferral), then a final Optimize(). The same parts and options give the same graph.
// Thread-safety: RunMultiRobot and RunRobotsInterleaved are blocking and reentrant (each call has
// its own server or builder).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "backend/backend_config.h"
#include "backend/loop_closure/loop_closure_finder.h"
#include "backend/types/map_snapshot.h"
#include "core/carmen_reader.h"
#include "core/pose2.h"
#include "frontend/frontend_options.h"

namespace adit::bench {

struct MultiRobotOptions {
  std::string data_dir;               // the server's store (emptied first)
  frontend::FrontendOptions frontend;
  backend::BackendConfig backend;     // the server's map builder and loop closure
  double sample_period_s = 0.25;
};

struct MultiRobotSample {
  double t_s = 0;             // since the start
  int64_t queue = 0;          // acknowledged submaps not yet processed by the graph worker
  double rss_mb = 0;          // this process (server, clients and front-ends)
  int64_t components = 0;     // among the robots with submaps
};

struct MultiRobotResult {
  // All robots, merged by time, in the map frame (of the first robot's component); a scan in two
  // parts (overlap) keeps the first robot's pose.
  std::vector<core::TimedPose2> trajectory;
  int64_t robots = 0;
  int64_t components = 0;     // at the end
  double seconds_total = 0;   // first scan in to last trajectory finished
  double seconds_frontends = 0;  // the slowest robot's front-end (its scans and uploads)
  double seconds_to_join = -1;   // until every robot was in one component (−1: never)
  int64_t submaps = 0;
  int64_t inter_robot_constraints = 0;  // active
  int64_t loop_closures = 0;            // active, within a robot
  int64_t max_queue = 0;
  double max_rss_mb = 0;
  int64_t inter_robot_waiting = 0;      // inter-robot hypotheses still candidates (no partner)
  std::vector<MultiRobotSample> samples;
  backend::LoopClosureStats loop_closure;   // the server's finder at the end
  backend::AssociationStats association;    // and its data-association search
};

// Streams every part (robots "r0", "r1", ...) concurrently. Errors: the server's start, a
// robot's front-end or upload (naming it), the final queries.
absl::StatusOr<MultiRobotResult> RunMultiRobot(const std::vector<core::CarmenLog>& parts,
                                               const MultiRobotOptions& options);

struct InterleavedResult {
  std::shared_ptr<const backend::MapSnapshot> snapshot;  // the final graph
  std::vector<std::vector<core::TimedPose2>> trajectories;  // per robot (part), in its map frame
  std::vector<int64_t> submaps;                             // per robot
  // Per robot: the round (submaps of each robot added, 1-based) after which it was first in the
  // component of robot 0 (−1: never; 0 for robot 0 itself). The round is the later robot's
  // submap count when the robots run at the same pace.
  std::vector<int64_t> joined_round;
  int64_t rounds = 0;  // the largest part's submaps
  backend::LoopClosureStats loop_closure;  // the finder's at the end
};

// Errors: a front-end's (naming the robot), the map builder's, the final optimisation's.
absl::StatusOr<InterleavedResult> RunRobotsInterleaved(const std::vector<core::CarmenLog>& parts,
                                                       const frontend::FrontendOptions& frontend,
                                                       const backend::BackendConfig& backend);

}  // namespace adit::bench
