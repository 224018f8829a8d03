#include "server/web_server.h"

#include <arpa/inet.h>
#include <sys/socket.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <optional>
#include <string_view>
#include <vector>

#include <httplib.h>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "adit_web_assets.h"  // generated from server/web/ (cmake/embed_files.cmake)
#include "backend/global_map.h"
#include "server/auth.h"
#include "server/graph_worker.h"
#include "server/map_publisher.h"
#include "server/map_service.h"
#include "server/serving_gate.h"
#include "server/submap_store.h"
#include "server/watch_body.h"

namespace adit::server {
namespace {

using Clock = std::chrono::steady_clock;

std::string_view Asset(const unsigned char* bytes, size_t size) {
  return std::string_view(reinterpret_cast<const char*>(bytes), size);
}

// HOST:PORT -> (host without brackets, port).
absl::StatusOr<std::pair<std::string, int>> SplitHostPort(const std::string& address) {
  const size_t colon = address.rfind(':');
  int port = -1;
  if (colon == std::string::npos || colon == 0 ||
      !absl::SimpleAtoi(address.substr(colon + 1), &port) || port < 0 || port > 65535) {
    return absl::InvalidArgumentError(
        absl::StrCat("--http-listen: expected HOST:PORT, got '", address, "'"));
  }
  std::string host = address.substr(0, colon);
  if (host.size() >= 2 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);
  }
  return std::make_pair(host, port);
}

bool IsLoopbackHost(const std::string& host) {
  if (host == "localhost") return true;
  in_addr v4{};
  if (inet_pton(AF_INET, host.c_str(), &v4) == 1) return (ntohl(v4.s_addr) >> 24) == 127;
  in6_addr v6{};
  if (inet_pton(AF_INET6, host.c_str(), &v6) == 1) return IN6_IS_ADDR_LOOPBACK(&v6);
  return false;
}

// The peer in gRPC's form, which Authenticator understands.
std::string PeerString(const httplib::Request& request) {
  const std::string& a = request.remote_addr;
  return a.find(':') != std::string::npos
             ? absl::StrCat("ipv6:[", a, "]:", request.remote_port)
             : absl::StrCat("ipv4:", a, ":", request.remote_port);
}

int HttpStatus(absl::StatusCode code) {
  switch (code) {
    case absl::StatusCode::kInvalidArgument:
    case absl::StatusCode::kOutOfRange:
      return 400;
    case absl::StatusCode::kUnauthenticated:
      return 401;
    case absl::StatusCode::kPermissionDenied:
      return 403;
    case absl::StatusCode::kNotFound:
      return 404;
    case absl::StatusCode::kFailedPrecondition:
      return 409;
    case absl::StatusCode::kResourceExhausted:
    case absl::StatusCode::kUnavailable:
      return 503;
    case absl::StatusCode::kUnimplemented:
      return 501;
    case absl::StatusCode::kDeadlineExceeded:
      return 504;
    default:
      return 500;
  }
}

void Fail(httplib::Response& response, const absl::Status& status) {
  response.status = HttpStatus(status.code());
  if (response.status == 401) response.set_header("WWW-Authenticate", "Bearer realm=\"adit\"");
  if (response.status == 503) response.set_header("Retry-After", "1");
  response.set_header("Cache-Control", "no-store");
  response.set_content(absl::StrCat(status.message(), "\n"), "text/plain; charset=utf-8");
}

// A query parameter, if present.
std::optional<std::string> Param(const httplib::Request& request, const char* name) {
  if (!request.has_param(name)) return std::nullopt;
  return request.get_param_value(name);
}

absl::Status BadParam(const char* name, const std::string& what) {
  return absl::InvalidArgumentError(absl::StrCat(name, ": ", what));
}

// region=x0,y0,x1,y1 (metres, map frame).
absl::Status ParseRegion(const std::string& text, adit::v1::GetMapRequest* request) {
  const std::vector<std::string> parts = absl::StrSplit(text, ',');
  double v[4];
  bool ok = parts.size() == 4;
  for (size_t i = 0; ok && i < 4; ++i) ok = absl::SimpleAtod(parts[i], &v[i]) && std::isfinite(v[i]);
  if (!ok) {
    return BadParam("region", absl::StrCat("expected x0,y0,x1,y1 (four finite numbers, metres), got '",
                                           text, "'"));
  }
  if (!(v[2] > v[0]) || !(v[3] > v[1])) {
    return BadParam("region", absl::StrCat("x1 must exceed x0 and y1 must exceed y0, got '", text, "'"));
  }
  request->set_has_region(true);
  request->set_region_min_x_m(v[0]);
  request->set_region_min_y_m(v[1]);
  request->set_region_max_x_m(v[2]);
  request->set_region_max_y_m(v[3]);
  return absl::OkStatus();
}

// Operators and admins (or any loopback client without a tokens file), once restored.
absl::Status AuthorizeViewer(const WebSources& sources, const httplib::Request& request) {
  std::optional<std::string> authorization;
  if (request.has_header("Authorization")) {
    authorization = request.get_header_value("Authorization");
  }
  absl::StatusOr<Principal> principal =
      sources.authenticator->Authenticate(authorization, PeerString(request));
  if (!principal.ok()) return principal.status();
  if (principal->role == Role::kRobot) {
    return absl::PermissionDeniedError(
        "a robot token may not read the live view: use an operator or admin token");
  }
  return sources.gate != nullptr ? sources.gate->Check() : absl::OkStatus();
}

// GET path: an embedded asset of the page.
void ServeAsset(httplib::Server& http, const char* path, std::string_view body, const char* type) {
  http.Get(path, [body, type](const httplib::Request&, httplib::Response& response) {
    response.set_header("Cache-Control", "no-cache");
    response.set_header("X-Content-Type-Options", "nosniff");
    response.set_header("Content-Security-Policy",
                        "default-src 'self'; img-src 'self' blob: data:; style-src 'self'; "
                        "script-src 'self'; connect-src 'self'; frame-ancestors 'none'");
    response.set_content(body.data(), body.size(), type);
  });
}

// GET /map.png.
void ServeMapPng(const WebSources& sources, const httplib::Request& request,
                 httplib::Response& response) {
  if (absl::Status s = AuthorizeViewer(sources, request); !s.ok()) return Fail(response, s);
  adit::v1::GetMapRequest query;
  query.set_format(adit::v1::MAP_FORMAT_PNG);
  if (auto region = Param(request, "region")) {
    if (absl::Status s = ParseRegion(*region, &query); !s.ok()) return Fail(response, s);
  }
  if (auto robot = Param(request, "robot")) query.set_robot(*robot);
  if (auto resolution = Param(request, "resolution")) {
    double r = 0;
    if (!absl::SimpleAtod(*resolution, &r) || !std::isfinite(r) || r <= 0) {
      return Fail(response, BadParam("resolution", absl::StrCat("expected metres per cell > 0, got '",
                                                                *resolution, "'")));
    }
    query.set_resolution_m(r);
  }
  absl::StatusOr<std::shared_ptr<const adit::v1::GetMapResponse>> map =
      sources.maps->BuildMap(query);
  if (!map.ok()) {
    // BuildMap names its request's fields; the URL's are region, robot and resolution.
    absl::Status s = map.status();
    const std::string message(s.message());
    if (message.rfind("region_", 0) == 0) s = absl::Status(s.code(), absl::StrCat("region: ", message));
    if (message.rfind("resolution_m", 0) == 0) {
      s = absl::Status(s.code(), absl::StrCat("resolution: ", message));
    }
    return Fail(response, s);
  }
  const adit::v1::GetMapResponse& m = **map;
  response.set_header("Cache-Control", "no-store");
  response.set_header("X-Adit-Version", std::to_string(m.version()));
  response.set_header("X-Adit-Component", m.component());
  response.set_header("X-Adit-Resolution-M", absl::StrCat(m.geometry().resolution_m()));
  response.set_header("X-Adit-Origin-M",
                      absl::StrCat(m.geometry().origin_x_m(), ",", m.geometry().origin_y_m()));
  if (m.image().empty()) {
    response.status = 204;  // no submaps yet: no image
    return;
  }
  response.set_content(m.image(), "image/png");
}

// /api/watch's since, tail and robot parameters.
absl::Status ParseWatch(const httplib::Request& request, const SubmapStore& store,
                        WatchOptions* watch) {
  if (auto since = Param(request, "since")) {
    if (!absl::SimpleAtoi(*since, &watch->since_version)) {
      return BadParam("since", absl::StrCat("expected a version (an unsigned integer), got '",
                                            *since, "'"));
    }
  }
  if (auto tail = Param(request, "tail")) {
    if (!absl::SimpleAtoi(*tail, &watch->trajectory_tail) || watch->trajectory_tail < 1 ||
        watch->trajectory_tail > 100000) {
      return BadParam("tail", absl::StrCat("expected poses per robot in [1, 100000], got '",
                                           *tail, "'"));
    }
  }
  if (auto robot = Param(request, "robot"); robot && !robot->empty()) {
    watch->robot = store.FindRobot(*robot);
    if (!watch->robot) {
      return absl::NotFoundError(absl::StrCat("robot: unknown robot '", *robot, "'"));
    }
  }
  return absl::OkStatus();
}

// The live view at version `wanted` or newer, waiting until `end` (or Stop()) at most.
std::shared_ptr<const MapView> WaitForView(MapPublisher& publisher, uint64_t wanted,
                                           Clock::time_point end,
                                           const std::atomic<bool>& stopping) {
  const auto slice = std::chrono::milliseconds(250);  // Stop() is noticed within one
  std::shared_ptr<const MapView> view =
      publisher.WaitNewer(wanted == 0 ? 0 : wanted - 1, std::min(end, Clock::now() + slice));
  while (view->version() < wanted && !stopping.load() && Clock::now() < end) {
    view = publisher.WaitNewer(wanted - 1, std::min(end, Clock::now() + slice));
  }
  return view;
}

// GET /api/watch: the long-poll.
void ServeWatch(const WebSources& sources, const WebServerOptions& options,
                std::atomic<int>* long_polls, const std::atomic<bool>* stopping,
                const httplib::Request& request, httplib::Response& response) {
  if (absl::Status s = AuthorizeViewer(sources, request); !s.ok()) return Fail(response, s);
  WatchOptions watch;
  watch.trajectory_tail = options.default_trajectory_tail;
  if (absl::Status s = ParseWatch(request, *sources.live.store, &watch); !s.ok()) {
    return Fail(response, s);
  }
  const std::optional<std::string> held_component = Param(request, "component");
  // Admission: a long-poll holds a worker thread.
  struct Slot {
    std::atomic<int>* count;
    ~Slot() { count->fetch_sub(1); }
  } slot{long_polls};
  if (long_polls->fetch_add(1) >= options.max_long_polls) {
    return Fail(response, absl::UnavailableError(absl::StrCat(
                              "/api/watch: ", options.max_long_polls,
                              " long-polls are waiting already (the server's limit); retry")));
  }
  // The name of the component the update would show.
  const auto shown = [&](const backend::MapSnapshot& snapshot) -> std::string {
    const int32_t component = watch.robot ? snapshot.ComponentOf(*watch.robot)
                                          : backend::LargestComponent(snapshot);
    if (component < 0) return "";
    std::optional<std::string> name = sources.live.store->RobotName(component);
    return name ? *name : std::to_string(component);
  };
  // A client that holds another component than the one shown gets every tile, at once.
  const std::shared_ptr<const backend::MapSnapshot> graph = sources.worker->snapshot();
  const uint64_t since = watch.since_version;
  bool other_component = since != 0 && held_component && shown(*graph) != *held_component;
  // Wanted: the graph's current version for a newcomer (the publisher may have been idle), a
  // version newer than the client's otherwise; nothing to wait for when the client holds a
  // version this server never had (it restarted): it gets every tile at once.
  const uint64_t current = graph->version;
  const uint64_t wanted =
      since == 0 || other_component ? current : (since > current ? 0 : since + 1);
  const auto end = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                      std::chrono::duration<double>(options.long_poll_s));
  std::shared_ptr<const MapView> view = WaitForView(*sources.publisher, wanted, end, *stopping);
  if (stopping->load()) return Fail(response, absl::UnavailableError("the server is shutting down"));
  if (since != 0 && held_component && shown(*view->snapshot) != *held_component) {
    other_component = true;  // (also when it changed while waiting)
  }
  if (other_component) watch.since_version = 0;
  WatchSession session(watch, sources.live);
  // The update as JSON under the read budget (server/watch_body.h); over it: 503 naming it.
  absl::StatusOr<WatchBody> body = BuildWatchBody(session, *view, sources.maps->read_budget());
  if (!body.ok()) return Fail(response, body.status());
  response.set_header("Cache-Control", "no-store");
  response.set_content(body->json, "application/json");
}

// 404s name the routes; an exception in a handler is a 500 naming it.
void HandleErrors(httplib::Server& http) {
  http.set_error_handler([](const httplib::Request& request, httplib::Response& response) {
    if (response.status == 404 && response.body.empty()) {
      response.set_content(absl::StrCat("no such page: ", request.path,
                                        " (try /, /map.png or /api/watch)\n"),
                           "text/plain; charset=utf-8");
    }
  });
  http.set_exception_handler(
      [](const httplib::Request&, httplib::Response& response, std::exception_ptr error) {
        std::string what = "unknown error";
        try {
          if (error) std::rethrow_exception(error);
        } catch (const std::exception& e) {
          what = e.what();
        } catch (...) {
        }
        Fail(response, absl::InternalError(absl::StrCat("internal error: ", what)));
      });
}

}  // namespace

absl::StatusOr<std::unique_ptr<WebServer>> WebServer::Start(const WebServerOptions& options,
                                                             const WebSources& sources) {
  absl::StatusOr<std::pair<std::string, int>> address = SplitHostPort(options.listen_address);
  if (!address.ok()) return address.status();
  if (options.threads < 4) {
    return absl::InvalidArgumentError(absl::StrCat("web threads: must be >= 4, got ", options.threads));
  }
  if (options.max_long_polls < 1 || options.max_long_polls > options.threads - 2) {
    return absl::InvalidArgumentError(absl::StrCat("web max_long_polls: must be in [1, threads - 2 = ",
                                                   options.threads - 2, "], got ",
                                                   options.max_long_polls));
  }
  if (!(options.long_poll_s > 0 && options.long_poll_s <= 600)) {
    return absl::InvalidArgumentError("web long_poll_s: must be in (0, 600]");
  }
  if (!sources.authenticator->has_tokens() && !IsLoopbackHost(address->first)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--http-listen: without --tokens the web page may listen on a loopback address only "
        "(127.0.0.1, ::1, localhost), got '", options.listen_address,
        "': give --tokens (operator or admin tokens view the page) or listen on loopback"));
  }
  std::unique_ptr<WebServer> server(new WebServer());
  server->options_ = options;
  server->sources_ = sources;
  server->host_ = address->first;
  if (options.tls_cert_file.empty() != options.tls_key_file.empty()) {
    return absl::InvalidArgumentError("--tls-cert and --tls-key must be given together");
  }
  if (!options.tls_cert_file.empty()) {
    auto ssl = std::make_unique<httplib::SSLServer>(options.tls_cert_file.c_str(),
                                                    options.tls_key_file.c_str());
    if (!ssl->is_valid()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "--http-listen: cannot serve HTTPS with --tls-cert ", options.tls_cert_file,
          " and --tls-key ", options.tls_key_file, " (unreadable, or not a PEM certificate and key)"));
    }
    server->http_ = std::move(ssl);
    server->tls_ = true;
  } else {
    server->http_ = std::make_unique<httplib::Server>();
  }
  httplib::Server& http = *server->http_;
  const int threads = options.threads;
  http.new_task_queue = [threads] { return new httplib::ThreadPool(size_t(threads)); };
  // SO_REUSEADDR only: a second server on the same port must fail (as the gRPC side).
  http.set_socket_options([](socket_t sock) {
    int yes = 1;
    setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof(yes));
  });
  http.set_read_timeout(10);
  http.set_write_timeout(10);
  http.set_keep_alive_timeout(5);
  http.set_payload_max_length(64 << 10);  // no route takes a body
  server->Route();
  const int port = address->second == 0 ? http.bind_to_any_port(server->host_)
                                        : (http.bind_to_port(server->host_, address->second)
                                               ? address->second
                                               : -1);
  if (port <= 0) {
    return absl::UnavailableError(absl::StrCat("--http-listen: cannot listen on ",
                                               options.listen_address,
                                               " (address in use or not local?)"));
  }
  server->port_ = port;
  server->thread_ = std::thread([&http] { http.listen_after_bind(); });
  // Stop() only works once the accept loop runs (httplib ignores a stop before it).
  while (!http.is_running()) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  return server;
}

WebServer::~WebServer() { Stop(); }

std::string WebServer::url() const {
  const std::string host = host_.find(':') != std::string::npos ? absl::StrCat("[", host_, "]") : host_;
  return absl::StrCat(tls_ ? "https://" : "http://", host, ":", port_, "/");
}

void WebServer::Stop() {
  stopping_.store(true);  // long-polls end within one wait slice
  if (thread_.joinable()) {
    http_->stop();
    thread_.join();
  }
}

void WebServer::Route() {
  httplib::Server& http = *http_;
  ServeAsset(http, "/", Asset(embedded::kIndexHtml, embedded::kIndexHtml_size),
             "text/html; charset=utf-8");
  ServeAsset(http, "/app.js", Asset(embedded::kAppJs, embedded::kAppJs_size),
             "text/javascript; charset=utf-8");
  ServeAsset(http, "/style.css", Asset(embedded::kStyleCss, embedded::kStyleCss_size),
             "text/css; charset=utf-8");
  const WebSources sources = sources_;
  http.Get("/map.png", [sources](const httplib::Request& request, httplib::Response& response) {
    ServeMapPng(sources, request, response);
  });
  const WebServerOptions options = options_;
  std::atomic<int>* long_polls = &long_polls_;
  const std::atomic<bool>* stopping = &stopping_;
  http.Get("/api/watch", [sources, options, long_polls, stopping](const httplib::Request& request,
                                                                  httplib::Response& response) {
    ServeWatch(sources, options, long_polls, stopping, request, response);
  });
  HandleErrors(http);
}

}  // namespace adit::server
