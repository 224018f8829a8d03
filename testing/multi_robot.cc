#include "testing/multi_robot.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <set>
#include <thread>

#include "absl/strings/str_cat.h"
#include "backend/map_builder.h"
#include "backend/types/map_snapshot.h"
#include "core/submap.h"
#include "core/submap_sink.h"
#include "client/map_client.h"
#include "client/submap_uploader.h"
#include "client/uploader_sink.h"
#include "core/process_memory.h"
#include "frontend/local_slam_driver.h"
#include "server/graph_worker.h"
#include "server/map_server.h"

namespace adit::bench {
namespace {

using Clock = std::chrono::steady_clock;
double SecondsSince(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

int64_t Components(const backend::MapSnapshot& snapshot) {
  std::set<int32_t> roots;
  for (const auto& [robot, root] : snapshot.robot_component) roots.insert(root);
  return static_cast<int64_t>(roots.size());
}

// Keeps a robot's submaps for RunRobotsInterleaved.
class CollectingSink final : public core::SubmapSink {
 public:
  explicit CollectingSink(std::string robot) : robot_(std::move(robot)) {}
  absl::Status Add(std::shared_ptr<const core::Submap> submap) override {
    submaps.push_back(std::move(submap));
    return absl::OkStatus();
  }
  absl::Status Flush() override { return absl::OkStatus(); }
  const std::string& robot() const override { return robot_; }
  std::vector<std::shared_ptr<const core::Submap>> submaps;

 private:
  std::string robot_;
};

}  // namespace

absl::StatusOr<InterleavedResult> RunRobotsInterleaved(const std::vector<core::CarmenLog>& parts,
                                                       const frontend::FrontendOptions& frontend,
                                                       const backend::BackendConfig& backend) {
  if (parts.empty()) return absl::InvalidArgumentError("no parts");
  std::vector<CollectingSink> sinks;
  sinks.reserve(parts.size());
  InterleavedResult result;
  for (size_t k = 0; k < parts.size(); ++k) {
    sinks.emplace_back(absl::StrCat("r", k));
    auto run = frontend::RunLocalSlam(parts[k].scans, frontend, int32_t(k), sinks.back());
    if (!run.ok()) return run.status();
    result.submaps.push_back(int64_t(sinks.back().submaps.size()));
    result.rounds = std::max(result.rounds, result.submaps.back());
  }
  backend::MapBuilderOptions builder_options = backend.map_builder;
  builder_options.search_loop_closures = true;
  backend::MapBuilder builder(builder_options);
  auto finder = std::make_unique<backend::LoopClosureFinder>(backend.loop_closure);
  const backend::LoopClosureFinder* stats = finder.get();
  builder.SetConstraintFinder(std::move(finder));
  result.joined_round.assign(parts.size(), -1);
  result.joined_round[0] = 0;
  for (int64_t round = 0; round < result.rounds; ++round) {
    for (CollectingSink& sink : sinks) {
      if (round >= int64_t(sink.submaps.size())) continue;
      if (absl::Status s = builder.AddSubmap(sink.submaps[size_t(round)]); !s.ok()) return s;
    }
    const auto snapshot = builder.snapshot();
    for (size_t k = 1; k < parts.size(); ++k) {
      if (result.joined_round[k] < 0 && snapshot->SameFrame(0, int32_t(k))) {
        result.joined_round[k] = round + 1;
      }
    }
  }
  if (absl::Status s = builder.Optimize(); !s.ok()) return s;
  result.snapshot = builder.snapshot();
  result.loop_closure = stats->stats();
  for (size_t k = 0; k < parts.size(); ++k) {
    result.trajectories.push_back(backend::ScanTrajectory(*result.snapshot, int32_t(k)));
    if (result.joined_round[k] < 0 && result.snapshot->SameFrame(0, int32_t(k))) {
      result.joined_round[k] = result.rounds;  // by the final optimisation's re-searches
    }
  }
  return result;
}

absl::StatusOr<MultiRobotResult> RunMultiRobot(const std::vector<core::CarmenLog>& parts,
                                               const MultiRobotOptions& options) {
  if (parts.empty()) return absl::InvalidArgumentError("no parts");
  std::error_code ec;
  std::filesystem::remove_all(options.data_dir, ec);
  server::ServerOptions server_options;
  server_options.data_dir = options.data_dir;
  server_options.listen_address = "127.0.0.1:0";
  server_options.announce = false;
  server_options.map_builder = options.backend.map_builder;
  server_options.loop_closure = options.backend.loop_closure;
  auto server = server::MapServer::Start(server_options);
  if (!server.ok()) return server.status();
  client::ClientOptions client_options;
  client_options.server = (*server)->address();
  auto client = client::MapClient::Connect(client_options);
  if (!client.ok()) return client.status();

  std::vector<std::string> names;
  std::vector<std::unique_ptr<client::UploaderSink>> sinks;
  std::vector<frontend::RobotScans> robots;
  for (size_t k = 0; k < parts.size(); ++k) {
    names.push_back(absl::StrCat("r", k));
    auto sink = client::UploaderSink::Open(**client, names.back(), client::UploaderOptions{},
                                           /*flush_timeout_s=*/600);
    if (!sink.ok()) return sink.status();
    sinks.push_back(std::move(*sink));
  }
  for (size_t k = 0; k < parts.size(); ++k) {
    robots.push_back({parts[k].scans, sinks[k].get(), /*robot=*/0});
  }

  MultiRobotResult result;
  result.robots = static_cast<int64_t>(parts.size());
  const auto start = Clock::now();
  std::mutex mu;
  std::condition_variable cv;
  bool done = false;
  std::thread sampler([&] {
    std::unique_lock<std::mutex> lock(mu);
    for (;;) {
      const server::GraphWorkerStats stats = (*server)->worker().stats();
      const std::shared_ptr<const backend::MapSnapshot> snapshot = (*server)->snapshot();
      MultiRobotSample s;
      s.t_s = SecondsSince(start);
      s.queue = stats.enqueued - stats.processed;
      s.rss_mb = core::CurrentRssMb();
      s.components = Components(*snapshot);
      if (result.seconds_to_join < 0 && s.components == 1 &&
          static_cast<int64_t>(snapshot->robot_component.size()) == result.robots) {
        result.seconds_to_join = s.t_s;
      }
      result.samples.push_back(s);
      if (cv.wait_for(lock, std::chrono::duration<double>(options.sample_period_s),
                      [&] { return done; })) {
        return;
      }
    }
  });
  const auto stop_sampler = [&] {
    {
      std::lock_guard<std::mutex> lock(mu);
      done = true;
    }
    cv.notify_all();
    sampler.join();
  };

  std::vector<absl::StatusOr<frontend::LocalSlamRun>> runs =
      frontend::RunRobotsConcurrently(robots, options.frontend);
  result.seconds_frontends = SecondsSince(start);
  absl::Status failed;
  for (const auto& run : runs) {
    if (!run.ok() && failed.ok()) failed = run.status();
    if (run.ok()) result.submaps += run->submaps;
  }
  for (const std::string& name : names) {
    if (!failed.ok()) break;
    if (auto finished = (*client)->FinishTrajectory(name, 0.0); !finished.ok()) failed = finished.status();
  }
  result.seconds_total = SecondsSince(start);
  stop_sampler();
  if (!failed.ok()) return failed;

  auto trajectories = (*client)->GetTrajectories();
  if (!trajectories.ok()) return trajectories.status();
  for (const client::RobotTrajectory& t : trajectories->trajectories) {
    result.trajectory.insert(result.trajectory.end(), t.scan_poses.begin(), t.scan_poses.end());
  }
  std::stable_sort(result.trajectory.begin(), result.trajectory.end(),
                   [](const core::TimedPose2& a, const core::TimedPose2& b) { return a.time_s < b.time_s; });
  // A scan shared by two parts (overlap) keeps the pose of the first robot.
  result.trajectory.erase(
      std::unique(result.trajectory.begin(), result.trajectory.end(),
                  [](const core::TimedPose2& a, const core::TimedPose2& b) { return a.time_s == b.time_s; }),
      result.trajectory.end());
  const std::shared_ptr<const backend::MapSnapshot> snapshot = (*server)->snapshot();
  result.components = Components(*snapshot);
  if (result.seconds_to_join < 0 && result.components == 1) result.seconds_to_join = result.seconds_total;
  for (const backend::Constraint& c : snapshot->constraints) {
    if (c.type == backend::ConstraintType::kInterRobot &&
        c.status == backend::ConstraintStatus::kCandidate) {
      ++result.inter_robot_waiting;
    }
    if (c.status != backend::ConstraintStatus::kActive) continue;
    if (c.type == backend::ConstraintType::kInterRobot) ++result.inter_robot_constraints;
    if (c.type == backend::ConstraintType::kLoopClosure) ++result.loop_closures;
  }
  result.loop_closure = (*server)->worker().stats().loop_closure;
  result.association = snapshot->stats.association;
  for (const MultiRobotSample& s : result.samples) {
    result.max_queue = std::max(result.max_queue, s.queue);
    result.max_rss_mb = std::max(result.max_rss_mb, s.rss_mb);
  }
  sinks.clear();
  (*server)->Shutdown();
  return result;
}

}  // namespace adit::bench
