#include "frontend/rbpf/rbpf_run.h"

#include <chrono>
#include <cmath>
#include <memory>

#include "frontend/rbpf/motion_input.h"
#include "frontend/rbpf/rbpf_submap_streamer.h"
#include "frontend/rbpf/scan_pose_interpolator.h"

namespace adit::frontend {

absl::StatusOr<RbpfRunResult> RunRbpf(const std::vector<core::LaserScan>& log_scans, const RbpfOptions& options,
                                      const std::function<void(int64_t, int64_t)>& progress,
                                      core::SubmapSink* sink, const FrontendOptions& frontend_options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (log_scans.empty()) return absl::InvalidArgumentError("rbpf: no laser scans");
  if (sink != nullptr || options.motion_input.source != MotionSource::kOdometry) {
    if (absl::Status s = frontend_options.Validate(); !s.ok()) return s;
  }
  const auto t0 = std::chrono::steady_clock::now();
  RbpfRunResult result;
  // The motion input. The filter takes its poses at the processed scans; the scans in between,
  // the interpolation and the streamer follow `path` (the front-end's local trajectory with
  // interpolate_with_front_end, else the motion input): a copy of the scans with those poses as
  // their odometry, unless it is the log's.
  absl::StatusOr<MotionInput> motion = ComputeMotionInput(log_scans, options, frontend_options);
  if (!motion.ok()) return motion.status();
  result.motion_steps_replaced = motion->steps_replaced;
  result.front_end_rejected_scans = motion->front_end_rejected_scans;
  result.seconds_front_end = motion->seconds_front_end;
  const std::vector<core::Pose2>& path = options.processing.interpolate_with_front_end && !motion->front_end_poses.empty()
                                             ? motion->front_end_poses
                                             : motion->odom_poses;
  std::vector<core::LaserScan> path_scans;
  if (options.motion_input.source != MotionSource::kOdometry) {
    path_scans = log_scans;
    for (size_t i = 0; i < path_scans.size(); ++i) {
      path_scans[i].odom_pose = path[i];
      path_scans[i].laser_pose = path[i] * path_scans[i].base_from_laser;
    }
  }
  const std::vector<core::LaserScan>& scans = path_scans.empty() ? log_scans : path_scans;
  RbpfMapper mapper(options);
  std::unique_ptr<RbpfSubmapStreamer> streamer;
  if (sink != nullptr) {
    streamer = std::make_unique<RbpfSubmapStreamer>(scans, options, frontend_options, /*robot=*/0, sink);
  }
  constexpr int kMemorySampleSteps = 25;
  for (size_t i = 0; i < scans.size(); ++i) {
    if (motion->processed[i]) {
      RbpfScan prepared = PrepareScan(log_scans[i], options);
      prepared.odom_pose = motion->odom_poses[i];
      const RbpfStep step = mapper.Process(int64_t(i), prepared);
      result.steps.push_back(step);
      result.matched += step.matched;
      result.fallbacks += step.fallbacks;
      result.odometry_doubted += step.odometry_doubted;
      if (result.steps.size() % kMemorySampleSteps == 0) {
        result.peak_map_bytes_held = std::max(result.peak_map_bytes_held, mapper.MapBytesHeld());
      }
      if (streamer) {
        if (absl::Status s = streamer->AfterStep(mapper); !s.ok()) return s;
      }
    }
    if (progress) progress(int64_t(i + 1), mapper.resamplings());
  }
  if (streamer) {
    if (absl::Status s = streamer->Finish(mapper); !s.ok()) return s;
    result.submaps = streamer->submaps();
    result.streamed_trajectory = streamer->committed();
  }
  result.resamplings = mapper.resamplings();
  result.map_bytes_held = mapper.MapBytesHeld();
  result.map_bytes_full_copies = mapper.MapBytesFullCopies();
  result.peak_map_bytes_held = std::max(result.peak_map_bytes_held, result.map_bytes_held);
  const int best = mapper.BestParticle();
  result.map = mapper.particles()[size_t(best)].map.ToOccupancyGrid();

  // Every scan's pose: processed scans their own, the others from the processed ones around
  // them (ScanPoseInterpolator).
  const ProcessedPath best_poses = mapper.BestTrajectory();
  const ScanPoseInterpolator interpolator(scans, options);
  result.trajectory.resize(scans.size());
  for (size_t k = 0; k < best_poses.size(); ++k) {
    const size_t a = size_t(best_poses[k].first);
    const bool last = k + 1 == best_poses.size();
    const size_t end = last ? scans.size() : size_t(best_poses[k + 1].first);
    for (size_t i = (k == 0 ? 0 : a); i < end; ++i) {
      const core::Pose2 pose = last ? interpolator.Pose(i, a, best_poses[k].second, -1, core::Pose2())
                                    : interpolator.Pose(i, a, best_poses[k].second, best_poses[k + 1].first,
                                                        best_poses[k + 1].second);
      result.trajectory[i] = {scans[i].time_s, pose};
    }
  }
  if (streamer && !streamer->committed_scans().empty()) {
    double sum_t = 0, sum_r = 0;
    for (size_t k = 0; k < streamer->committed_scans().size(); ++k) {
      const size_t i = size_t(streamer->committed_scans()[k]);
      const core::Pose2 change =
          streamer->committed()[k].pose.between(result.trajectory[i].pose * scans[i].base_from_laser);
      const double t = change.translation().norm();
      sum_t += t * t;
      sum_r += change.theta() * change.theta();
      result.streamed_max_change_m = std::max(result.streamed_max_change_m, t);
    }
    const double n = double(streamer->committed_scans().size());
    result.streamed_rms_change_m = std::sqrt(sum_t / n);
    result.streamed_rms_change_rad = std::sqrt(sum_r / n);
  }
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return result;
}

}  // namespace adit::frontend
