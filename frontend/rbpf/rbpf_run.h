// Runs the RBPF mapper (rbpf_mapper.h) over the laser scans of a log: the motion input and the
// processed scans come from ComputeMotionInput (motion_input.h: the odometry, the front-end's
// local trajectory, or the odometry checked by it; a scan is processed when that motion moved
// >= linear_update_m or turned >= angular_update_rad since the last processed one); afterwards
// every scan of the log gets a pose from the best particle: a processed scan its own, any other
// scan from the processed ones around it and the motion input between them. Also records N_eff, resampling and the particle-cloud volume per processed
// scan, and the particles' map memory (shared tiles vs N full copies). With a sink, the best
// particle's trajectory also goes to it as submaps while the filter runs (RbpfSubmapStreamer:
// a fixed lag of submap_lag_steps processed scans, the front-end's submap builder with
// `frontend_options`, which also configure the front-end of the motion input), finished and
// flushed at the end.
// Thread-safety: a blocking call; the progress callback runs on the calling thread.
#pragma once

#include <cstdint>
#include <functional>
#include <vector>

#include "absl/status/statusor.h"
#include "core/laser_scan.h"
#include "core/occupancy_grid.h"
#include "core/pose2.h"
#include "core/submap_sink.h"
#include "frontend/frontend_options.h"
#include "frontend/rbpf/rbpf_mapper.h"
#include "frontend/rbpf/rbpf_options.h"

namespace adit::frontend {

struct RbpfRunResult {
  std::vector<core::TimedPose2> trajectory;  // one per scan of the input, in input order
  std::vector<RbpfStep> steps;               // one per processed scan
  int64_t resamplings = 0;
  int64_t matched = 0, fallbacks = 0;        // particle updates per proposal kind
  int64_t odometry_doubted = 0;              // particle updates that failed the odometry check
  int64_t odometry_replaced = 0;             // always 0 (the once-per-scan check was removed; reports keep the key)
  int64_t motion_steps_replaced = 0;         // motion_source "checked": steps moved by the front-end
  int64_t front_end_rejected_scans = 0;      // scans the motion input's front-end could not use
  double seconds_front_end = 0;              // the motion input's front-end (part of `seconds`)
  core::OccupancyGrid map;                   // the best particle's
  int64_t map_bytes_held = 0;                // at the end: distinct tiles + tables
  int64_t map_bytes_full_copies = 0;         // at the end: N independent grids
  int64_t peak_map_bytes_held = 0;           // largest map_bytes_held seen (sampled every 25 steps)
  double seconds = 0;                        // wall time of the filter
  // With a sink: submaps handed to it, the laser pose (map frame) each scan was sent with (the
  // scans the submaps hold, in input order), and how far the final trajectory moved away from
  // the poses sent (translation RMS and maximum, rotation RMS): what resampling revised after
  // the lag.
  int64_t submaps = 0;
  std::vector<core::TimedPose2> streamed_trajectory;
  double streamed_rms_change_m = 0, streamed_max_change_m = 0, streamed_rms_change_rad = 0;
};

// `progress(done, resamplings)` is called after every scan. InvalidArgument for invalid options
// or no scans; the sink's first error (Add or Flush) as it is.
absl::StatusOr<RbpfRunResult> RunRbpf(const std::vector<core::LaserScan>& scans, const RbpfOptions& options,
                                      const std::function<void(int64_t, int64_t)>& progress = {},
                                      core::SubmapSink* sink = nullptr, const FrontendOptions& frontend_options = {});

}  // namespace adit::frontend
