// The one loop from scans to a map: RunLocalSlam feeds a scan sequence, in order, through a
// new frontend::LocalSlam and hands every finished submap to a core::SubmapSink (the gRPC one
// of `adit run`, the in-process one of the benchmarks and tests), finishes the last submap and
// flushes the sink. RunRobotsConcurrently does the same for several robots, one thread each.
// Thread-safety: RunLocalSlam is reentrant: every call has its own LocalSlam, and its sink is
// used only by the calling thread; concurrent calls need distinct sinks (and whatever the sinks
// require of the map behind them, see core/submap_sink.h).
#pragma once

#include <cstdint>
#include <functional>
#include <span>
#include <vector>

#include "absl/status/statusor.h"
#include "core/laser_scan.h"
#include "core/pose2.h"
#include "frontend/frontend_options.h"
#include "frontend/local_slam.h"

namespace adit::core {
class SubmapSink;
}  // namespace adit::core

namespace adit::frontend {

struct LocalSlamRun {
  LocalSlamStats stats;
  std::vector<core::TimedPose2> local_trajectory;  // local pose of every usable scan, in order
  int64_t scans_rejected = 0;  // scans LocalSlam could not use (not in the trajectory)
  int64_t submaps = 0;         // submaps handed to the sink
  double seconds_scans = 0;    // wall time of the scans through the front-end and Add, and Finish
  double seconds_flush = 0;    // wall time of the sink's final Flush
};

// Called after every scan: scans done so far, submaps handed to the sink so far.
using ScanProgress = std::function<void(int64_t scans_done, int64_t submaps)>;

// Runs `scans` through a LocalSlam (`options`, `robot` = the robot id in the submaps' ids) into
// `sink`, then Finish() and sink.Flush(). A scan LocalSlam cannot use is counted and skipped.
// Returns the first error of the sink (Add or Flush) as it is, InvalidArgument for invalid
// options.
absl::StatusOr<LocalSlamRun> RunLocalSlam(std::span<const core::LaserScan> scans,
                                          const FrontendOptions& options, int32_t robot,
                                          core::SubmapSink& sink,
                                          const ScanProgress& progress = {});

struct RobotScans {
  std::span<const core::LaserScan> scans;  // not owned; must outlive the call
  core::SubmapSink* sink = nullptr;        // not owned; one per robot
  int32_t robot = 0;                       // LocalSlam's robot id
};

// RunLocalSlam for every robot at once, each on a thread of its own, with the same options;
// returns when all are done, the results in the order of `robots`. An error names the robot
// (sink->robot()).
std::vector<absl::StatusOr<LocalSlamRun>> RunRobotsConcurrently(
    const std::vector<RobotScans>& robots, const FrontendOptions& options);

}  // namespace adit::frontend
