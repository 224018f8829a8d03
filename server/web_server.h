// The operator's web page and its HTTP API (`adit-server --http-listen HOST:PORT`), served by an
// event-driven HTTP/1.1 front end on Boost.Beast beside the gRPC services and reading the same
// products (docs/design.md "Tiled products"):
//   GET /, /app.js, /style.css   the live view (server/web/, embedded at build time); it holds
//                                no data and is served to anyone
//   GET /map.png[?region=x0,y0,x1,y1][&robot=NAME][&resolution=M]
//                                the current map as PNG: MapServiceImpl::BuildMap, i.e. GetMap's
//                                cache, read budget and validation (headers X-Adit-Version,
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
// Limits (docs/operations.md "HTTP front end"), all enforced before auth and routing: the total
// and per-IP connections (beyond: closed at once, after a 503 on plain HTTP), the header's bytes
// and field count (431), the target's length (414), any body (413), methods other than GET and
// HEAD (405, unknown ones 501), HTTP versions other than 1.0/1.1 (505), a deadline from a
// request's first byte to its end (request_timeout_s) and an idle timeout between requests.
// One I/O thread serves every socket (a slow or idle connection holds no thread); /map.png and
// the /api/watch answers are built on `threads` worker threads; a waiting long-poll holds only
// its connection, `max_long_polls` of them at once (beyond: 503 with Retry-After). Pipelined
// requests are answered one after the other, in order.
// Thread-safety: Start and Stop from one owner thread; Stop is idempotent, answers waiting
// long-polls (503) within ~250 ms and waits for the answers being built.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "server/live_map.h"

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
  int threads = 4;             // worker threads building /map.png and /api/watch answers, >= 1
  int max_long_polls = 64;     // /api/watch waiting at once, in [1, max_connections]
  double long_poll_s = 20.0;   // how long /api/watch waits for a newer version
  int default_trajectory_tail = 200;
  // The front end's limits (checked by Start; docs/operations.md "HTTP front end").
  int max_connections = 512;          // open at once, all peers
  int max_connections_per_ip = 128;   // open at once from one address
  int max_header_bytes = 16 << 10;    // request line and header fields
  int max_header_fields = 64;
  int max_target_bytes = 4096;        // the request target (path and query)
  int max_body_bytes = 1024;          // no route takes a body
  double request_timeout_s = 10.0;    // a request's first byte to its end (and a TLS handshake)
  double idle_timeout_s = 5.0;        // waiting for a request's first byte (keep-alive too)
  double write_timeout_s = 30.0;      // sending one response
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
  int long_polls() const;  // waiting now (tests)
  int connections() const;  // open now (tests)
  void Stop();

  class Impl;  // server/web_server.cc

 private:
  WebServer() = default;

  std::unique_ptr<Impl> impl_;
  std::string host_;
  int port_ = 0;
  bool tls_ = false;
};

}  // namespace adit::server
