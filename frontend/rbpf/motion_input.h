// The RBPF's motion input (RbpfOptions::motion_input.source): per scan, the robot's pose in a motion
// frame whose increments between two processed scans are the filter's odometry u, and which
// scans are processed. "odometry" is the log's odometry. "front_end" is the front-end's local
// trajectory (LocalSlam over every scan: the scan-to-submap matching of `adit run`); processed
// scans are chosen by its motion. "checked" is the odometry, except for a step (the scans after
// one processed scan up to the next) whose front-end motion lies beyond motion_input.front_end_gate_chi2 of the
// odometry's under the motion model: there the step's increments are the front-end's. Logs like
// fr079 report reversing as forward motion and lose parts of turns in place; the front-end,
// which matches every scan, follows the scans there (docs/results.md "Particle-filter mapping").
// Causal: a step's decision uses only the scans up to its end, so the same input can be
// computed scan by scan on a robot; here it is computed once before the filter runs.
// Thread-safety: a blocking call.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "absl/status/statusor.h"
#include "core/laser_scan.h"
#include "core/pose2.h"
#include "frontend/frontend_options.h"
#include "frontend/rbpf/rbpf_options.h"

namespace adit::frontend {

struct MotionInput {
  std::vector<core::Pose2> odom_poses;  // per scan: the robot base in the motion frame
  std::vector<char> processed;          // per scan: the filter processes it
  std::vector<core::Pose2> front_end_poses;  // per scan: the front-end's local trajectory (robot
                                             // base; empty for "odometry")
  int64_t steps = 0;                    // processed scans after the first
  int64_t steps_replaced = 0;           // "checked": steps whose motion is the front-end's
  int64_t front_end_rejected_scans = 0; // scans the front-end could not use (odometry increments there)
  double seconds_front_end = 0;
};

// Scan i is processed when the motion since the last processed scan (from `odom_poses`) reaches
// processing.linear_update_m or processing.angular_update_rad; the first scan always is.
std::vector<char> SelectProcessedScans(std::span<const core::Pose2> odom_poses, const RbpfOptions& options);

// `frontend_options` configure the front-end (ignored for "odometry"). InvalidArgument for
// invalid options.
absl::StatusOr<MotionInput> ComputeMotionInput(std::span<const core::LaserScan> scans, const RbpfOptions& options,
                                               const FrontendOptions& frontend_options);

}  // namespace adit::frontend
