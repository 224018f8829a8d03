#include "frontend/rbpf/motion_input.h"

#include <chrono>
#include <cmath>
#include <memory>

#include "core/submap.h"
#include "frontend/local_slam.h"
#include "frontend/rbpf/motion_model.h"

namespace adit::frontend {

std::vector<char> SelectProcessedScans(std::span<const core::Pose2> odom_poses, const RbpfOptions& options) {
  std::vector<char> processed(odom_poses.size(), 0);
  core::Pose2 last;
  for (size_t i = 0; i < odom_poses.size(); ++i) {
    const core::Pose2 moved = last.between(odom_poses[i]);
    if (i == 0 || moved.translation().norm() >= options.processing.linear_update_m ||
        std::abs(moved.theta()) >= options.processing.angular_update_rad) {
      processed[i] = 1;
      last = odom_poses[i];
    }
  }
  return processed;
}

absl::StatusOr<MotionInput> ComputeMotionInput(std::span<const core::LaserScan> scans, const RbpfOptions& options,
                                               const FrontendOptions& frontend_options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  MotionInput in;
  std::vector<core::Pose2> odometry(scans.size());
  for (size_t i = 0; i < scans.size(); ++i) odometry[i] = scans[i].odom_pose;
  if (options.motion_input.source == MotionSource::kOdometry) {
    in.odom_poses = odometry;
    in.processed = SelectProcessedScans(in.odom_poses, options);
  } else {
    if (absl::Status s = frontend_options.Validate(); !s.ok()) return s;
    // The front-end's local trajectory, as robot-base poses; a scan it rejects continues the
    // trajectory by the odometry's increment.
    const auto t0 = std::chrono::steady_clock::now();
    auto slam = LocalSlam::Create(frontend_options, /*robot=*/0, [](std::shared_ptr<const core::Submap>) {});
    if (!slam.ok()) return slam.status();
    std::vector<core::Pose2> front_end(scans.size());
    for (size_t i = 0; i < scans.size(); ++i) {
      const size_t before = (*slam)->local_trajectory().size();
      const bool used = (*slam)->AddScan(scans[i]).ok() && (*slam)->local_trajectory().size() > before;
      if (used) {
        front_end[i] = (*slam)->local_trajectory().back().pose * scans[i].base_from_laser.inverse();
      } else {
        ++in.front_end_rejected_scans;
        front_end[i] = i == 0 ? odometry[0] : front_end[i - 1] * odometry[i - 1].between(odometry[i]);
      }
    }
    in.seconds_front_end = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    in.front_end_poses = front_end;
    if (options.motion_input.source == MotionSource::kFrontEnd) {
      in.odom_poses = std::move(front_end);
      in.processed = SelectProcessedScans(in.odom_poses, options);
    } else {  // "checked"
      in.processed = SelectProcessedScans(odometry, options);
      const MotionModel motion(options);
      in.odom_poses.resize(scans.size());
      size_t from = 0;  // the last processed scan
      for (size_t i = 0; i < scans.size(); ++i) {
        if (i == 0) {
          in.odom_poses[0] = odometry[0];
          continue;
        }
        if (!in.processed[i] && i + 1 < scans.size()) continue;
        // The step (from, i]: the odometry's increments, or the front-end's beyond the gate.
        // (After the last processed scan the rest of the log is one step.)
        const core::Pose2 u = odometry[from].between(odometry[i]);
        const core::Pose2 f = front_end[from].between(front_end[i]);
        const bool replace = in.processed[i] && motion.Mahalanobis2(f, core::Pose2(), u) > options.motion_input.front_end_gate_chi2;
        const std::vector<core::Pose2>& source = replace ? front_end : odometry;
        for (size_t k = from + 1; k <= i; ++k) in.odom_poses[k] = in.odom_poses[k - 1] * source[k - 1].between(source[k]);
        in.steps_replaced += replace ? 1 : 0;
        from = i;
      }
    }
  }
  for (char p : in.processed) in.steps += p;
  if (in.steps > 0) --in.steps;
  return in;
}

}  // namespace adit::frontend
