#include "frontend/local_slam_driver.h"

#include <chrono>
#include <memory>
#include <string>
#include <thread>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/submap.h"
#include "core/submap_sink.h"

namespace adit::frontend {

absl::StatusOr<LocalSlamRun> RunLocalSlam(std::span<const core::LaserScan> scans,
                                          const FrontendOptions& options, int32_t robot,
                                          core::SubmapSink& sink, const ScanProgress& progress) {
  using Clock = std::chrono::steady_clock;
  LocalSlamRun run;
  // LocalSlam's callback returns nothing: the first sink error is kept here, and after it no
  // submap is handed over (it would be out of order).
  absl::Status sink_status;
  auto on_submap = [&](std::shared_ptr<const core::Submap> submap) {
    if (!sink_status.ok()) return;
    ++run.submaps;
    sink_status = sink.Add(std::move(submap));
  };
  auto slam = LocalSlam::Create(options, robot, on_submap);
  if (!slam.ok()) return slam.status();
  const auto t_scans = Clock::now();
  for (size_t i = 0; i < scans.size(); ++i) {
    if (!(*slam)->AddScan(scans[i]).ok()) ++run.scans_rejected;
    if (!sink_status.ok()) return sink_status;
    if (progress) progress(int64_t(i + 1), run.submaps);
  }
  (*slam)->Finish();
  if (!sink_status.ok()) return sink_status;
  const auto t_flush = Clock::now();
  run.seconds_scans = std::chrono::duration<double>(t_flush - t_scans).count();
  if (absl::Status s = sink.Flush(); !s.ok()) return s;
  run.seconds_flush = std::chrono::duration<double>(Clock::now() - t_flush).count();
  run.stats = (*slam)->stats();
  run.local_trajectory = (*slam)->local_trajectory();
  return run;
}

std::vector<absl::StatusOr<LocalSlamRun>> RunRobotsConcurrently(
    const std::vector<RobotScans>& robots, const FrontendOptions& options) {
  std::vector<absl::StatusOr<LocalSlamRun>> results(
      robots.size(), absl::UnknownError("robot thread did not run"));
  {
    std::vector<std::jthread> threads;
    threads.reserve(robots.size());
    for (size_t i = 0; i < robots.size(); ++i) {
      threads.emplace_back([&robots, &options, &results, i] {
        const RobotScans& r = robots[i];
        if (r.sink == nullptr) {
          results[i] = absl::InvalidArgumentError(absl::StrCat("robots[", i, "]: no sink"));
          return;
        }
        absl::StatusOr<LocalSlamRun> run = RunLocalSlam(r.scans, options, r.robot, *r.sink);
        if (!run.ok()) {
          run = absl::Status(run.status().code(), absl::StrCat("robot '", r.sink->robot(),
                                                               "': ", run.status().message()));
        }
        results[i] = std::move(run);
      });
    }
  }  // the jthreads join here
  return results;
}

}  // namespace adit::frontend
