// Runs the RBPF mapper (rbpf_mapper.h) over the laser scans of a log: a scan is processed when
// the odometry moved >= linear_update_m or turned >= angular_update_rad since the last processed
// one; afterwards every scan of the log gets a pose from the best particle: a processed scan its
// own, any other scan the pose of the last processed scan before it composed with the odometry
// between the two. Also records N_eff, resampling and the particle-cloud volume per processed
// scan, and the particles' map memory (shared tiles vs N full copies).
// Thread-safety: a blocking call; the progress callback runs on the calling thread.
#pragma once

#include <cstdint>
#include <functional>
#include <vector>

#include "absl/status/statusor.h"
#include "core/laser_scan.h"
#include "core/occupancy_grid.h"
#include "core/pose2.h"
#include "frontend/rbpf/rbpf_mapper.h"
#include "frontend/rbpf/rbpf_options.h"

namespace adit::frontend {

struct RbpfRunResult {
  std::vector<core::TimedPose2> trajectory;  // one per scan of the input, in input order
  std::vector<RbpfStep> steps;               // one per processed scan
  int64_t resamplings = 0;
  int64_t matched = 0, fallbacks = 0;        // particle updates per proposal kind
  int64_t odometry_doubted = 0;              // particle updates that failed the odometry check
  core::OccupancyGrid map;                   // the best particle's
  int64_t map_bytes_held = 0;                // at the end: distinct tiles + tables
  int64_t map_bytes_full_copies = 0;         // at the end: N independent grids
  int64_t peak_map_bytes_held = 0;           // largest map_bytes_held seen (sampled every 25 steps)
  double seconds = 0;                        // wall time of the filter
};

// `progress(done, resamplings)` is called after every scan. InvalidArgument for invalid options
// or no scans.
absl::StatusOr<RbpfRunResult> RunRbpf(const std::vector<core::LaserScan>& scans, const RbpfOptions& options,
                                      const std::function<void(int64_t, int64_t)>& progress = {});

}  // namespace adit::frontend
