#include "server/map_server.h"

#include <atomic>
#include <chrono>
#include <fstream>
#include <iostream>
#include <limits>
#include <map>
#include <set>
#include <vector>
#include <sstream>

#include <grpcpp/health_check_service_interface.h>
#include <grpcpp/resource_quota.h>
#include <grpcpp/security/server_credentials.h>
#include <grpcpp/server.h>
#include <grpcpp/server_builder.h>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "server/auth.h"
#include "server/graph_worker.h"
#include "server/map_service.h"
#include "server/robot_service.h"
#include "server/submap_store.h"

namespace adit::server {
namespace {

absl::StatusOr<std::string> ReadFile(const std::string& path, const std::string& what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat(path, ": cannot read ", what));
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

// Restores the stored map: the submaps the graph had decided (a prefix of each robot's) go to
// the worker as one batch with the stored constraints and decisions (no loop-closure search);
// the rest are queued after it in arrival order and searched as new.
// A stored submap beyond `bounds`' coordinate bounds (stored before they existed) is skipped
// with a warning: it would make every map of its component undrawable. A damaged one (checksum,
// parse, validation) refuses the restore, naming it, unless `salvage`: then it is moved to the
// store's quarantine table and reported. Either way the robot's later submaps cannot chain to
// it: they are queued (not restored) and refused by the map builder (counted as refused), and
// the restore batch leaves out the stored constraints that name a submap it does not hold.
struct ReplayResult {
  int64_t replayed = 0;
  int64_t skipped = 0;
  std::vector<DamagedSubmap> quarantined;
};

// The damaged rows' report (stderr) and their move to the quarantine.
absl::Status QuarantineDamaged(SubmapStore& store, const std::vector<DamagedSubmap>& damaged) {
  if (damaged.empty()) return absl::OkStatus();
  for (const DamagedSubmap& d : damaged) {
    const std::optional<std::string> name = store.RobotName(d.robot);
    std::cerr << "adit-server: --salvage: " << store.path() << ": quarantined submap "
              << (name ? *name : absl::StrCat(d.robot)) << "/" << d.index << " (robot id "
              << d.robot << "): " << d.reason << std::endl;
  }
  if (absl::Status s = store.Quarantine(damaged); !s.ok()) return s;
  std::cerr << "adit-server: --salvage: " << damaged.size()
            << " damaged submaps moved to the quarantine table of " << store.path()
            << " (nothing deleted; docs/operations.md \"Salvage\" says how to get them back); "
               "their robots' later submaps cannot chain past them" << std::endl;
  return absl::OkStatus();
}

absl::StatusOr<ReplayResult> Replay(SubmapStore& store, GraphWorker* worker,
                                    const proto_convert::SubmapLimits& bounds, bool salvage,
                                    const std::atomic<bool>* stop) {
  // The stored bytes passed validation when they arrived; limits may have been lowered since,
  // so replay with the widest ones (the coordinate bounds apart, checked on their own).
  const proto_convert::SubmapLimits wide = proto_convert::SubmapLimits::Unlimited();
  std::map<int32_t, int64_t> decided = store.DecidedNextIndex();
  std::vector<std::shared_ptr<const core::Submap>> restored;
  std::vector<std::shared_ptr<const core::Submap>> searched;
  std::set<core::SubmapId> in_batch;
  ReplayResult result;
  std::vector<DamagedSubmap> damaged;
  const auto leave_out = [&](int32_t robot, int64_t index) {  // later ones cannot chain
    auto it = decided.find(robot);
    if (it != decided.end()) it->second = std::min(it->second, index);
  };
  // Quarantined by an earlier --salvage: their robots' later submaps cannot chain either.
  absl::StatusOr<std::vector<DamagedSubmap>> earlier = store.Quarantined();
  if (!earlier.ok()) return earlier.status();
  for (const DamagedSubmap& d : *earlier) leave_out(d.robot, d.index);
  absl::Status s = store.ForEachSubmap(
      [&](int32_t robot, int64_t index, const std::string& bytes) -> absl::Status {
        if (stop->load()) return absl::CancelledError("shut down while restoring");
        adit::v1::Submap proto;
        absl::StatusOr<core::Submap> submap = absl::DataLossError("does not parse");
        if (proto.ParseFromString(bytes)) submap = proto_convert::FromProto(proto, wide);
        if (!submap.ok()) {
          if (!salvage) {
            return absl::DataLossError(absl::StrCat(store.path(), ": stored submap ", robot, "/",
                                                    index, ": ", submap.status().message()));
          }
          damaged.push_back({robot, index, std::string(submap.status().message())});
          leave_out(robot, index);
          return absl::OkStatus();
        }
        if (absl::Status b = proto_convert::CheckCoordinateBounds(proto, bounds); !b.ok()) {
          std::cerr << "adit-server: warning: " << store.path() << ": stored submap "
                    << proto.robot() << "/" << index << " skipped: " << b.message()
                    << " (the robot's later submaps cannot chain to it)" << std::endl;
          ++result.skipped;
          leave_out(robot, index);
          return absl::OkStatus();
        }
        submap->id.robot = robot;
        auto shared = std::make_shared<const core::Submap>(std::move(*submap));
        const auto it = decided.find(robot);
        const bool restore = it != decided.end() && index < it->second;
        if (restore) in_batch.insert(shared->id);
        (restore ? restored : searched).push_back(std::move(shared));
        ++result.replayed;
        return absl::OkStatus();
      },
      salvage ? &damaged : nullptr);
  if (!s.ok()) {
    if (absl::IsDataLoss(s)) {
      return absl::DataLossError(absl::StrCat(
          s.message(), " (start with --salvage to move the damaged submaps to a quarantine "
                       "table and serve the rest)"));
    }
    return s;
  }
  for (const DamagedSubmap& d : damaged) leave_out(d.robot, d.index);  // checksum ones too
  if (absl::Status q = QuarantineDamaged(store, damaged); !q.ok()) return q;
  result.quarantined = std::move(damaged);
  // A robot cut short (skipped or damaged submap): its decided submaps past the cut go back
  // to the queue, where the map builder refuses them (they cannot chain).
  std::vector<std::shared_ptr<const core::Submap>> batch, requeued;
  for (auto& submap : restored) {
    const core::SubmapId id = submap->id;
    if (id.index < decided[id.robot]) {
      batch.push_back(std::move(submap));
    } else {
      in_batch.erase(id);
      requeued.push_back(std::move(submap));
    }
  }
  searched.insert(searched.begin(), std::make_move_iterator(requeued.begin()),
                  std::make_move_iterator(requeued.end()));
  if (!batch.empty()) {
    absl::StatusOr<std::vector<backend::Constraint>> constraints = store.Constraints();
    if (!constraints.ok()) return constraints.status();
    std::erase_if(*constraints, [&](const backend::Constraint& c) {
      return !in_batch.count(c.from) || !in_batch.count(c.to);
    });
    worker->EnqueueRestore(std::move(batch), std::move(*constraints));
  }
  for (auto& submap : searched) worker->Enqueue(std::move(submap));
  return result;
}

// The limits every other part checks later, checked at once.
int MaxThreads(const ServerOptions& options) { return std::max(4, options.max_threads); }

absl::Status ValidateLimits(const ServerOptions& options) {
  if (options.max_receive_message_bytes <= 0 || options.max_send_message_bytes <= 0) {
    return absl::InvalidArgumentError("maximum message sizes must be positive");
  }
  if (absl::Status s = options.map_query.Validate(); !s.ok()) return s;
  if (absl::Status s = options.exploration.Validate(); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("exploration: ", s.message()));
  }
  const int max_threads = MaxThreads(options);
  if (absl::Status s = options.upload_streams.Validate(max_threads, std::max(4, max_threads / 4));
      !s.ok()) {
    return s;
  }
  return WatchSlots::Validate({options.map_query.max_watchers,
                               options.map_query.max_watchers_per_token,
                               options.map_query.watch_write_deadline_s});
}

// TLS from --tls-cert and --tls-key (both or neither), else insecure.
absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> Credentials(const ServerOptions& options) {
  if (options.tls_cert_file.empty() != options.tls_key_file.empty()) {
    return absl::InvalidArgumentError("--tls-cert and --tls-key must be given together");
  }
  if (options.tls_cert_file.empty()) return grpc::InsecureServerCredentials();
  auto cert = ReadFile(options.tls_cert_file, "TLS certificate");
  if (!cert.ok()) return cert.status();
  auto key = ReadFile(options.tls_key_file, "TLS private key");
  if (!key.ok()) return key.status();
  grpc::SslServerCredentialsOptions ssl;
  ssl.pem_key_cert_pairs.push_back({*key, *cert});
  return grpc::SslServerCredentials(ssl);
}

// Message sizes, keepalive and the port's exclusivity.
void ConfigureChannel(const ServerOptions& options, grpc::ServerBuilder* builder) {
  builder->SetMaxReceiveMessageSize(options.max_receive_message_bytes);
  builder->SetMaxSendMessageSize(options.max_send_message_bytes);
  // Notice dead robot links: ping idle connections every 60 s, drop them after 20 s of silence;
  // allow clients to ping every 10 s.
  builder->AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS, 60000);
  builder->AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, 20000);
  builder->AddChannelArgument(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
  builder->AddChannelArgument(GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS, 10000);
  builder->AddChannelArgument(GRPC_ARG_HTTP2_MAX_PING_STRIKES, 0);
  // A second server on the same port must fail, not share the port (gRPC's default is
  // SO_REUSEPORT).
  builder->AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
}

}  // namespace

absl::StatusOr<std::unique_ptr<MapServer>> MapServer::Start(const ServerOptions& options) {
  absl::StatusOr<std::unique_ptr<MapServer>> server = Create(options);
  if (!server.ok()) return server.status();
  if (absl::Status ready = (*server)->WaitUntilReady(); !ready.ok()) return ready;
  return server;
}

absl::StatusOr<std::unique_ptr<MapServer>> MapServer::Create(const ServerOptions& options) {
  std::unique_ptr<MapServer> server(new MapServer());
  server->options_ = options;

  // Address.
  const size_t colon = options.listen_address.rfind(':');
  int port = -1;
  if (colon == std::string::npos || colon == 0 ||
      !absl::SimpleAtoi(options.listen_address.substr(colon + 1), &port) || port < 0 ||
      port > 65535) {
    return absl::InvalidArgumentError(
        absl::StrCat("--listen: expected HOST:PORT, got '", options.listen_address, "'"));
  }
  server->host_ = options.listen_address.substr(0, colon);
  if (absl::Status s = ValidateLimits(options); !s.ok()) return s;
  const int max_threads = MaxThreads(options);

  // Auth.
  std::optional<std::vector<TokenEntry>> tokens;
  if (!options.tokens_file.empty()) {
    auto loaded = LoadTokensFile(options.tokens_file);
    if (!loaded.ok()) return loaded.status();
    tokens = std::move(*loaded);
  }
  server->authenticator_ = std::make_unique<Authenticator>(std::move(tokens));
  absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> credentials = Credentials(options);
  if (!credentials.ok()) return credentials.status();

  // Storage, graph worker, replay.
  if (!options.data_dir.empty() && !options.store.empty()) {
    return absl::InvalidArgumentError(
        "--data and --store: give one (--data DIR: SQLite; --store postgresql://...: PostgreSQL)");
  }
  auto store = SubmapStore::Open(options.data_dir, options.store);
  if (!store.ok()) return store.status();
  server->store_ = std::move(*store);
  server->worker_ = std::make_unique<GraphWorker>(options.map_builder, options.loop_closure,
                                                 server->store_.get());
  if (options.before_add_submap) server->worker_->SetBeforeAddForTesting(options.before_add_submap);
  server->publisher_ = std::make_unique<MapPublisher>(server->worker_.get(), options.map_tiles,
                                                      options.map_publisher);
  // Services.
  server->robot_service_ = std::make_unique<RobotServiceImpl>(
      server->store_.get(), server->worker_.get(), server->authenticator_.get(),
      options.submap_limits, options.upload_streams, &server->gate_);
  server->map_service_ = std::make_unique<MapServiceImpl>(
      server->store_.get(), server->worker_.get(), server->authenticator_.get(),
      options.map_query, &server->gate_, server->publisher_.get());
  server->map_service_->SetRobotActivity(
      [robots = server->robot_service_.get()] { return robots->Activity(); });
  server->exploration_service_ = std::make_unique<ExplorationServiceImpl>(
      ExplorationSources::Of(server->store_.get(), server->worker_.get(),
                             server->map_service_.get()),
      server->authenticator_.get(), options.exploration, &server->gate_);
  server->gate_.set_restoring(server->store_->submap_count());
  if (!options.http_listen.empty()) {
    WebServerOptions web = options.web;
    web.listen_address = options.http_listen;
    web.tls_cert_file = options.tls_cert_file;
    web.tls_key_file = options.tls_key_file;
    WebSources sources;
    sources.authenticator = server->authenticator_.get();
    sources.gate = &server->gate_;
    sources.maps = server->map_service_.get();
    sources.publisher = server->publisher_.get();
    sources.worker = server->worker_.get();
    sources.live.store = server->store_.get();
    sources.live.activity = [robots = server->robot_service_.get()] { return robots->Activity(); };
    sources.live.queued = [worker = server->worker_.get()] { return worker->QueuedByRobot(); };
    absl::StatusOr<std::unique_ptr<WebServer>> started = WebServer::Start(web, sources);
    if (!started.ok()) {
      server->publisher_->Stop();
      server->worker_->Shutdown();
      return started.status();
    }
    server->web_ = std::move(*started);
  }

  grpc::EnableDefaultHealthCheckService(true);
  grpc::ServerBuilder builder;
  int selected_port = 0;
  builder.AddListeningPort(options.listen_address, *credentials, &selected_port);
  grpc::ResourceQuota quota("adit-server");
  quota.SetMaxThreads(max_threads);
  builder.SetResourceQuota(quota);
  ConfigureChannel(options, &builder);
  builder.RegisterService(server->robot_service_.get());
  builder.RegisterService(server->map_service_.get());
  builder.RegisterService(server->exploration_service_.get());
  // Read-budget leases that last until their call's answer is sent (server/call_leases.h).
  std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>> interceptors;
  interceptors.push_back(server->map_service_->call_leases().Factory());
  builder.experimental().SetInterceptorCreators(std::move(interceptors));
  server->server_ = builder.BuildAndStart();
  if (!server->server_ || selected_port == 0) {
    if (server->web_) server->web_->Stop();
    server->publisher_->Stop();
    server->worker_->Shutdown();
    return absl::UnavailableError(
        absl::StrCat("--listen: cannot listen on ", options.listen_address,
                     " (address in use or not local?)"));
  }
  server->port_ = selected_port;
  // gRPC's default health service starts SERVING: NOT_SERVING until the restore is done.
  if (auto* health = server->server_->GetHealthCheckService()) {
    health->SetServingStatus(false);
  }
  if (options.announce && server->store_->submap_count() > 0) {
    std::cout << "adit-server: accepting connections on " << server->address()
              << " (health NOT_SERVING) while restoring " << server->store_->submap_count()
              << " submaps from " << server->store_->path() << std::endl;
  }
  if (options.announce && server->web_) {  // it listens already
    std::cout << "adit-server: web page on " << server->web_->url();
    if (server->store_->submap_count() > 0) {
      std::cout << " (its data routes answer 503 until the restore is done)";
    }
    std::cout << std::endl;
  }
  MapServer* s = server.get();
  server->restore_thread_ = std::thread([s] { s->Restore(); });
  return server;
}

void MapServer::Restore() {
  if (options_.before_restore) options_.before_restore();
  absl::Status status;
  auto replayed =
      Replay(*store_, worker_.get(), options_.submap_limits, options_.salvage, &stopping_);
  if (!replayed.ok()) {
    status = replayed.status();
  } else {
    replayed_ = replayed->replayed;
    skipped_ = replayed->skipped;
    quarantined_ = static_cast<int64_t>(replayed->quarantined.size());
    // Serve once the graph holds what it had decided: a client that sees SERVING sees the
    // restored map. The submaps it had not decided yet (a backlog when it stopped) are searched
    // behind the batch while serving: their searches would keep the server closed for as long
    // as the backlog takes (minutes for thousands of submaps). They show in submaps_queued.
    worker_->WaitUntilRestored();
  }
  {
    absl::MutexLock lock(&shutdown_mutex_);
    if (status.ok() && shut_down_) status = absl::CancelledError("shut down while restoring");
    if (status.ok()) {
      gate_.Open();
      if (auto* health = server_->GetHealthCheckService()) health->SetServingStatus(true);
    }
  }
  if (status.ok() && options_.announce) {
    if (!authenticator_->has_tokens()) {
      std::cout << "adit-server: no tokens file: accepting loopback clients only\n";
    }
    if (replayed_ > 0 || skipped_ > 0 || quarantined_ > 0) {
      const GraphWorkerStats stats = worker_->stats();
      std::cout << "adit-server: restored " << replayed_ << " submaps of "
                << store_->Robots().size() << " robots (" << stats.restored
                << " with their stored decisions in " << stats.restore_seconds << " s";
      if (replayed_ > stats.restored) {
        std::cout << ", " << replayed_ - stats.restored << " queued for the search while serving";
      }
      std::cout << ")";
      if (stats.failed > 0) std::cout << " (" << stats.failed << " refused by the map builder)";
      if (skipped_ > 0) std::cout << " (" << skipped_ << " skipped: beyond the coordinate bounds)";
      if (quarantined_ > 0) std::cout << " (" << quarantined_ << " quarantined: damaged)";
      std::cout << "\n";
    }
    std::cout << "adit-server listening on " << address() << std::endl;
  }
  absl::MutexLock lock(&ready_mutex_);
  ready_ = status;
  ready_changed_.SignalAll();
}

absl::Status MapServer::WaitUntilReady() {
  absl::MutexLock lock(&ready_mutex_);
  while (!ready_.has_value()) ready_changed_.Wait(&ready_mutex_);
  return *ready_;
}

MapServer::~MapServer() {
  Shutdown();
  if (restore_thread_.joinable()) restore_thread_.join();
  Wait();
}

std::string MapServer::address() const { return absl::StrCat(host_, ":", port_); }

void MapServer::Shutdown() {
  stopping_.store(true);  // ends a replay in progress
  absl::MutexLock lock(&shutdown_mutex_);
  if (shut_down_) return;
  shut_down_ = true;
  if (server_) {
    if (auto* health = server_->GetHealthCheckService()) health->SetServingStatus(false);
    server_->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(1));
  }
  if (web_) web_->Stop();  // before the publisher: long-polls wait on it
  if (publisher_) publisher_->Stop();
  if (worker_) worker_->Shutdown();
}

void MapServer::Wait() {
  if (server_) server_->Wait();
}

void MapServer::WaitUntilIdle() { worker_->WaitUntilIdle(); }

std::shared_ptr<const backend::MapSnapshot> MapServer::snapshot() const {
  return worker_->snapshot();
}

}  // namespace adit::server
