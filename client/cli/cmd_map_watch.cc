// `adit map watch --server HOST:PORT --out DIR [--robot NAME] [--updates N] [--min-interval S]
// [--tail N]`: follows the server's live map (WatchMap) and keeps DIR/map.png (ROS map_server
// values), DIR/map.yaml and DIR/status.json (version, component, robots with their status and
// pose, loop closures by status) up to date, each file replaced atomically after every update,
// for people without a browser. Runs until interrupted (SIGINT/SIGTERM: exits 0 after the update
// in hand), the server ends the stream, or --updates updates have been written; then prints one
// JSON line (updates, version, tiles, bytes received).
#include <atomic>
#include <chrono>
#include <csignal>
#include <filesystem>
#include <iostream>
#include <memory>
#include <string>
#include <thread>

#include "absl/strings/str_cat.h"
#include "client/cli/cli.h"
#include "client/cli/server_flags.h"
#include "client/map_client.h"
#include "client/map_watch.h"
#include "core/line_reader.h"
#include "core/map_io.h"

namespace adit::cli {
namespace {

struct MapWatchFlags {
  ServerFlags server;
  std::string out;
  std::string robot;
  int64_t updates = 0;
  double min_interval_s = 0.5;
  int tail = 200;
};

std::atomic<bool> interrupted{false};
void OnSignal(int) { interrupted.store(true); }

const char* StatusName(adit::v1::ConstraintStatus status) {
  switch (status) {
    case adit::v1::CONSTRAINT_STATUS_ACTIVE: return "accepted";
    case adit::v1::CONSTRAINT_STATUS_REJECTED: return "rejected";
    case adit::v1::CONSTRAINT_STATUS_CANDIDATE: return "candidate";
    default: return "unspecified";
  }
}

nlohmann::json StatusJson(const client::LiveMap& live) {
  const adit::v1::WatchMapUpdate& last = live.last();
  nlohmann::json out;
  out["version"] = last.version();
  out["component"] = last.component();
  out["components"] = nlohmann::json::array();
  for (const std::string& c : last.components()) out["components"].push_back(c);
  out["tiles"] = live.tile_count();
  out["robots"] = nlohmann::json::array();
  for (const adit::v1::RobotStatus& r : last.robots()) {
    nlohmann::json robot = {{"robot", r.robot()},
                            {"connected", r.connected()},
                            {"submaps_in_graph", r.submaps_in_graph()},
                            {"submaps_acknowledged", r.submaps_acknowledged()},
                            {"lag_submaps", r.submaps_acknowledged() - r.submaps_in_graph()},
                            {"last_ack_age_s", r.last_ack_age_s()}};
    if (r.has_pose()) {
      robot["pose"] = {r.pose().x_m(), r.pose().y_m(), r.pose().theta_rad()};
      robot["pose_time_s"] = r.pose_time_s();
    }
    out["robots"].push_back(robot);
  }
  nlohmann::json closures = {{"accepted", 0}, {"rejected", 0}, {"candidate", 0}};
  for (const adit::v1::LoopClosure& c : last.loop_closures()) {
    const char* name = StatusName(c.status());
    if (closures.contains(name)) closures[name] = closures[name].get<int64_t>() + 1;
  }
  out["loop_closures"] = closures;
  return out;
}

absl::Status WriteLiveMap(const client::LiveMap& live, const std::filesystem::path& dir) {
  const core::OccupancyGrid grid = live.Render();
  if (grid.width() > 0 && grid.height() > 0) {
    core::MapImage image = core::RenderMap(grid);
    absl::StatusOr<std::string> png = core::EncodePng(image);
    if (!png.ok()) return png.status();
    if (absl::Status s = core::WriteFileAtomically((dir / "map.png").string(), *png); !s.ok()) {
      return s;
    }
    if (absl::Status s =
            core::WriteFileAtomically((dir / "map.yaml").string(), core::MapYaml(image, "map.png"));
        !s.ok()) {
      return s;
    }
  }
  return core::WriteFileAtomically((dir / "status.json").string(),
                                   DumpJson(StatusJson(live), 2) + "\n");
}

absl::Status RunMapWatch(const MapWatchFlags& flags) {
  if (flags.updates < 0) return absl::InvalidArgumentError("--updates: must be >= 0 (0 = until interrupted)");
  if (!(flags.min_interval_s >= 0.01 && flags.min_interval_s <= 60)) {
    return absl::InvalidArgumentError("--min-interval: must be in [0.01, 60] seconds");
  }
  if (flags.tail < 1 || flags.tail > 100000) {
    return absl::InvalidArgumentError("--tail: must be in [1, 100000]");
  }
  const std::filesystem::path dir(flags.out);
  std::error_code error;
  std::filesystem::create_directories(dir, error);
  if (error || !std::filesystem::is_directory(dir)) {
    return absl::PermissionDeniedError(absl::StrCat("--out: cannot create the folder ", flags.out));
  }
  absl::StatusOr<client::ClientOptions> options = ToClientOptions(flags.server);
  if (!options.ok()) return options.status();
  absl::StatusOr<std::unique_ptr<client::MapClient>> client = client::MapClient::Connect(*options);
  if (!client.ok()) return client.status();
  client::WatchQuery query;
  query.robot = flags.robot;
  query.min_interval_s = flags.min_interval_s;
  query.trajectory_tail = flags.tail;
  absl::StatusOr<std::unique_ptr<client::MapWatch>> watch = client::MapWatch::Open(**client, query);
  if (!watch.ok()) return watch.status();

  // SIGINT/SIGTERM end the watch: a thread turns the flag into a cancellation.
  interrupted.store(false);
  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);
  std::atomic<bool> done{false};
  std::thread canceller([&] {
    while (!done.load()) {
      if (interrupted.load()) {
        (*watch)->Cancel();
        return;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  });
  struct Join {
    std::atomic<bool>* done;
    std::thread* thread;
    ~Join() {
      done->store(true);
      thread->join();
    }
  } join{&done, &canceller};

  client::LiveMap live;
  adit::v1::WatchMapUpdate update;
  int64_t bytes = 0;
  const bool progress = StderrIsTerminal();
  bool stream_ended = false;
  while (flags.updates == 0 || live.updates() < flags.updates) {
    if (!(*watch)->Next(&update)) {
      stream_ended = true;
      break;
    }
    bytes += int64_t(update.ByteSizeLong());
    if (absl::Status s = live.Apply(update); !s.ok()) return s;
    if (absl::Status s = WriteLiveMap(live, dir); !s.ok()) return s;
    if (progress) {
      std::cerr << "\r" << "version " << live.version() << ", " << live.tile_count() << " tiles, "
                << live.last().robots_size() << " robots, " << live.updates() << " updates"
                << std::flush;
    }
  }
  if (progress) std::cerr << "\n";
  if (!stream_ended) {  // done (--updates): end the stream, then drain it
    (*watch)->Cancel();
    while ((*watch)->Next(&update)) {
    }
  }
  const absl::Status finished = (*watch)->Finish();
  const bool ended_by_us = interrupted.load() || !stream_ended;
  if (!finished.ok() && !(ended_by_us && finished.code() == absl::StatusCode::kCancelled)) {
    return absl::Status(finished.code(), absl::StrCat("WatchMap from ", flags.server.server, ": ",
                                                      std::string(finished.message())));
  }
  nlohmann::json out = StatusJson(live);
  out["updates"] = live.updates();
  out["bytes_received"] = bytes;
  out["out"] = flags.out;
  PrintJsonResult(out);
  return absl::OkStatus();
}

ADIT_CLI_COMMAND([](CLI::App& root) {
  CLI::App* map = Subcommand(root, "map", "Global map of a running server");
  CLI::App* cmd = map->add_subcommand(
      "watch", "Follow the server's live map: keep DIR/map.png, map.yaml and status.json current");
  auto flags = std::make_shared<MapWatchFlags>();
  AddServerFlags(cmd, &flags->server);
  cmd->add_option("--out", flags->out, "folder for map.png, map.yaml and status.json")->required();
  cmd->add_option("--robot", flags->robot,
                  "follow this robot's component (default: the component with the most submaps)");
  cmd->add_option("--updates", flags->updates, "stop after this many updates (0 = until interrupted)")
      ->capture_default_str();
  cmd->add_option("--min-interval", flags->min_interval_s, "at most one update per this many seconds")
      ->capture_default_str();
  cmd->add_option("--tail", flags->tail, "trajectory poses per robot in status updates")
      ->capture_default_str();
  SetRunner(cmd, [flags]() { return RunMapWatch(*flags); });
});

}  // namespace
}  // namespace adit::cli
