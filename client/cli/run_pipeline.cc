#include "client/cli/run_pipeline.h"

#include <chrono>
#include <filesystem>
#include <iostream>
#include <memory>
#include <thread>

#include "backend/backend_config.h"
#include "backend/stats_json.h"
#include "client/cli/cli.h"
#include "client/cli/progress_bar.h"
#include "client/cli/run_steps.h"
#include "client/map_client.h"
#include "client/submap_uploader.h"
#include "client/uploader_sink.h"
#include "core/g2o_io.h"
#include "core/line_reader.h"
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

// The front-end's options (--config, checked) and the embedded server's back-end configuration
// (--server-config), each refused with the flags it does not go with.
absl::Status LoadConfigs(const RunOptions& options, frontend::FrontendOptions* frontend_options,
                         backend::BackendConfig* backend_config) {
  if (!options.config_path.empty()) {
    auto loaded = frontend::LoadFrontendOptions(options.config_path);
    if (!loaded.ok()) return loaded.status();
    *frontend_options = *loaded;
  }
  if (absl::Status s = frontend_options->Validate(); !s.ok()) return s;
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
    *backend_config = *loaded;
  }
  return absl::OkStatus();
}

// The embedded server on loopback (port 0), its store in --data-dir or else a fresh
// OUT/server-data (a fresh map every run: the embedded store is this run's own).
absl::StatusOr<std::unique_ptr<server::MapServer>> StartEmbeddedServer(
    const RunOptions& options, const backend::BackendConfig& backend_config) {
  std::error_code ec;
  server::ServerOptions server_options;
  server_options.data_dir =
      options.data_dir.empty() ? (std::filesystem::path(options.out_dir) / "server-data").string()
                               : options.data_dir;
  if (options.data_dir.empty()) std::filesystem::remove_all(server_options.data_dir, ec);
  server_options.listen_address = "127.0.0.1:0";
  server_options.announce = false;
  server_options.map_builder = backend_config.map_builder;
  server_options.loop_closure = backend_config.loop_closure;
  server_options.http_listen = options.http_listen;
  auto started = server::MapServer::Start(server_options);
  if (!started.ok()) return started.status();
  if ((*started)->web() != nullptr) {
    std::cerr << "adit run: live view on " << (*started)->web()->url() << std::endl;
  }
  return started;
}

// What the server made of the robot's run, read back through the public API. The trajectory
// and map are those of the robot's component (the robots sharing its map frame on a shared
// server); other components' frames are unrelated to it.
struct ServerResults {
  std::vector<core::TimedPose2> trajectory;
  std::string component;
  std::vector<std::string> joined_with;
  client::GraphResult graph;
  client::MapResult map;
  core::OccupancyGrid grid;
};

absl::StatusOr<ServerResults> FetchResults(const client::MapClient& client,
                                           const RunOptions& options) {
  auto finished = FinishOnServer(client, options.robot);
  if (!finished.ok()) return finished.status();
  ServerResults results;
  results.component = options.robot;
  if (finished->trajectory) {
    results.trajectory = finished->trajectory->scan_poses;
    results.component = finished->trajectory->component;
    results.joined_with = finished->trajectory->joined_with;
  }
  auto graph = client.GetGraph();
  if (!graph.ok()) return graph.status();
  results.graph = *std::move(graph);
  client::MapQuery query;
  query.format = client::MapFormat::kGrid;
  query.resolution_m = options.map_resolution_m;
  query.robot = options.robot;
  auto map = client.GetMap(query);
  if (!map.ok()) return map.status();
  results.map = *std::move(map);
  auto grid = results.map.ToOccupancyGrid();
  if (!grid.ok()) return grid.status();
  results.grid = *std::move(grid);
  return results;
}

// map.png, map.yaml, trajectory.txt / .tum and graph.g2o in OUT.
absl::Status WriteOutputs(const RunOptions& options, const ServerResults& results) {
  if (absl::Status s = WriteMapAndTrajectory(options.out_dir, results.grid, results.trajectory);
      !s.ok()) {
    return s;
  }
  auto g2o = client::ToPoseGraphFile(results.graph);
  if (!g2o.ok()) return g2o.status();
  return core::WriteG2oFile((std::filesystem::path(options.out_dir) / "graph.g2o").string(), *g2o);
}

// report.json: the log, the front-end's run, the uploads and what the server made of them.
nlohmann::json Report(const RunOptions& options, const core::CarmenLog& log,
                      const frontend::LocalSlamRun& run, const client::UploaderStats& upload_stats,
                      const ServerResults& results, server::MapServer* embedded,
                      double seconds_total) {
  int64_t loop_closures = 0, rejected = 0;
  for (const auto& c : results.graph.constraints) {
    if (c.type != client::ConstraintType::kLoopClosure && c.type != client::ConstraintType::kInterRobot) continue;
    if (c.status == client::ConstraintStatus::kActive) ++loop_closures;
    else if (c.status == client::ConstraintStatus::kRejected) ++rejected;
  }
  nlohmann::json report = LogRunReport(options.log_path, log, seconds_total, options.out_dir);
  report["robot"] = options.robot;
  report["component"] = results.component;
  report["joined_with"] = results.joined_with;
  report["server"] = options.server.empty() ? "embedded" : options.server;
  report["scans_rejected"] = run.scans_rejected;
  report["trajectory_poses"] = int64_t(results.trajectory.size());
  report["submaps"] = run.submaps;
  report["loop_closures"] = loop_closures;
  report["loop_closures_rejected"] = rejected;
  report["seconds_frontend"] = run.seconds_scans;
  // How many matches were checked against the odometry and what became of them.
  report["frontend"] = frontend::LocalSlamStatsToJson(run.stats);
  report["uploads"] = UploadsJson(upload_stats);
  report["final_chi2"] = results.graph.final_chi2;
  report["map"] = {{"width", results.grid.width()}, {"height", results.grid.height()},
                   {"resolution_m", results.grid.resolution_m()}, {"robots", results.map.robots}};
  if (embedded) {
    // The embedded server's loop-closure search (a remote server's is not part of the API).
    const backend::LoopClosureStats ls = embedded->worker().stats().loop_closure;
    report["loop_closure_search"] = backend::LoopClosureStatsToJson(ls);
    report["data_association"] =
        backend::AssociationStatsToJson(embedded->snapshot()->stats.association);
  }
  return report;
}

}  // namespace

absl::StatusOr<nlohmann::json> RunLog(const RunOptions& options) {
  const auto t_start = Clock::now();
  frontend::FrontendOptions frontend_options;
  backend::BackendConfig backend_config;
  if (absl::Status s = LoadConfigs(options, &frontend_options, &backend_config); !s.ok()) return s;

  // 1. The log (per-log facts such as beam count, field of view, max range and laser offset
  //    come from the log itself).
  auto log = ReadLogAndCreateOutDir(options.log_path, options.out_dir);
  if (!log.ok()) return log.status();

  // 2. The server: remote, or embedded on loopback.
  std::unique_ptr<server::MapServer> embedded;
  std::string address = options.server;
  if (address.empty()) {
    auto started = StartEmbeddedServer(options, backend_config);
    if (!started.ok()) return started.status();
    embedded = std::move(*started);
    address = embedded->address();
  }
  auto upload = OpenUpload(address, options.token, options.tls_ca_file, options.robot,
                           options.patience_s);
  if (!upload.ok()) return upload.status();

  // 3. Front-end: every finished submap is streamed at once; then every one is acknowledged.
  ProgressBar progress(options.progress && StderrIsTerminal(), int64_t(log->scans.size()),
                       DataSeconds(*log));
  auto run = frontend::RunLocalSlam(
      log->scans, frontend_options, /*robot=*/0, *upload->sink,
      [&progress](int64_t done, int64_t submaps) { progress.Update(done, submaps); });
  if (!run.ok()) return run.status();
  const client::UploaderStats upload_stats = upload->sink->uploader().stats();

  // 4. The server finishes the robot's trajectory: all its submaps processed, a final full
  //    optimisation, then the results are read back through the public API.
  progress.Note("front-end done; waiting for the server to absorb the submaps (loop closures, "
                "final optimisation)...");
  auto results = FetchResults(*upload->client, options);
  if (!results.ok()) return results.status();

  // 5. Outputs.
  if (absl::Status s = WriteOutputs(options, *results); !s.ok()) return s;
  nlohmann::json report =
      Report(options, *log, *run, upload_stats, *results, embedded.get(), SecondsSince(t_start));
  const std::filesystem::path out(options.out_dir);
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
