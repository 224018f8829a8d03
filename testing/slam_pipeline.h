// The in-process SLAM pipeline used by slam_bench and the end-to-end test: scans through the
// front-end (frontend::RunLocalSlam), each finished submap into a backend::MapBuilder (with the
// loop-closure finder) through a backend::MapBuilderSink, a final optimisation, and the
// per-scan trajectory (backend::ScanTrajectory). `adit run` runs the same scan loop into a
// client::UploaderSink (the gRPC server).
// Thread-safety: RunPipeline is reentrant.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "backend/loop_closure/loop_closure_finder.h"
#include "backend/map_builder.h"
#include "core/laser_scan.h"
#include "core/pose2.h"
#include "frontend/frontend_options.h"
#include "frontend/local_slam.h"

namespace adit::bench {

struct PipelineOptions {
  frontend::FrontendOptions frontend;
  backend::LoopClosureOptions loop_closure_options;
  backend::MapBuilderOptions map_builder;  // search_loop_closures is taken from loop_closure
  bool loop_closure = true;
  int32_t robot = 0;
};

struct PipelineResult {
  std::vector<core::TimedPose2> trajectory;        // optimised, one pose per scan
  std::vector<core::TimedPose2> local_trajectory;  // front-end only
  int64_t submaps = 0;
  int64_t loop_closures = 0;  // active loop-closure constraints in the final graph
  int64_t proposals = 0;
  double seconds_frontend = 0;
  double seconds_backend = 0;
  double seconds_optimize = 0;  // of the backend time, in the optimiser (updates + final)
  // Per incremental update (one AddSubmap: loop-closure search + bounded optimisation).
  std::vector<double> update_seconds, update_optimize_seconds;
  std::vector<int> update_iterations;
  double seconds_final_optimize = 0;
  frontend::LocalSlamStats frontend_stats;
  backend::LoopClosureStats loop_closure_stats;
  backend::AssociationStats association;
  std::shared_ptr<const backend::MapSnapshot> snapshot;  // the final graph
};

absl::StatusOr<PipelineResult> RunPipeline(const std::vector<core::LaserScan>& scans,
                                           const PipelineOptions& options);

}  // namespace adit::bench
