#include "testing/slam_pipeline.h"

#include <chrono>
#include <memory>
#include <string>

#include "backend/map_builder.h"
#include "backend/map_builder_sink.h"
#include "backend/types/map_snapshot.h"
#include "frontend/local_slam_driver.h"

namespace adit::bench {

absl::StatusOr<PipelineResult> RunPipeline(const std::vector<core::LaserScan>& scans,
                                           const PipelineOptions& options) {
  using Clock = std::chrono::steady_clock;
  PipelineResult result;
  backend::MapBuilderOptions builder_options = options.map_builder;
  builder_options.search_loop_closures = options.loop_closure;
  backend::MapBuilder builder(builder_options);
  backend::LoopClosureFinder* finder = nullptr;
  if (options.loop_closure) {
    auto owned = std::make_unique<backend::LoopClosureFinder>(options.loop_closure_options);
    finder = owned.get();
    builder.SetConstraintFinder(std::move(owned));
  }
  backend::MapBuilderSink sink(&builder, "robot" + std::to_string(options.robot));
  auto run = frontend::RunLocalSlam(scans, options.frontend, options.robot, sink);
  if (!run.ok()) return run.status();
  const auto t1 = Clock::now();
  if (absl::Status s = builder.Optimize(); !s.ok()) return s;
  result.seconds_final_optimize = std::chrono::duration<double>(Clock::now() - t1).count();
  const backend::MapBuilderSinkStats& updates = sink.stats();
  result.update_seconds = updates.update_seconds;
  result.update_optimize_seconds = updates.update_optimize_seconds;
  result.update_iterations = updates.update_iterations;
  const auto snapshot = builder.snapshot();
  result.trajectory = backend::ScanTrajectory(*snapshot, options.robot);
  result.local_trajectory = std::move(run->local_trajectory);
  result.submaps = int64_t(snapshot->submaps.size());
  result.association = snapshot->stats.association;
  for (const backend::Constraint& c : snapshot->constraints) {
    if (c.type == backend::ConstraintType::kSequential) continue;
    ++result.proposals;
    if (c.status == backend::ConstraintStatus::kActive) ++result.loop_closures;
  }
  result.seconds_backend = updates.seconds + result.seconds_final_optimize;
  // The scan loop's wall time includes the synchronous updates: the front-end's own is the rest.
  result.seconds_frontend = run->seconds_scans + run->seconds_flush - updates.seconds;
  result.frontend_stats = run->stats;
  result.seconds_optimize = updates.seconds_optimize + snapshot->stats.last_optimize_s;
  if (finder != nullptr) result.loop_closure_stats = finder->stats();
  result.snapshot = snapshot;
  return result;
}

}  // namespace adit::bench
