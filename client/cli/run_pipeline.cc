#include "client/cli/run_pipeline.h"

#include <sys/resource.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <thread>

#include "absl/strings/str_cat.h"
#include "backend/backend_config.h"
#include "backend/stats_json.h"
#include "client/cli/cli.h"
#include "client/cli/progress_bar.h"
#include "client/map_client.h"
#include "client/submap_uploader.h"
#include "client/uploader_sink.h"
#include "core/carmen_reader.h"
#include "core/g2o_io.h"
#include "core/line_reader.h"
#include "core/map_io.h"
#include "core/process_memory.h"
#include "core/trajectory_io.h"
#include "frontend/frontend_options.h"
#include "frontend/local_slam_driver.h"
#include "server/graph_worker.h"
#include "server/map_server.h"

namespace adit::cli {

namespace {

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

}  // namespace

absl::StatusOr<nlohmann::json> RunLog(const RunOptions& options) {
  const auto t_start = Clock::now();
  frontend::FrontendOptions frontend_options;
  if (!options.config_path.empty()) {
    auto loaded = frontend::LoadFrontendOptions(options.config_path);
    if (!loaded.ok()) return loaded.status();
    frontend_options = *loaded;
  }
  if (absl::Status s = frontend_options.Validate(); !s.ok()) return s;
  backend::BackendConfig backend_config;
  if ((!options.http_listen.empty() || options.http_linger_s > 0) && !options.server.empty()) {
    return absl::InvalidArgumentError(
        "--http-listen serves the embedded server's page; a remote server takes adit-server "
        "--http-listen");
  }
  if (!options.server_config_path.empty()) {
    if (!options.server.empty()) {
      return absl::InvalidArgumentError(
          "--server-config configures the embedded server; a remote one takes adit-server --config");
    }
    auto loaded = backend::LoadBackendConfig(options.server_config_path);
    if (!loaded.ok()) return loaded.status();
    backend_config = *loaded;
  }

  // 1. The log (per-log facts such as beam count, field of view, max range and laser offset
  //    come from the log itself).
  auto log = core::ReadCarmenLog(options.log_path);
  if (!log.ok()) return log.status();
  if (log->scans.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(options.log_path, ": no laser scans (FLASER, ROBOTLASER1)"));
  }
  const double data_seconds = log->scans.back().time_s - log->scans.front().time_s;

  std::error_code ec;
  std::filesystem::create_directories(options.out_dir, ec);
  if (ec) return absl::PermissionDeniedError(absl::StrCat(options.out_dir, ": cannot create: ", ec.message()));

  // 2. The server: remote, or embedded on loopback.
  std::unique_ptr<server::MapServer> embedded;
  std::string address = options.server;
  if (address.empty()) {
    server::ServerOptions server_options;
    server_options.data_dir =
        options.data_dir.empty() ? (std::filesystem::path(options.out_dir) / "server-data").string()
                                 : options.data_dir;
    // A fresh map every run: the embedded store is this run's own.
    if (options.data_dir.empty()) std::filesystem::remove_all(server_options.data_dir, ec);
    server_options.listen_address = "127.0.0.1:0";
    server_options.announce = false;
    server_options.map_builder = backend_config.map_builder;
    server_options.loop_closure = backend_config.loop_closure;
    server_options.http_listen = options.http_listen;
    auto started = server::MapServer::Start(server_options);
    if (!started.ok()) return started.status();
    embedded = std::move(*started);
    address = embedded->address();
    if (embedded->web() != nullptr) {
      std::cerr << "adit run: live view on " << embedded->web()->url() << std::endl;
    }
  }
  client::ClientOptions client_options;
  client_options.server = address;
  client_options.token = options.token;
  client_options.tls_root_cert_file = options.tls_ca_file;
  auto client = client::MapClient::Connect(client_options);
  if (!client.ok()) return client.status();
  client::UploaderOptions uploader_options;
  uploader_options.patience_s = options.patience_s;
  auto sink = client::UploaderSink::Open(**client, options.robot, uploader_options,
                                         /*flush_timeout_s=*/options.patience_s);
  if (!sink.ok()) return sink.status();

  // 3. Front-end: every finished submap is streamed at once; then every one is acknowledged.
  ProgressBar progress(options.progress && StderrIsTerminal(), int64_t(log->scans.size()), data_seconds);
  auto run = frontend::RunLocalSlam(
      log->scans, frontend_options, /*robot=*/0, **sink,
      [&progress](int64_t done, int64_t submaps) { progress.Update(done, submaps); });
  if (!run.ok()) return run.status();
  const client::UploaderStats upload_stats = (*sink)->uploader().stats();

  // 4. The server finishes the robot's trajectory: all its submaps processed, a final full
  //    optimisation, then the results are read back through the public API.
  //    No deadline: the server may need minutes to catch up on a large log, and the channel's
  //    keepalive notices a server that went away.
  progress.Note("front-end done; waiting for the server to absorb the submaps (loop closures, "
                "final optimisation)...");
  auto finished = (*client)->FinishTrajectory(options.robot, 0.0);
  if (!finished.ok()) return finished.status();

  auto trajectories = (*client)->GetTrajectories({options.robot});
  if (!trajectories.ok()) return trajectories.status();
  // The robot's trajectory and map are those of its component (the robots sharing its map
  // frame on a shared server); other components' frames are unrelated to it.
  std::vector<core::TimedPose2> trajectory;
  std::string component = options.robot;
  std::vector<std::string> joined_with;
  for (const auto& t : trajectories->trajectories) {
    if (t.robot != options.robot) continue;
    trajectory = t.scan_poses;
    component = t.component;
    joined_with = t.joined_with;
  }
  auto graph = (*client)->GetGraph();
  if (!graph.ok()) return graph.status();
  client::MapQuery query;
  query.format = client::MapFormat::kGrid;
  query.resolution_m = options.map_resolution_m;
  query.robot = options.robot;
  auto map = (*client)->GetMap(query);
  if (!map.ok()) return map.status();
  auto grid = map->ToOccupancyGrid();
  if (!grid.ok()) return grid.status();

  // 5. Outputs.
  const std::filesystem::path out(options.out_dir);
  const core::MapImage image = core::RenderMap(*grid);
  if (absl::Status s = core::WritePng(image, (out / "map.png").string()); !s.ok()) return s;
  if (absl::Status s = core::WriteRosMap(image, (out / "map.yaml").string()); !s.ok()) return s;
  if (absl::Status s = core::WriteTrajectoryText((out / "trajectory.txt").string(), trajectory); !s.ok()) return s;
  if (absl::Status s = core::WriteTrajectoryTum((out / "trajectory.tum").string(), trajectory); !s.ok()) return s;
  auto g2o = client::ToPoseGraphFile(*graph);
  if (!g2o.ok()) return g2o.status();
  if (absl::Status s = core::WriteG2oFile((out / "graph.g2o").string(), *g2o); !s.ok()) return s;

  int64_t loop_closures = 0, rejected = 0;
  for (const auto& c : graph->constraints) {
    if (c.type != client::ConstraintType::kLoopClosure && c.type != client::ConstraintType::kInterRobot) continue;
    if (c.status == client::ConstraintStatus::kActive) ++loop_closures;
    else if (c.status == client::ConstraintStatus::kRejected) ++rejected;
  }
  const double seconds_total = SecondsSince(t_start);
  nlohmann::json report;
  report["log"] = options.log_path;
  report["robot"] = options.robot;
  report["component"] = component;
  report["joined_with"] = joined_with;
  report["server"] = options.server.empty() ? "embedded" : options.server;
  report["scans"] = int64_t(log->scans.size());
  report["scans_rejected"] = run->scans_rejected;
  report["trajectory_poses"] = int64_t(trajectory.size());
  report["submaps"] = run->submaps;
  report["loop_closures"] = loop_closures;
  report["loop_closures_rejected"] = rejected;
  report["log_warnings"] = log->stats.malformed;
  report["max_range_m"] = log->scans.front().max_range_m;
  report["beams"] = int64_t(log->scans.front().ranges_m.size());
  report["data_seconds"] = data_seconds;
  report["seconds_frontend"] = run->seconds_scans;
  // How many matches were checked against the odometry and what became of them.
  report["frontend"] = frontend::LocalSlamStatsToJson(run->stats);
  report["seconds_total"] = seconds_total;
  report["realtime_factor"] = seconds_total > 0 ? data_seconds / seconds_total : 0;
  report["peak_rss_mb"] = core::PeakRssMb();
  report["uploads"] = {{"sent", upload_stats.sent}, {"acked", upload_stats.acked},
                       {"resent", upload_stats.resent}, {"duplicates", upload_stats.duplicates},
                       {"reconnects", upload_stats.reconnects}};
  report["final_chi2"] = graph->final_chi2;
  report["map"] = {{"width", grid->width()}, {"height", grid->height()},
                   {"resolution_m", grid->resolution_m()}, {"robots", map->robots}};
  if (embedded) {
    // The embedded server's loop-closure search (a remote server's is not part of the API).
    const backend::LoopClosureStats ls = embedded->worker().stats().loop_closure;
    report["loop_closure_search"] = backend::LoopClosureStatsToJson(ls);
    report["data_association"] =
        backend::AssociationStatsToJson(embedded->snapshot()->stats.association);
  }
  report["out"] = options.out_dir;
  if (absl::Status s = core::WriteFileAtomically((out / "report.json").string(), DumpJson(report, 2) + "\n"); !s.ok()) return s;
  if (embedded && embedded->web() != nullptr && options.http_linger_s > 0) {
    std::cerr << "adit run: done; the live view stays on " << embedded->web()->url() << " for "
              << options.http_linger_s << " s" << std::endl;
    std::this_thread::sleep_for(std::chrono::duration<double>(options.http_linger_s));
  }
  if (embedded) embedded->Shutdown();
  return report;
}

}  // namespace adit::cli
