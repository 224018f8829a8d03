// The adit map server: durable submap store (SQLite in the data directory), one graph worker,
// the adit.v1 RobotService and MapService, and the gRPC health service, behind bearer-token
// auth and optional TLS. Usable in-process (`adit run` embeds one on loopback; tests start one
// on 127.0.0.1:0) and as the `adit-server` executable (server/main.cc).
// On Start the stored submaps are replayed into the graph worker in arrival order, and the
// server listens only once the replay is done: the restored map is the one the server had.
// Limits (defaults): receive messages up to 32 MiB, send up to 128 MiB; submaps per
// proto_convert::SubmapLimits (4 Mi grid cells, 1 Mi points, 100k scan poses); maps up to
// 64 Mi cells; at most 256 gRPC threads (concurrent calls and streams), of which upload streams
// may hold at most 128 (16 per token; idle 30 s) so that a quarter or more stay for reads
// and health (server/robot_service.h).
// Thread-safety: Start, Shutdown and Wait may be called from different threads; Shutdown is
// idempotent. The accessors are thread-safe.
#pragma once

#include <memory>
#include <mutex>
#include <string>

#include "absl/status/statusor.h"
#include "backend/loop_closure/loop_closure_finder.h"
#include "backend/map_builder.h"
#include "backend/map_snapshot.h"
#include "proto/convert.h"
#include "server/map_service.h"
#include "server/robot_service.h"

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
  std::string data_dir;                            // required; created if missing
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
  backend::MapBuilderOptions map_builder;   // see backend/backend_config.h for the JSON form
  backend::LoopClosureOptions loop_closure;
  bool announce = true;  // print "adit-server listening on HOST:PORT" (and notes) to stdout
};

class MapServer {
 public:
  static absl::StatusOr<std::unique_ptr<MapServer>> Start(const ServerOptions& options);
  ~MapServer();  // Shutdown() + Wait()
  MapServer(const MapServer&) = delete;
  MapServer& operator=(const MapServer&) = delete;

  int port() const { return port_; }
  std::string address() const;  // HOST:PORT with the real port

  // Stops accepting calls, cancels running ones after a short grace period (1 s), stops the
  // graph worker. Idempotent.
  void Shutdown();
  // Blocks until the server has shut down.
  void Wait();

  // Blocks until the graph worker has processed everything queued (tests).
  void WaitUntilIdle();
  std::shared_ptr<const backend::MapSnapshot> snapshot() const;
  const SubmapStore& store() const { return *store_; }
  GraphWorker& worker() { return *worker_; }
  MapServiceImpl& map_service() { return *map_service_; }
  int64_t replayed_submaps() const { return replayed_; }
  // Stored submaps left out of the restore: beyond the coordinate bounds (warned on stderr).
  int64_t skipped_submaps() const { return skipped_; }

 private:
  MapServer() = default;

  ServerOptions options_;
  std::unique_ptr<SubmapStore> store_;
  std::unique_ptr<GraphWorker> worker_;
  std::unique_ptr<Authenticator> authenticator_;
  std::unique_ptr<RobotServiceImpl> robot_service_;
  std::unique_ptr<MapServiceImpl> map_service_;
  std::unique_ptr<grpc::Server> server_;
  std::string host_;
  int port_ = 0;
  int64_t replayed_ = 0;
  int64_t skipped_ = 0;
  std::mutex shutdown_mutex_;
  bool shut_down_ = false;
};

}  // namespace adit::server
