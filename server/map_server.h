// The adit map server: durable submap store (SQLite in the data directory, or PostgreSQL;
// server/submap_store.h), one graph worker, the adit.v1 RobotService and MapService, and the
// gRPC health service, behind bearer-token auth and optional TLS. Usable in-process (`adit run` embeds one on loopback; tests start one
// on 127.0.0.1:0) and as the `adit-server` executable (server/main.cc).
// The server listens at once (Create) and replays the stored submaps into the graph worker in
// arrival order on a thread of its own; until the graph holds the submaps it had decided (one
// restore batch with their stored decisions, no search) the health service reports NOT_SERVING
// and every adit RPC is answered UNAVAILABLE (server/serving_gate.h). Then it serves (SERVING,
// reads and uploads) while the stored submaps the graph had not decided yet (a backlog when
// it stopped) go through the worker's queue with the search, behind the batch; ListRobots and
// WatchMap show that backlog (submaps_queued). Start = Create + WaitUntilReady.
// Limits (defaults): receive messages up to 32 MiB, send up to 128 MiB; submaps per
// proto_convert::SubmapLimits (4 Mi grid cells, 1 Mi points, 100k scan poses); maps up to
// 64 Mi cells; at most 256 gRPC threads (concurrent calls and streams), of which upload streams
// may hold at most 128 (16 per token; idle 30 s) so that a quarter or more stay for reads
// and health (server/robot_service.h).
// With ServerOptions::http_listen it also serves the operator's web page (server/web_server.h).
// Thread-safety: Start, Shutdown and Wait may be called from different threads; Shutdown is
// idempotent. The accessors are thread-safe. shut_down_ is guarded by shutdown_mutex_, the
// restore's outcome by ready_mutex_ (checked by clang's -Wthread-safety).
#pragma once

#include <atomic>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <thread>

#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "backend/loop_closure/loop_closure_finder.h"
#include "backend/map_builder.h"
#include "backend/types/map_snapshot.h"
#include "proto/convert.h"
#include "backend/tiled_map.h"
#include "server/exploration_service.h"
#include "server/map_publisher.h"
#include "server/map_service.h"
#include "server/robot_service.h"
#include "server/serving_gate.h"
#include "server/web_server.h"

namespace grpc {
class Server;
}

namespace adit::server {

class Authenticator;
class GraphWorker;
class MapServiceImpl;
class RobotServiceImpl;
class SubmapStore;

struct ServerOptions {
  std::string data_dir;  // the SQLite store's directory (created if missing), or empty with:
  std::string store;     // a postgresql:// URI: the PostgreSQL store (server/pg_store.h)
  std::string listen_address = "127.0.0.1:50051";  // HOST:PORT; port 0 picks a free port
  std::string tokens_file;                         // empty: loopback clients only
  std::string tls_cert_file;                       // PEM; both or neither
  std::string tls_key_file;
  int max_receive_message_bytes = 32 << 20;
  int max_send_message_bytes = 128 << 20;
  int max_threads = 256;
  UploadStreamOptions upload_streams;  // must leave max(4, max_threads / 4) threads
  proto_convert::SubmapLimits submap_limits;
  MapQueryOptions map_query;
  ExplorationServiceOptions exploration;   // NextGoal (server/exploration_service.h)
  backend::TiledMapOptions map_tiles;       // the live view (server/map_publisher.h)
  MapPublisherOptions map_publisher;        // its idle time, cache, priority, coalescing
  backend::MapBuilderOptions map_builder;   // see backend/backend_config.h for the JSON form
  backend::LoopClosureOptions loop_closure;
  // The operator's web page and HTTP API (server/web_server.h), HOST:PORT (port 0 picks a free
  // port); empty: none. It uses the tokens and the TLS files above.
  std::string http_listen;
  WebServerOptions web;  // its listen address and TLS files are the ones above
  // A damaged stored submap (checksum, parse, validation) refuses the start, naming it; with
  // salvage it is moved to the store's quarantine table, reported on stderr, and the server
  // starts with the rest (adit-server --salvage; docs/operations.md "Salvage").
  bool salvage = false;
  bool announce = true;  // print "adit-server listening on HOST:PORT" (and notes) to stdout
                         // once ready, i.e. after the restore; the web page's URL at once
  std::function<void()> before_restore;  // tests: runs on the restore thread before the replay
  // Tests: runs on the graph worker before each submap it adds with the search (not the
  // restore batch), e.g. to hold the graph behind a backlog.
  std::function<void(const core::SubmapId&)> before_add_submap;
};

class MapServer {
 public:
  // Listens and restores; returns once ready (the restore's error if it fails).
  static absl::StatusOr<std::unique_ptr<MapServer>> Start(const ServerOptions& options);
  // Listens (health NOT_SERVING) and returns while the store is restored in the background.
  static absl::StatusOr<std::unique_ptr<MapServer>> Create(const ServerOptions& options);
  // Blocks until the restore ends: OK and SERVING, its error, or Cancelled after Shutdown().
  absl::Status WaitUntilReady() ABSL_LOCKS_EXCLUDED(ready_mutex_);
  ~MapServer();  // Shutdown() + Wait()
  MapServer(const MapServer&) = delete;
  MapServer& operator=(const MapServer&) = delete;

  int port() const { return port_; }
  std::string address() const;  // HOST:PORT with the real port
  // The web page's server (nullptr without http_listen): its port() and url().
  WebServer* web() { return web_.get(); }

  // Stops accepting calls, cancels running ones after a short grace period (1 s), stops the
  // graph worker. Idempotent.
  void Shutdown() ABSL_LOCKS_EXCLUDED(shutdown_mutex_);
  // Blocks until the server has shut down.
  void Wait();

  // Blocks until the graph worker has processed everything queued (tests).
  void WaitUntilIdle();
  std::shared_ptr<const backend::MapSnapshot> snapshot() const;
  const SubmapStore& store() const { return *store_; }
  GraphWorker& worker() { return *worker_; }
  MapServiceImpl& map_service() { return *map_service_; }
  ExplorationServiceImpl& exploration_service() { return *exploration_service_; }
  MapPublisher& publisher() { return *publisher_; }
  int64_t replayed_submaps() const { return replayed_; }
  // Stored submaps left out of the restore: beyond the coordinate bounds (warned on stderr).
  int64_t skipped_submaps() const { return skipped_; }
  // Damaged stored submaps moved to the store's quarantine by ServerOptions::salvage.
  int64_t quarantined_submaps() const { return quarantined_; }

 private:
  MapServer() = default;
  void Restore() ABSL_LOCKS_EXCLUDED(shutdown_mutex_, ready_mutex_);  // the restore thread

  ServerOptions options_;
  std::unique_ptr<SubmapStore> store_;
  std::unique_ptr<GraphWorker> worker_;
  std::unique_ptr<MapPublisher> publisher_;  // after worker_: destroyed before it
  std::unique_ptr<Authenticator> authenticator_;
  std::unique_ptr<RobotServiceImpl> robot_service_;
  std::unique_ptr<MapServiceImpl> map_service_;
  std::unique_ptr<ExplorationServiceImpl> exploration_service_;
  std::unique_ptr<grpc::Server> server_;
  std::unique_ptr<WebServer> web_;  // after the services: stopped and destroyed before them
  std::string host_;
  int port_ = 0;
  int64_t replayed_ = 0;
  int64_t skipped_ = 0;
  int64_t quarantined_ = 0;
  ServingGate gate_;
  std::atomic<bool> stopping_{false};
  absl::Mutex shutdown_mutex_;
  bool shut_down_ ABSL_GUARDED_BY(shutdown_mutex_) = false;
  std::thread restore_thread_;
  absl::Mutex ready_mutex_;
  absl::CondVar ready_changed_;
  std::optional<absl::Status> ready_ ABSL_GUARDED_BY(ready_mutex_);  // set when the restore ends
};

}  // namespace adit::server
