// adit-server: the map server executable (docs/design.md "The command-line contract").
//   adit-server --data DIR | --store postgresql://... --listen HOST:PORT [--tokens FILE]
//               [--tls-cert F --tls-key F]
//               [--http-listen HOST:PORT] [--salvage] [--max-watchers-per-token N] ...
//   adit-server --health-check HOST:PORT   (exit 0 when the server reports SERVING)
// SIGINT / SIGTERM shut down cleanly; a SIGKILL loses nothing acknowledged (server/submap_store.h).
#include <pthread.h>
#include <signal.h>

#include <cstdlib>
#include <iostream>
#include <string>
#include <thread>

#include <CLI/CLI.hpp>

#include "absl/synchronization/mutex.h"
#include "backend/backend_config.h"
#include "core/process_memory.h"
#include "server/health_probe.h"
#include "server/map_server.h"
#include "server/pg_store.h"

namespace {

using adit::server::MapServer;
using adit::server::RedactPostgresUri;
using adit::server::ServerOptions;

// What the command line sets besides ServerOptions.
struct CommandLine {
  ServerOptions options;
  std::string health_check;
  std::string health_tls_ca, health_tls_name;
  double max_receive_mb = 0, max_send_mb = 0;
  bool no_optimize = false, no_loop_closures = false;
  std::string config_file;
  bool print_config = false;
  bool plan_from_submaps = false;
};

// --data or --store, --listen, the tokens and TLS files, --http-listen.
void AddServiceOptions(CLI::App& app, CommandLine* line) {
  ServerOptions& options = line->options;
  app.add_option("--data", options.data_dir,
                 "data directory (created if missing); holds adit.sqlite3 (the SQLite store)");
  app.add_option("--store", options.store,
                 "instead of --data: the PostgreSQL store, a connection URI "
                 "postgresql://USER[:PASSWORD]@HOST[:PORT]/DATABASE[?host=/socket/dir&...] "
                 "(docs/operations.md \"PostgreSQL store\")");
  app.add_option("--listen", options.listen_address,
                 "HOST:PORT to listen on; port 0 picks a free port (printed at start)")
      ->capture_default_str();
  app.add_option("--tokens", options.tokens_file,
                 "tokens file: one `TOKEN ROLE [ROBOT]` per line, ROLE robot|operator|admin, "
                 "# comments. Without it only loopback clients are accepted")
      ->check(CLI::ExistingFile);
  app.add_option("--tls-cert", options.tls_cert_file, "TLS certificate chain (PEM); with --tls-key")
      ->check(CLI::ExistingFile);
  app.add_option("--tls-key", options.tls_key_file, "TLS private key (PEM); with --tls-cert")
      ->check(CLI::ExistingFile);
  app.add_option("--http-listen", options.http_listen,
                 "HOST:PORT of the operator's web page and HTTP API (/, /map.png, /api/watch); "
                 "port 0 picks a free port (printed at start). Same tokens as gRPC (operator or "
                 "admin); without --tokens only on a loopback address; HTTPS with --tls-cert");
  app.add_option("--http-max-connections", options.web.max_connections,
                 "most web connections open at once, all peers (beyond: refused at once)")
      ->capture_default_str()
      ->check(CLI::Range(1, 1 << 20));
  app.add_option("--http-max-connections-per-ip", options.web.max_connections_per_ip,
                 "most web connections open at once from one address (a reverse proxy is one "
                 "address: raise it to --http-max-connections there)")
      ->capture_default_str()
      ->check(CLI::Range(1, 1 << 20));
  app.add_option("--http-request-timeout-s", options.web.request_timeout_s,
                 "a web request must arrive whole within this of its first byte")
      ->capture_default_str()
      ->check(CLI::Range(0.01, 3600.0));
  app.add_option("--http-idle-timeout-s", options.web.idle_timeout_s,
                 "a web connection without a request's first byte for this long is closed")
      ->capture_default_str()
      ->check(CLI::Range(0.01, 3600.0));
}

// The message, submap, map, thread and upload-stream limits, and --plan-from-submaps.
void AddLimitOptions(CLI::App& app, CommandLine* line) {
  ServerOptions& options = line->options;
  app.add_option("--max-receive-mb", line->max_receive_mb, "largest accepted gRPC message, MiB")
      ->capture_default_str()
      ->check(CLI::Range(1.0, 2047.0));
  app.add_option("--max-send-mb", line->max_send_mb, "largest sent gRPC message (maps), MiB")
      ->capture_default_str()
      ->check(CLI::Range(1.0, 2047.0));
  app.add_option("--max-grid-cells", options.submap_limits.max_grid_cells,
                 "largest submap grid (width*height) accepted")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--max-points", options.submap_limits.max_points,
                 "most points per submap accepted")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--max-scan-poses", options.submap_limits.max_scan_poses,
                 "most scan poses per submap accepted")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--max-map-cells", options.map_query.max_map_cells,
                 "largest global map (cells) GetMap builds")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--read-budget-mb", options.map_query.read_budget_mb,
                 "memory that read calls hold at once, MiB: GetMap builds, GetTrajectories, "
                 "/api/watch, PlanRoute's grids and the planner cache (beyond: a call waits "
                 "--read-budget-wait-s, then RESOURCE_EXHAUSTED)")
      ->capture_default_str()
      ->check(CLI::Range(int64_t{16}, int64_t{1} << 30));
  app.add_option("--read-budget-wait-s", options.map_query.read_budget_wait_s,
                 "how long a read call waits for room in the read budget")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 600.0));
  app.add_option("--planner-cache-mb", options.map_query.planner_cache_mb,
                 "of the read budget, MiB the planners kept between PlanRoute calls may hold "
                 "(least recently used components evicted)")
      ->capture_default_str()
      ->check(CLI::Range(int64_t{0}, int64_t{1} << 30));
  app.add_option("--plan-time-budget-s", options.map_query.planner.max_plan_s,
                 "PlanRoute's search stops after this long (not found, the reason says so)")
      ->capture_default_str()
      ->check(CLI::Range(0.01, 3600.0));
  app.add_option("--goal-lease-s", options.exploration.assign.goal_lease_s,
                 "NextGoal: a robot's goal is freed for the others when the robot has not asked "
                 "for a goal this long")
      ->capture_default_str()
      ->check(CLI::Range(0.01, 86400.0));
  app.add_option("--explore-beta", options.exploration.assign.beta_m2_per_m,
                 "NextGoal: m² of a frontier's gain that one metre of route cost is worth")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1000.0));
  app.add_option("--explore-discount-radius-m", options.exploration.assign.discount_radius_m,
                 "NextGoal: a frontier this close to another robot's goal keeps none of its gain "
                 "(linearly more with distance)")
      ->capture_default_str()
      ->check(CLI::Range(0.01, 100.0));
  app.add_option("--explore-resolution-m", options.exploration.resolution_m,
                 "NextGoal: resolution of the component map the frontiers are found on")
      ->capture_default_str()
      ->check(CLI::Range(0.01, 1.0));
  app.add_flag("--plan-from-submaps", line->plan_from_submaps,
               "PlanRoute draws its map from the submaps at each new version instead of following "
               "the live view's tiles (slower; for comparison)");
  app.add_option("--max-threads", options.max_threads,
                 "most gRPC threads (concurrent calls and upload streams)")
      ->capture_default_str()
      ->check(CLI::Range(4, 100000));
  app.add_option("--max-upload-streams", options.upload_streams.max_streams,
                 "most upload streams open at once (at most 3/4 of --max-threads)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--max-upload-streams-per-token", options.upload_streams.max_streams_per_token,
                 "most upload streams open at once per token (without --tokens: for all local "
                 "clients together)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--upload-idle-timeout-s", options.upload_streams.idle_timeout_s,
                 "an upload stream whose next request does not arrive within this is cancelled")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
}

// WatchMap's slots and the salvage of a damaged store.
void AddWatchAndSalvageOptions(CLI::App& app, CommandLine* line) {
  adit::server::MapQueryOptions& query = line->options.map_query;
  app.add_option("--max-watchers", query.max_watchers,
                 "most WatchMap streams open at once (each holds a gRPC thread); when all are "
                 "taken, the one stalled longest (not reading) is dropped to admit a new one")
      ->capture_default_str()
      ->check(CLI::Range(1, 100000));
  app.add_option("--max-watchers-per-token", query.max_watchers_per_token,
                 "most WatchMap streams open at once per token (without --tokens: for all local "
                 "clients together)")
      ->capture_default_str()
      ->check(CLI::Range(1, 100000));
  app.add_option("--watch-write-deadline", query.watch_write_deadline_s,
                 "seconds a WatchMap update may wait for its client to read it; then the watcher "
                 "is dropped with DEADLINE_EXCEEDED")
      ->capture_default_str()
      ->check(CLI::Range(0.001, 86400.0));
  app.add_flag("--salvage", line->options.salvage,
               "start even if stored submaps are damaged: move them to the store's quarantine "
               "table (nothing deleted), report them on stderr, serve the rest");
}

// The back-end's configuration and the health probe.
void AddConfigAndProbeOptions(CLI::App& app, CommandLine* line) {
  app.add_option("--config", line->config_file,
                 "back-end JSON configuration: map_builder and loop_closure sections "
                 "(config/server.json holds the defaults)");
  app.add_flag("--print-config", line->print_config,
               "print the back-end configuration in effect (defaults, or --config) as JSON and exit");
  app.add_flag("--no-optimize", line->no_optimize, "chain submaps by their relative poses only");
  app.add_flag("--no-loop-closures", line->no_loop_closures, "do not search loop closures");
  app.add_option("--health-check", line->health_check,
                 "probe the server at HOST:PORT (grpc.health.v1) and exit 0 if SERVING, 1 if not");
  app.add_option("--health-tls-ca", line->health_tls_ca,
                 "with --health-check: root certificate (PEM) to connect with TLS");
  app.add_option("--health-tls-name", line->health_tls_name,
                 "with --health-check and TLS: server name to verify (default: the host)");
}

// --health-check: the process's exit code.
int ProbeHealth(const CommandLine& line) {
  adit::server::HealthProbeOptions probe;
  probe.address = line.health_check;
  probe.tls_ca_file = line.health_tls_ca;
  probe.tls_target_name = line.health_tls_name;
  const absl::Status s = adit::server::ProbeHealth(probe);
  if (!s.ok()) {
    std::cerr << "adit-server: " << s.message() << std::endl;
    return 1;
  }
  std::cout << "SERVING" << std::endl;
  return 0;
}

// The back-end configuration (--config, the defaults) and the flags into line->options;
// an exit code when the process ends here (--print-config, an error), else nullopt.
std::optional<int> Configure(CommandLine* line) {
  adit::backend::BackendConfig config;
  if (!line->config_file.empty()) {
    auto loaded = adit::backend::LoadBackendConfig(line->config_file);
    if (!loaded.ok()) {
      std::cerr << "adit-server: " << loaded.status().message() << std::endl;
      return 2;
    }
    config = *loaded;
  }
  if (line->print_config) {
    std::cout << adit::backend::BackendConfigToJson(config);
    return 0;
  }
  ServerOptions& options = line->options;
  if (options.data_dir.empty() == options.store.empty()) {
    std::cerr << "adit-server: give one of --data DIR (SQLite) and --store postgresql://... "
                 "(PostgreSQL) (run with --help)"
              << std::endl;
    return 2;
  }
  options.max_receive_message_bytes = int(line->max_receive_mb * (1 << 20));
  options.max_send_message_bytes = int(line->max_send_mb * (1 << 20));
  options.map_builder = config.map_builder;
  options.loop_closure = config.loop_closure;
  if (line->no_optimize) options.map_builder.optimize = false;
  if (line->no_loop_closures) options.map_builder.search_loop_closures = false;
  return std::nullopt;
}

// Blocks the shutdown signals in every thread; one thread waits for them, from before the
// store is opened: a signal before the server is ready (opening or restoring the store, health
// NOT_SERVING) ends the process at once with exit 0. Nothing is lost: the store is crash-safe
// (as for a SIGKILL) and the restore starts again at the next start.
// Thread-safety: Ready and Fail may race with the signal; the state is guarded by mutex_.
class ShutdownSignals {
 public:
  ShutdownSignals() {
    sigset_t signals;
    sigemptyset(&signals);
    sigaddset(&signals, SIGINT);
    sigaddset(&signals, SIGTERM);
    pthread_sigmask(SIG_BLOCK, &signals, nullptr);
    waiter_ = std::thread([this, signals] { Wait(signals); });
  }
  // A signal from now on shuts `server` down.
  void Ready(MapServer* server) ABSL_LOCKS_EXCLUDED(mutex_) {
    absl::MutexLock lock(&mutex_);
    ready_server_ = server;
  }
  // Ends the process with exit 1 (the waiter thread stays blocked in sigwait).
  [[noreturn]] void Fail(const absl::Status& status) ABSL_LOCKS_EXCLUDED(mutex_) {
    {
      absl::MutexLock lock(&mutex_);
      exiting_ = true;
    }
    std::cerr << "adit-server: " << status.message() << std::endl;
    std::_Exit(1);
  }
  void Join() { waiter_.join(); }

 private:
  void Wait(sigset_t signals) ABSL_LOCKS_EXCLUDED(mutex_) {
    int sig = 0;
    sigwait(&signals, &sig);
    absl::MutexLock lock(&mutex_);
    if (exiting_) return;
    if (ready_server_ == nullptr) {
      std::cerr << "adit-server: signal " << sig
                << " before the server was ready (opening or restoring the store); exiting"
                << std::endl;
      std::_Exit(0);
    }
    std::cerr << "adit-server: signal " << sig << ", shutting down" << std::endl;
    ready_server_->Shutdown();
  }

  absl::Mutex mutex_;
  MapServer* ready_server_ ABSL_GUARDED_BY(mutex_) = nullptr;  // set once ready
  bool exiting_ ABSL_GUARDED_BY(mutex_) = false;
  std::thread waiter_;
};

// Opens the store, restores it, serves until a signal shuts the server down.
int Serve(const ServerOptions& options) {
  ShutdownSignals signals;
  if (options.announce) {
    std::cout << "adit-server: opening the store in "
              << (options.store.empty() ? options.data_dir : RedactPostgresUri(options.store))
              << std::endl;
  }
  auto server = MapServer::Create(options);
  if (!server.ok()) signals.Fail(server.status());
  MapServer* s = server->get();
  if (absl::Status ready = s->WaitUntilReady(); !ready.ok()) signals.Fail(ready);
  signals.Ready(s);
  s->Wait();
  signals.Join();
  server->reset();
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  adit::core::ReturnLargeAllocationsToSystem();
  CLI::App app{
      "adit-server: the adit multi-robot SLAM map server. Robots stream submaps "
      "(adit.v1.RobotService); operators query maps, trajectories and the graph "
      "(adit.v1.MapService). Every acknowledged submap is durable in DATA/adit.sqlite3 "
      "(SQLite, WAL, synchronous=FULL) or in PostgreSQL (--store; committed before the ack) "
      "and restored at start.",
      "adit-server"};
  CommandLine line;
  line.max_receive_mb = line.options.max_receive_message_bytes / double(1 << 20);
  line.max_send_mb = line.options.max_send_message_bytes / double(1 << 20);
  AddServiceOptions(app, &line);
  AddLimitOptions(app, &line);
  AddWatchAndSalvageOptions(app, &line);
  AddConfigAndProbeOptions(app, &line);
  CLI11_PARSE(app, argc, argv);
  line.options.map_query.plan_on_tiles = !line.plan_from_submaps;
  if (!line.health_check.empty()) return ProbeHealth(line);
  if (std::optional<int> exit_code = Configure(&line)) return *exit_code;
  return Serve(line.options);
}
