// The robot-side local trajectory builder (docs/design.md "Scan matching and submaps"; Hess et al.
// 2016 §IV; Groundhog §3's local maps): consumes laser scans in file order and gives every scan
// a pose in the robot's local frame by matching it against the older of two overlapping active
// submaps: the odometry delta (of the laser pose, so a mount offset is respected) predicts the
// pose, a branch-and-bound correlative search around the prediction makes the match robust to
// large odometry errors, and a Ceres refinement against the bicubic-interpolated submap gives
// the final pose and its covariance. Scans that moved enough (motion filter) are inserted into
// both active submaps. A submap is finished after about 5 m of travel or a scan count and
// handed to the callback at once as a core::Submap (grid bytes, points, the poses of the scans
// it owns, the sequential constraint to the previous submap with its covariance); the submaps
// are built by a SubmapBuilder (frontend/submap_builder.h), the beams filtered by a
// ScanReturnFilter (frontend/scan_return_filter.h). Every scan belongs to exactly one submap's scan_poses: the one it was matched against.
// The local frame is the odometry frame of the first scan (the first scan's pose is its laser
// pose in the odometry frame).
// Thread-safety: not thread-safe; one thread feeds scans and receives callbacks.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

#include "absl/status/status.h"
#include "core/laser_scan.h"
#include "core/pose2.h"
#include "core/submap.h"
#include "frontend/frontend_options.h"
#include "frontend/submap_builder.h"
#include "nlohmann/json_fwd.hpp"

namespace adit::core {
struct ScanMatchResult;
}  // namespace adit::core

namespace adit::frontend {

struct LocalSlamStats {
  int64_t scans = 0;
  int64_t inserted = 0;
  int64_t submaps_finished = 0;
  int64_t correlative_searches = 0;
  int64_t correlative_failures = 0;  // no candidate above the min score: refined from prediction
  int64_t grid_rebuilds = 0;
  int64_t lone_far_returns = 0;  // lone far returns dropped by the range filter
  // The odometry check (FrontendOptions::match_gate_chi2): matches that disagreed with the
  // odometry increment; of those, the ones kept because the scans clearly preferred them (the
  // odometry was wrong), the ones replaced by the best match inside the odometry's window, and
  // the ones replaced by the odometry pose itself.
  int64_t matches_inconsistent = 0;
  int64_t matches_overriding_odometry = 0;
  int64_t matches_confined_to_odometry = 0;
  int64_t matches_replaced_by_odometry = 0;
  double seconds_correlative = 0;
  double seconds_refine = 0;
  double seconds_insert = 0;
  double seconds_rebuild = 0;
  double seconds_total = 0;
};

// The counters and timings as one JSON object (keys = the field names), for report.json and
// the benchmarks.
nlohmann::json LocalSlamStatsToJson(const LocalSlamStats& stats);

class LocalSlam {
 public:
  using SubmapCallback = std::function<void(std::shared_ptr<const core::Submap>)>;

  // Options must be valid (FrontendOptions::Validate); Create checks them.
  static absl::StatusOr<std::unique_ptr<LocalSlam>> Create(const FrontendOptions& options,
                                                           int32_t robot,
                                                           SubmapCallback on_submap);
  ~LocalSlam();
  LocalSlam(const LocalSlam&) = delete;
  LocalSlam& operator=(const LocalSlam&) = delete;

  // InvalidArgument for a scan that cannot be used (no beams, non-finite pose or geometry);
  // the scan is then not part of the trajectory.
  absl::Status AddScan(const core::LaserScan& scan);
  // Finishes the current submap (the one that owns the last scans) and hands it over.
  void Finish();

  // Local pose (laser in the local frame) of the last scan.
  const core::Pose2& last_local_pose() const { return last_local_pose_; }
  // Local poses of every scan so far, in order (front-end-only trajectory).
  const std::vector<core::TimedPose2>& local_trajectory() const { return local_trajectory_; }
  const LocalSlamStats& stats() const { return stats_; }
  const FrontendOptions& options() const { return options_; }

 private:
  LocalSlam(const FrontendOptions& options, int32_t robot, SubmapCallback on_submap);
  // `odometry_delta`: the laser-pose increment since the previous scan (for its uncertainty),
  // `dt_s` the time since it.
  core::Pose2 MatchScan(const core::Pose2& predicted_local, const core::Pose2& odometry_delta,
                        double dt_s, Eigen::Matrix3d* covariance);
  // Correlative search around `initial` (submap frame; the window is the configured one, or
  // smaller when given) and Ceres refinement.
  core::ScanMatchResult SearchAndRefine(const core::Pose2& initial,
                                        double linear_window_m = 1e9,
                                        double angular_window_rad = 1e9);
  // Whether the front submap's search grids must be rebuilt before matching the current scan:
  // never built, rebuild_insertions insertions old, or inserted into since and the scan stepped
  // rebuild_step_m / rebuild_step_rad from the previous one.
  bool SearchGridStale(const SubmapBuilder::ActiveSubmap& front) const;
  // The last matched motion continued for dt_s, in the front submap's frame.
  core::Pose2 ConstantVelocityPrediction(double dt_s) const;
  Eigen::Matrix3d OdometryCovariance(const core::Pose2& delta) const;

  FrontendOptions options_;
  int32_t robot_;
  struct Impl;
  bool startup_ = true;  // no submap has reached startup_insertions yet
  std::unique_ptr<Impl> impl_;
  SubmapBuilder submaps_;  // the active submaps; scans are matched against submaps_.front()
  bool have_last_ = false;
  bool finished_ = false;
  core::Pose2 last_local_pose_;
  core::Pose2 step_;  // odometry increment of the scan being matched
  core::Pose2 last_laser_odom_;
  double last_time_s_ = 0;
  core::Pose2 velocity_;  // last matched increment (local frame, relative) over velocity_dt_s_
  double velocity_dt_s_ = 0;
  bool have_velocity_ = false;
  bool odometry_suspect_ = false;  // the last match overrode the odometry
  std::vector<core::TimedPose2> local_trajectory_;
  LocalSlamStats stats_;
};

}  // namespace adit::frontend
