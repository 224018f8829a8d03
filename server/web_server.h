// The operator's web page and its HTTP API (`adit-server --http-listen HOST:PORT`), served by
// Debian's cpp-httplib beside the gRPC services and reading the same products (docs/design.md
// "Tiled products"):
//   GET /, /app.js, /style.css   the live view (server/web/, embedded at build time); it holds
//                                no data and is served to anyone
//   GET /map.png[?region=x0,y0,x1,y1][&robot=NAME][&resolution=M]
//                                the current map as PNG: MapServiceImpl::BuildMap, i.e. GetMap's
//                                cache, cell budget and validation (headers X-Adit-Version,
//                                X-Adit-Component, X-Adit-Resolution-M, X-Adit-Origin-M "x,y"); 204
//                                while the map is empty
//   GET /api/watch?since=V[&component=NAME][&robot=NAME][&tail=N]
//                                long-poll: answers as soon as the live view (MapPublisher) shows a
//                                version > V, else after `long_poll_s` with what it shows; the body
//                                is the WatchMapUpdate (server/live_map.h) as protobuf JSON with the
//                                proto's field names (64-bit integers as strings, tiles' bytes as
//                                base64). V = 0, or a `component` other than the one now shown:
//                                every tile (full = true).
// Auth is the gRPC side's (server/auth.h), for every route but the page: `Authorization: Bearer
// TOKEN` of an operator or admin; robot tokens 403; missing or unknown token 401 with
// `WWW-Authenticate: Bearer`. Without a tokens file the listener must be on a loopback address
// (Start refuses others naming --http-listen) and non-loopback peers get 403. While the server
// restores, the data routes answer 503. With a TLS certificate and key it serves HTTPS only.
// Each connection holds one of `threads` worker threads; long-polls may hold at most
// `max_long_polls` of them (beyond: 503 with Retry-After), so the page and /map.png stay served.
// Thread-safety: handlers run on the worker threads; Start and Stop from one owner thread; Stop
// is idempotent and ends waiting long-polls within ~250 ms.
#pragma once

#include <atomic>
#include <memory>
#include <string>
#include <thread>

#include "absl/status/statusor.h"
#include "server/live_map.h"

namespace httplib {
class Server;
}

namespace adit::server {

class Authenticator;
class GraphWorker;
class MapPublisher;
class MapServiceImpl;
class ServingGate;

struct WebServerOptions {
  std::string listen_address;  // HOST:PORT; port 0 picks a free port
  std::string tls_cert_file;   // PEM; both or neither: HTTPS
  std::string tls_key_file;
  int threads = 16;            // worker threads (at least 4)
  int max_long_polls = 8;      // /api/watch waiting at once, in [1, threads - 2]
  double long_poll_s = 20.0;   // how long /api/watch waits for a newer version
  int default_trajectory_tail = 200;
};

// What the handlers read; every pointer must outlive the WebServer (MapServer owns them all).
struct WebSources {
  const Authenticator* authenticator = nullptr;
  const ServingGate* gate = nullptr;  // may be null: always open
  MapServiceImpl* maps = nullptr;
  MapPublisher* publisher = nullptr;
  GraphWorker* worker = nullptr;
  LiveMapSources live;                // the store and the robots' activity
};

class WebServer {
 public:
  // Binds and serves on a thread of its own. Errors name --http-listen (bad address, not loopback
  // without tokens, cannot bind) or the TLS files.
  static absl::StatusOr<std::unique_ptr<WebServer>> Start(const WebServerOptions& options,
                                                          const WebSources& sources);
  ~WebServer();  // Stop()
  WebServer(const WebServer&) = delete;
  WebServer& operator=(const WebServer&) = delete;

  int port() const { return port_; }
  bool tls() const { return tls_; }
  std::string url() const;  // http(s)://HOST:PORT/
  int long_polls() const { return long_polls_.load(); }  // waiting now (tests)
  void Stop();

 private:
  WebServer() = default;
  void Route();

  WebServerOptions options_;
  WebSources sources_;
  std::unique_ptr<httplib::Server> http_;
  std::string host_;
  int port_ = 0;
  bool tls_ = false;
  std::atomic<int> long_polls_{0};
  std::atomic<bool> stopping_{false};
  std::thread thread_;
};

}  // namespace adit::server
