#include "bench/slam_pipeline.h"

#include <chrono>
#include <memory>

#include "backend/map_builder.h"
#include "backend/map_snapshot.h"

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
  double optimize_s = 0;
  absl::Status builder_status = absl::OkStatus();
  double backend_s = 0;
  auto local = frontend::LocalSlam::Create(
      options.frontend, options.robot, [&](std::shared_ptr<const core::Submap> submap) {
        const auto t0 = Clock::now();
        if (builder_status.ok()) builder_status = builder.AddSubmap(std::move(submap));
        const backend::UpdateStats& stats = builder.snapshot()->stats;
        optimize_s += stats.last_optimize_s;
        const double update_s = std::chrono::duration<double>(Clock::now() - t0).count();
        backend_s += update_s;
        result.update_seconds.push_back(update_s);
        result.update_optimize_seconds.push_back(stats.last_optimize_s);
        result.update_iterations.push_back(stats.last_iterations);
      });
  if (!local.ok()) return local.status();
  const auto t0 = Clock::now();
  for (const core::LaserScan& scan : scans) {
    if (absl::Status s = (*local)->AddScan(scan); !s.ok()) continue;  // unusable scan: skipped
    if (!builder_status.ok()) return builder_status;
  }
  (*local)->Finish();
  if (!builder_status.ok()) return builder_status;
  const auto t1 = Clock::now();
  if (absl::Status s = builder.Optimize(); !s.ok()) return s;
  optimize_s += builder.snapshot()->stats.last_optimize_s;
  result.seconds_final_optimize = std::chrono::duration<double>(Clock::now() - t1).count();
  backend_s += result.seconds_final_optimize;
  const double total_s = std::chrono::duration<double>(Clock::now() - t0).count();
  const auto snapshot = builder.snapshot();
  result.trajectory = backend::ScanTrajectory(*snapshot, options.robot);
  result.local_trajectory = (*local)->local_trajectory();
  result.submaps = int64_t(snapshot->submaps.size());
  result.association = snapshot->stats.association;
  for (const backend::Constraint& c : snapshot->constraints) {
    if (c.type == backend::ConstraintType::kSequential) continue;
    ++result.proposals;
    if (c.status == backend::ConstraintStatus::kActive) ++result.loop_closures;
  }
  result.seconds_backend = backend_s;
  result.seconds_frontend = total_s - backend_s;
  result.frontend_stats = (*local)->stats();
  result.seconds_optimize = optimize_s;
  if (finder != nullptr) result.loop_closure_stats = finder->stats();
  return result;
}

}  // namespace adit::bench
