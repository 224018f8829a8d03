#include "server/web_server.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <functional>
#include <iostream>
#include <list>
#include <optional>
#include <string_view>
#include <thread>
#include <utility>
#include <vector>

#include <boost/asio/executor_work_guard.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/ssl.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/thread_pool.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/ssl.hpp>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/synchronization/mutex.h"
#include "absl/synchronization/notification.h"
#include "adit_web_assets.h"  // generated from server/web/ (cmake/embed_files.cmake)
#include "backend/global_map.h"
#include "server/auth.h"
#include "server/graph_worker.h"
#include "server/map_publisher.h"
#include "server/map_service.h"
#include "server/proto_json.h"
#include "server/serving_gate.h"
#include "server/submap_store.h"
#include "server/watch_body.h"

namespace adit::server {
namespace {

namespace net = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
using tcp = net::ip::tcp;
using Clock = std::chrono::steady_clock;
using Response = http::response<http::string_body>;

Clock::duration Duration(double seconds) {
  return std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
}

// ---------------------------------------------------------------------------------------------
// Addresses.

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
  beast::error_code ec;
  const net::ip::address address = net::ip::make_address(host, ec);
  return !ec && address.is_loopback();
}

// A v4-mapped IPv6 address as IPv4 (one peer, one key in the per-IP table).
net::ip::address Unmapped(const net::ip::address& address) {
  if (address.is_v6() && address.to_v6().is_v4_mapped()) {
    return net::ip::make_address_v4(net::ip::v4_mapped, address.to_v6());
  }
  return address;
}

// The peer in gRPC's form, which Authenticator understands.
std::string PeerString(const tcp::endpoint& peer) {
  const net::ip::address address = Unmapped(peer.address());
  return address.is_v6() ? absl::StrCat("ipv6:[", address.to_string(), "]:", peer.port())
                         : absl::StrCat("ipv4:", address.to_string(), ":", peer.port());
}

// ---------------------------------------------------------------------------------------------
// Requests: parsed under the limits, keeping only what the routes read.

struct Request {
  http::verb method = http::verb::get;
  unsigned version = 11;  // 10 or 11
  std::string path;  // percent-decoded
  std::vector<std::pair<std::string, std::string>> params;  // the query's, decoded, in order
  std::optional<std::string> authorization;
  std::string peer;  // gRPC's form
};

int HexDigit(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

std::string PercentDecode(std::string_view text, bool plus_is_space) {
  std::string out;
  out.reserve(text.size());
  for (size_t i = 0; i < text.size(); ++i) {
    const int hi = i + 2 < text.size() ? HexDigit(text[i + 1]) : -1;
    const int lo = i + 2 < text.size() ? HexDigit(text[i + 2]) : -1;
    if (text[i] == '%' && hi >= 0 && lo >= 0) {
      out.push_back(char(hi * 16 + lo));
      i += 2;
    } else {
      out.push_back(plus_is_space && text[i] == '+' ? ' ' : text[i]);
    }
  }
  return out;
}

// target = path[?query].
void SplitTarget(std::string_view target, Request* request) {
  const size_t question = target.find('?');
  request->path = PercentDecode(target.substr(0, question), /*plus_is_space=*/false);
  if (question == std::string_view::npos) return;
  const std::string query(target.substr(question + 1));
  for (absl::string_view pair : absl::StrSplit(query, '&', absl::SkipEmpty())) {
    const size_t equals = pair.find('=');
    const std::string_view key(pair.data(), std::min(equals, pair.size()));
    request->params.emplace_back(
        PercentDecode(key, true),
        equals == absl::string_view::npos
            ? std::string()
            : PercentDecode(std::string_view(pair.data() + equals + 1, pair.size() - equals - 1),
                            true));
  }
}

// A query parameter (its first occurrence), if present.
std::optional<std::string> Param(const Request& request, const char* name) {
  for (const auto& [key, value] : request.params) {
    if (key == name) return value;
  }
  return std::nullopt;
}

constexpr char kVersions[] = "this server speaks HTTP/1.0 and HTTP/1.1 only";

// Beast's HTTP/1 parser with the front end's limits: it refuses, as soon as it sees them, a
// version other than 1.0/1.1 (505), a method other than GET/HEAD (405, unknown ones 501), a
// long target (414), too many fields (431); Beast itself bounds the header's bytes (431) and
// the body (413). Of the fields it keeps Authorization; the body (at most max_body_bytes) is
// dropped.
class RequestParser : public http::basic_parser<true> {
 public:
  explicit RequestParser(const WebServerOptions& options) : options_(options) {
    header_limit(std::uint32_t(options.max_header_bytes));
    body_limit(std::uint64_t(options.max_body_bytes));
  }

  int refusal() const { return refusal_; }  // the status of a refused request, 0 if none
  const std::string& refusal_reason() const { return refusal_reason_; }
  Request& request() { return request_; }

 private:
  void Refuse(int status, std::string reason, beast::error_code& ec) {
    refusal_ = status;
    refusal_reason_ = std::move(reason);
    ec = http::error::bad_method;  // any error: the read ends here
  }

  void on_request_impl(http::verb method, beast::string_view method_text,
                       beast::string_view target, int version, beast::error_code& ec) override {
    if (version != 10 && version != 11) {
      return Refuse(505, kVersions, ec);
    }
    if (method != http::verb::get && method != http::verb::head) {
      return Refuse(method == http::verb::unknown ? 501 : 405,
                    absl::StrCat("method ", std::string(method_text.data(), method_text.size()),
                                 ": only GET and HEAD are served"),
                    ec);
    }
    if (int(target.size()) > options_.max_target_bytes) {
      return Refuse(414, absl::StrCat("the request target exceeds ", options_.max_target_bytes,
                                      " bytes"),
                    ec);
    }
    request_.method = method;
    request_.version = unsigned(version);
    SplitTarget(std::string_view(target.data(), target.size()), &request_);
  }

  void on_field_impl(http::field name, beast::string_view, beast::string_view value,
                     beast::error_code& ec) override {
    if (++fields_ > options_.max_header_fields) {
      return Refuse(431, absl::StrCat("the request has more than ", options_.max_header_fields,
                                      " header fields"),
                    ec);
    }
    if (name == http::field::authorization) request_.authorization = std::string(value);
  }

  void on_response_impl(int, beast::string_view, int, beast::error_code&) override {}
  void on_header_impl(beast::error_code&) override {}
  void on_body_init_impl(const boost::optional<std::uint64_t>&, beast::error_code&) override {}
  std::size_t on_body_impl(beast::string_view body, beast::error_code&) override {
    return body.size();
  }
  void on_chunk_header_impl(std::uint64_t, beast::string_view, beast::error_code&) override {}
  std::size_t on_chunk_body_impl(std::uint64_t, beast::string_view body,
                                 beast::error_code&) override {
    return body.size();
  }
  void on_finish_impl(beast::error_code&) override {}

  const WebServerOptions& options_;
  Request request_;
  int fields_ = 0;
  int refusal_ = 0;
  std::string refusal_reason_;
};

// ---------------------------------------------------------------------------------------------
// Responses.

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

Response Text(int status, std::string body) {
  Response response(http::int_to_status(unsigned(status)), 11);
  response.set(http::field::content_type, "text/plain; charset=utf-8");
  response.set(http::field::cache_control, "no-store");
  response.body() = std::move(body);
  return response;
}

Response Fail(const absl::Status& status) {
  Response response = Text(HttpStatus(status.code()), absl::StrCat(status.message(), "\n"));
  if (response.result_int() == 401) {
    response.set(http::field::www_authenticate, "Bearer realm=\"adit\"");
  }
  if (response.result_int() == 503) response.set(http::field::retry_after, "1");
  return response;
}

// An embedded asset of the page.
Response Asset(const unsigned char* bytes, size_t size, const char* type) {
  Response response(http::status::ok, 11);
  response.set(http::field::content_type, type);
  response.set(http::field::cache_control, "no-cache");
  response.set("X-Content-Type-Options", "nosniff");
  response.set("Content-Security-Policy",
               "default-src 'self'; img-src 'self' blob: data:; style-src 'self'; "
               "script-src 'self'; connect-src 'self'; frame-ancestors 'none'");
  response.body().assign(reinterpret_cast<const char*>(bytes), size);
  return response;
}

// ---------------------------------------------------------------------------------------------
// The routes.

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
absl::Status AuthorizeViewer(const WebSources& sources, const Request& request) {
  absl::StatusOr<Principal> principal =
      sources.authenticator->Authenticate(request.authorization, request.peer);
  if (!principal.ok()) return principal.status();
  if (principal->role == Role::kRobot) {
    return absl::PermissionDeniedError(
        "a robot token may not read the live view: use an operator or admin token");
  }
  return sources.gate != nullptr ? sources.gate->Check() : absl::OkStatus();
}

// GET /map.png (on a worker thread: BuildMap may draw, and wait for the cell budget).
Response ServeMapPng(const WebSources& sources, const Request& request) {
  if (absl::Status s = AuthorizeViewer(sources, request); !s.ok()) return Fail(s);
  adit::v1::GetMapRequest query;
  query.set_format(adit::v1::MAP_FORMAT_PNG);
  if (auto region = Param(request, "region")) {
    if (absl::Status s = ParseRegion(*region, &query); !s.ok()) return Fail(s);
  }
  if (auto robot = Param(request, "robot")) query.set_robot(*robot);
  if (auto resolution = Param(request, "resolution")) {
    double r = 0;
    if (!absl::SimpleAtod(*resolution, &r) || !std::isfinite(r) || r <= 0) {
      return Fail(BadParam("resolution", absl::StrCat("expected metres per cell > 0, got '",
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
    return Fail(s);
  }
  const adit::v1::GetMapResponse& m = **map;
  Response response(m.image().empty() ? http::status::no_content : http::status::ok, 11);
  response.set(http::field::cache_control, "no-store");
  response.set("X-Adit-Version", std::to_string(m.version()));
  response.set("X-Adit-Component", m.component());
  response.set("X-Adit-Resolution-M", absl::StrCat(m.geometry().resolution_m()));
  response.set("X-Adit-Origin-M",
               absl::StrCat(m.geometry().origin_x_m(), ",", m.geometry().origin_y_m()));
  if (!m.image().empty()) {  // no submaps yet: no image
    response.set(http::field::content_type, "image/png");
    response.body() = m.image();
  }
  return response;
}

// /api/watch's since, tail and robot parameters.
absl::Status ParseWatch(const Request& request, const SubmapStore& store, WatchOptions* watch) {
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

// A long-poll, between its request and its answer.
struct WatchPlan {
  WatchOptions watch;
  std::optional<std::string> held_component;  // the client's `component`
  bool other_component = false;  // it holds another component than the one shown: every tile
  uint64_t wanted = 0;           // the view version that answers at once
  Clock::time_point end;         // else the answer comes then, with what is shown
};

// The name of the component an update of `watch` shows in `snapshot`.
std::string ShownComponent(const WebSources& sources, const WatchOptions& watch,
                           const backend::MapSnapshot& snapshot) {
  const int32_t component =
      watch.robot ? snapshot.ComponentOf(*watch.robot) : backend::LargestComponent(snapshot);
  if (component < 0) return "";
  std::optional<std::string> name = sources.live.store->RobotName(component);
  return name ? *name : std::to_string(component);
}

// GET /api/watch, up to the wait: auth, parameters, and what to wait for.
absl::StatusOr<WatchPlan> PlanWatch(const WebSources& sources, const WebServerOptions& options,
                                    const Request& request) {
  if (absl::Status s = AuthorizeViewer(sources, request); !s.ok()) return s;
  WatchPlan plan;
  plan.watch.trajectory_tail = options.default_trajectory_tail;
  if (absl::Status s = ParseWatch(request, *sources.live.store, &plan.watch); !s.ok()) return s;
  plan.held_component = Param(request, "component");
  // A client that holds another component than the one shown gets every tile, at once.
  const std::shared_ptr<const backend::MapSnapshot> graph = sources.worker->snapshot();
  const uint64_t since = plan.watch.since_version;
  plan.other_component = since != 0 && plan.held_component &&
                         ShownComponent(sources, plan.watch, *graph) != *plan.held_component;
  // Wanted: the graph's current version for a newcomer (the publisher may have been idle), a
  // version newer than the client's otherwise; nothing to wait for when the client holds a
  // version this server never had (it restarted): it gets every tile at once.
  const uint64_t current = graph->version;
  plan.wanted = since == 0 || plan.other_component ? current : (since > current ? 0 : since + 1);
  plan.end = Clock::now() + Duration(options.long_poll_s);
  return plan;
}

// The update from what the client holds to `view`, as JSON, with its lease of the read budget.
absl::StatusOr<WatchBody> BuildWatchUpdate(const WebSources& sources, WatchPlan plan,
                                           const MapView& view) {
  if (plan.watch.since_version != 0 && plan.held_component &&
      ShownComponent(sources, plan.watch, *view.snapshot) != *plan.held_component) {
    plan.other_component = true;  // (also when it changed while waiting)
  }
  if (plan.other_component) plan.watch.since_version = 0;
  WatchSession session(plan.watch, sources.live);
  // The update as JSON under the read budget (server/watch_body.h); over it: 503 naming it.
  return BuildWatchBody(session, view, sources.maps->read_budget());
}

// GET /api/watch, the answer (on a worker thread): `view` is what the wait ended with.
Response AnswerWatch(const WebSources& sources, const WatchPlan& plan, const MapView& view) {
  absl::StatusOr<WatchBody> json = BuildWatchUpdate(sources, plan, view);
  if (!json.ok()) return Fail(json.status());
  Response response(http::status::ok, 11);
  response.set(http::field::cache_control, "no-store");
  response.set(http::field::content_type, "application/json");
  response.body() = std::move(json->json);
  return response;
}

// GET /api/joins: every robot pair's join (GetGraph's joins, as proto JSON).
Response ServeJoins(const WebSources& sources, const Request& request) {
  if (absl::Status s = AuthorizeViewer(sources, request); !s.ok()) return Fail(s);
  Response response(http::status::ok, 11);
  response.set(http::field::cache_control, "no-store");
  response.set(http::field::content_type, "application/json");
  AppendProtoJson(sources.maps->Joins(), &response.body());
  return response;
}

// Runs `build` and turns an exception into a 500 naming it.
Response Guarded(const std::function<Response()>& build) {
  try {
    return build();
  } catch (const std::exception& e) {
    return Fail(absl::InternalError(absl::StrCat("internal error: ", e.what())));
  } catch (...) {
    return Fail(absl::InternalError("internal error: unknown error"));
  }
}

// ---------------------------------------------------------------------------------------------
// Waiting long-polls: one thread waits on the publisher for all of them.

class LongPollWaiter {
 public:
  // Called once, on the waiter's thread (or Add's): the view that ended the wait, or nullptr
  // when the server stops.
  using Done = std::function<void(std::shared_ptr<const MapView>)>;

  explicit LongPollWaiter(MapPublisher* publisher) : publisher_(publisher) {
    thread_ = std::thread([this] { Run(); });
  }
  ~LongPollWaiter() { Stop(); }

  // Answers at once when the latest view is at `wanted` already, else when one is, or at `end`.
  void Add(uint64_t wanted, Clock::time_point end, Done done) ABSL_LOCKS_EXCLUDED(mutex_) {
    publisher_->Touch();  // a waiter is a reader
    std::shared_ptr<const MapView> latest = publisher_->latest();
    if (latest->version() < wanted) {
      absl::MutexLock lock(&mutex_);
      if (!stop_) {
        waiting_.push_back({wanted, end, std::move(done)});
        return;
      }
      latest = nullptr;
    }
    done(std::move(latest));
  }

  // Ends every wait (Done(nullptr)) and the thread.
  void Stop() ABSL_LOCKS_EXCLUDED(mutex_) {
    {
      absl::MutexLock lock(&mutex_);
      stop_ = true;
    }
    if (thread_.joinable()) thread_.join();
  }

 private:
  struct Waiting {
    uint64_t wanted;
    Clock::time_point end;
    Done done;
  };

  void Run() ABSL_LOCKS_EXCLUDED(mutex_) {
    const auto slice = std::chrono::milliseconds(250);  // Stop() is noticed within one
    uint64_t seen = 0;
    while (true) {
      Clock::time_point until = Clock::now() + slice;
      {
        absl::MutexLock lock(&mutex_);
        const auto wake = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex_) {
          return stop_ || !waiting_.empty();
        };
        mutex_.AwaitWithTimeout(absl::Condition(&wake), absl::Milliseconds(250));
        if (stop_) break;
        if (waiting_.empty()) continue;
        for (const Waiting& w : waiting_) until = std::min(until, w.end);
      }
      std::shared_ptr<const MapView> view = publisher_->WaitNewer(seen, until);
      seen = view->version();
      std::vector<Done> ready;
      {
        absl::MutexLock lock(&mutex_);
        const Clock::time_point now = Clock::now();
        for (auto it = waiting_.begin(); it != waiting_.end();) {
          if (view->version() >= it->wanted || now >= it->end) {
            ready.push_back(std::move(it->done));
            it = waiting_.erase(it);
          } else {
            ++it;
          }
        }
      }
      for (Done& done : ready) done(view);
    }
    std::list<Waiting> left;
    {
      absl::MutexLock lock(&mutex_);
      left.swap(waiting_);
    }
    for (Waiting& w : left) w.done(nullptr);
  }

  MapPublisher* const publisher_;
  absl::Mutex mutex_;
  std::list<Waiting> waiting_ ABSL_GUARDED_BY(mutex_);
  bool stop_ ABSL_GUARDED_BY(mutex_) = false;
  std::thread thread_;
};

// ---------------------------------------------------------------------------------------------
// Connections: the total and per-IP caps.

class ConnectionTable {
 public:
  ConnectionTable(int max_total, int max_per_ip) : max_total_(max_total), max_per_ip_(max_per_ip) {}

  // False (nothing counted) when the total or the address's cap is reached.
  bool Open(const std::string& ip) ABSL_LOCKS_EXCLUDED(mutex_) {
    absl::MutexLock lock(&mutex_);
    int& mine = per_ip_[ip];
    if (total_ >= max_total_ || mine >= max_per_ip_) {
      if (mine == 0) per_ip_.erase(ip);
      return false;
    }
    ++mine;
    ++total_;
    return true;
  }
  void Close(const std::string& ip) ABSL_LOCKS_EXCLUDED(mutex_) {
    absl::MutexLock lock(&mutex_);
    auto it = per_ip_.find(ip);
    if (it != per_ip_.end() && --it->second == 0) per_ip_.erase(it);
    --total_;
  }
  int open() const ABSL_LOCKS_EXCLUDED(mutex_) {
    absl::MutexLock lock(&mutex_);
    return total_;
  }

 private:
  const int max_total_;
  const int max_per_ip_;
  mutable absl::Mutex mutex_;
  int total_ ABSL_GUARDED_BY(mutex_) = 0;
  absl::flat_hash_map<std::string, int> per_ip_ ABSL_GUARDED_BY(mutex_);
};

// Sent to a connection over the caps (plain HTTP only) before it is closed.
constexpr std::string_view kOverCap =
    "HTTP/1.1 503 Service Unavailable\r\nRetry-After: 1\r\nContent-Type: text/plain\r\n"
    "Content-Length: 43\r\nConnection: close\r\n\r\ntoo many connections (the server's limit)\r\n";

absl::Status CheckOptions(const WebServerOptions& o) {
  const auto range = [](const char* name, double value, double lo, double hi) {
    return value >= lo && value <= hi
               ? absl::OkStatus()
               : absl::InvalidArgumentError(absl::StrCat("web ", name, ": must be in [", lo, ", ",
                                                         hi, "], got ", value));
  };
  for (absl::Status s : {
           range("threads", o.threads, 1, 256),
           range("max_connections", o.max_connections, 1, 1 << 20),
           range("max_connections_per_ip", o.max_connections_per_ip, 1, o.max_connections),
           range("max_long_polls", o.max_long_polls, 1, o.max_connections),
           range("long_poll_s", o.long_poll_s, 0.01, 600),
           range("max_header_bytes", o.max_header_bytes, 1024, 1 << 20),
           range("max_header_fields", o.max_header_fields, 8, 10000),
           range("max_target_bytes", o.max_target_bytes, 64, 1 << 20),
           range("max_body_bytes", o.max_body_bytes, 0, 1 << 20),
           range("request_timeout_s", o.request_timeout_s, 0.01, 3600),
           range("idle_timeout_s", o.idle_timeout_s, 0.01, 3600),
           range("write_timeout_s", o.write_timeout_s, 0.01, 3600),
       }) {
    if (!s.ok()) return s;
  }
  return absl::OkStatus();
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// The server: an acceptor and the sessions on one I/O thread, answers built on the workers.

class WebServer::Impl {
 public:
  Impl(const WebServerOptions& options, const WebSources& sources)
      : options(options),
        sources(sources),
        table(options.max_connections, options.max_connections_per_ip),
        workers(size_t(options.threads)),
        waiter(sources.publisher),
        work(net::make_work_guard(io)),
        acceptor(io),
        retry(io) {}

  void Accept();
  void OnAccept(tcp::socket socket);
  // Admission of a long-poll (false: max_long_polls wait already); Leave when its wait ends.
  bool EnterLongPoll() {
    if (long_polls.fetch_add(1) < options.max_long_polls) return true;
    long_polls.fetch_sub(1);
    return false;
  }
  void LeaveLongPoll() { long_polls.fetch_sub(1); }
  void Stop();

  const WebServerOptions options;
  const WebSources sources;
  ConnectionTable table;
  std::atomic<int> long_polls{0};
  std::atomic<bool> stopping{false};
  std::optional<net::ssl::context> ssl;  // HTTPS when set
  net::thread_pool workers;
  LongPollWaiter waiter;
  // Destroyed first (the sessions it still holds count themselves out of `table`).
  net::io_context io;
  net::executor_work_guard<net::io_context::executor_type> work;
  tcp::acceptor acceptor;
  net::steady_timer retry;  // accept errors (no descriptors left): retried after a pause
  std::thread thread;
  bool stopped = false;
};

namespace {

// One connection: reads requests under the limits, answers them in order.
template <class Stream>
class Session : public std::enable_shared_from_this<Session<Stream>> {
 public:
  static constexpr bool kTls = !std::is_same_v<Stream, beast::tcp_stream>;

  Session(WebServer::Impl& server, Stream stream, std::string ip, std::string peer)
      : server_(server),
        stream_(std::move(stream)),
        ip_(std::move(ip)),
        peer_(std::move(peer)),
        buffer_(size_t(server.options.max_header_bytes) + 4096) {}
  ~Session() { server_.table.Close(ip_); }

  void Start() {
    if constexpr (kTls) {
      Lowest().expires_after(Duration(server_.options.request_timeout_s));
      stream_.async_handshake(net::ssl::stream_base::server,
                              [self = this->shared_from_this()](beast::error_code ec) {
                                if (ec) return self->Close();
                                self->WaitForRequest();
                              });
    } else {
      WaitForRequest();
    }
  }

  // From a worker: the answer to the request being served.
  void Send(Response response) {
    net::post(stream_.get_executor(),
              [self = this->shared_from_this(), r = std::move(response)]() mutable {
                self->Write(std::move(r));
              });
  }

 private:
  beast::tcp_stream& Lowest() { return beast::get_lowest_layer(stream_); }

  // Between requests: the idle timeout until the first byte.
  void WaitForRequest() {
    if (buffer_.size() > 0) return ReadRequest();  // pipelined
    Lowest().expires_after(Duration(server_.options.idle_timeout_s));
    stream_.async_read_some(buffer_.prepare(4096), [self = this->shared_from_this()](
                                                       beast::error_code ec, size_t n) {
      if (ec) return self->Close();
      self->buffer_.commit(n);
      self->ReadRequest();
    });
  }

  // From its first byte, a request has request_timeout_s to arrive whole.
  void ReadRequest() {
    parser_.emplace(server_.options);
    Lowest().expires_after(Duration(server_.options.request_timeout_s));
    http::async_read(stream_, buffer_, *parser_,
                     [self = this->shared_from_this()](beast::error_code ec, size_t) {
                       self->OnRead(ec);
                     });
  }

  void OnRead(beast::error_code ec) {
    const WebServerOptions& o = server_.options;
    if (!ec) return Dispatch();
    if (parser_->refusal() != 0) return Refuse(parser_->refusal(), parser_->refusal_reason());
    if (ec == http::error::header_limit || ec == http::error::buffer_overflow) {
      return Refuse(431, absl::StrCat("the request's header exceeds ", o.max_header_bytes, " bytes"));
    }
    if (ec == http::error::bad_version) return Refuse(505, kVersions);
    if (ec == http::error::body_limit) {
      return Refuse(413, absl::StrCat("a request body may have ", o.max_body_bytes,
                                      " bytes at most (no route takes one)"));
    }
    if (ec.category() == http::make_error_code(http::error::bad_method).category() &&
        ec != http::error::end_of_stream &&
        ec != http::error::partial_message) {
      return Refuse(400, absl::StrCat("malformed request: ", ec.message()));
    }
    Close();  // the peer closed, or the deadline passed (beast closed the socket)
  }

  void Refuse(int status, const std::string& reason) {
    close_after_ = true;
    Write(Text(status, reason + "\n"));
  }

  void Dispatch() {
    Request request = std::move(parser_->request());
    request.peer = peer_;
    keep_alive_ = parser_->keep_alive();
    version_ = request.version;
    head_ = request.method == http::verb::head;
    const std::string& path = request.path;
    if (path == "/") {
      return Write(Asset(embedded::kIndexHtml, embedded::kIndexHtml_size, "text/html; charset=utf-8"));
    }
    if (path == "/app.js") {
      return Write(Asset(embedded::kAppJs, embedded::kAppJs_size, "text/javascript; charset=utf-8"));
    }
    if (path == "/style.css") {
      return Write(Asset(embedded::kStyleCss, embedded::kStyleCss_size, "text/css; charset=utf-8"));
    }
    if (server_.stopping.load() && (path == "/map.png" || path == "/api/watch")) {
      return Write(Fail(absl::UnavailableError("the server is shutting down")));
    }
    if (path == "/map.png") {
      return net::post(server_.workers, [self = this->shared_from_this(), request] {
        self->Send(Guarded([&] { return ServeMapPng(self->server_.sources, request); }));
      });
    }
    if (path == "/api/watch") return Watch(request);
    if (path == "/api/joins") return Write(ServeJoins(server_.sources, request));
    Write(Fail(absl::NotFoundError(
        absl::StrCat("no such page: ", path, " (try /, /map.png, /api/watch or /api/joins)"))));
  }

  // The long-poll: planned here, waited for by the waiter, answered on a worker.
  void Watch(const Request& request) {
    absl::StatusOr<WatchPlan> plan = PlanWatch(server_.sources, server_.options, request);
    if (!plan.ok()) return Write(Fail(plan.status()));
    if (!server_.EnterLongPoll()) {
      return Write(Fail(absl::UnavailableError(absl::StrCat(
          "/api/watch: ", server_.options.max_long_polls,
          " long-polls are waiting already (the server's limit); retry"))));
    }
    const uint64_t wanted = plan->wanted;
    const Clock::time_point end = plan->end;
    server_.waiter.Add(wanted, end, [self = this->shared_from_this(), plan = std::move(*plan)](
                                        std::shared_ptr<const MapView> view) {
      self->server_.LeaveLongPoll();
      if (view == nullptr) {
        return self->Send(Fail(absl::UnavailableError("the server is shutting down")));
      }
      net::post(self->server_.workers, [self, plan, view] {
        self->Send(Guarded([&] { return AnswerWatch(self->server_.sources, plan, *view); }));
      });
    });
  }

  void Write(Response response) {
    response.version(version_);
    response.keep_alive(keep_alive_ && !close_after_ && !server_.stopping.load());
    response.prepare_payload();
    if (head_) response.body().clear();  // (Content-Length stays the GET's)
    response_ = std::make_unique<Response>(std::move(response));
    Lowest().expires_after(Duration(server_.options.write_timeout_s));
    http::async_write(stream_, *response_, [self = this->shared_from_this()](
                                               beast::error_code ec, size_t) {
      const bool keep_alive = self->response_->keep_alive();
      self->response_.reset();
      if (ec) return self->Close();
      if (!keep_alive) return self->Shutdown();
      self->WaitForRequest();
    });
  }

  // A graceful close: what the peer still sends is read (and dropped) for a second, so that
  // the answer is not lost to a reset.
  void Shutdown() {
    Lowest().expires_after(std::chrono::seconds(1));
    if constexpr (kTls) {
      stream_.async_shutdown([self = this->shared_from_this()](beast::error_code) { self->Close(); });
    } else {
      beast::error_code ignored;
      Lowest().socket().shutdown(tcp::socket::shutdown_send, ignored);
      Drain();
    }
  }
  void Drain() {
    Lowest().async_read_some(net::buffer(drain_), [self = this->shared_from_this()](
                                                      beast::error_code ec, size_t) {
      if (ec) return self->Close();
      self->Drain();
    });
  }

  void Close() {
    beast::error_code ignored;
    Lowest().socket().close(ignored);
  }

  WebServer::Impl& server_;
  Stream stream_;
  const std::string ip_;
  const std::string peer_;
  beast::flat_buffer buffer_;  // at most the header's limit and a little
  std::optional<RequestParser> parser_;
  std::unique_ptr<Response> response_;  // while it is written
  bool keep_alive_ = false;
  bool close_after_ = false;
  bool head_ = false;
  unsigned version_ = 11;
  char drain_[4096];
};

}  // namespace

void WebServer::Impl::Accept() {
  acceptor.async_accept(io, [this](beast::error_code ec, tcp::socket socket) {
    if (!acceptor.is_open()) return;  // stopped
    if (ec) {
      retry.expires_after(std::chrono::milliseconds(100));
      retry.async_wait([this](beast::error_code) { Accept(); });
      return;
    }
    OnAccept(std::move(socket));
    Accept();
  });
}

void WebServer::Impl::OnAccept(tcp::socket socket) {
  beast::error_code ec;
  const tcp::endpoint peer = socket.remote_endpoint(ec);
  if (ec) return;
  const std::string ip = Unmapped(peer.address()).to_string();
  if (stopping.load() || !table.Open(ip)) {
    if (!ssl) {  // best effort, never blocking
      socket.non_blocking(true, ec);
      socket.write_some(net::buffer(kOverCap.data(), kOverCap.size()), ec);
    }
    socket.close(ec);
    return;
  }
  socket.set_option(tcp::no_delay(true), ec);
  if (ssl) {
    std::make_shared<Session<beast::ssl_stream<beast::tcp_stream>>>(
        *this, beast::ssl_stream<beast::tcp_stream>(beast::tcp_stream(std::move(socket)), *ssl),
        ip, PeerString(peer))
        ->Start();
  } else {
    std::make_shared<Session<beast::tcp_stream>>(*this, beast::tcp_stream(std::move(socket)), ip,
                                                 PeerString(peer))
        ->Start();
  }
}

void WebServer::Impl::Stop() {
  if (stopped) return;
  stopped = true;
  stopping.store(true);
  if (thread.joinable()) {
    // Once this ran on the I/O thread no request is given to the workers any more.
    auto closed = std::make_shared<absl::Notification>();
    net::post(io, [this, closed] {
      beast::error_code ignored;
      acceptor.close(ignored);
      retry.cancel();
      closed->Notify();
    });
    closed->WaitForNotification();
  }
  waiter.Stop();   // waiting long-polls: 503 "shutting down"
  workers.join();  // the answers being built are sent
  // The I/O thread writes what it was given (a bounded wait: a peer that does not read is cut).
  if (thread.joinable()) {
    auto flushed = std::make_shared<absl::Notification>();
    net::post(io, [flushed] { flushed->Notify(); });
    flushed->WaitForNotificationWithTimeout(absl::Milliseconds(250));
  }
  io.stop();
  if (thread.joinable()) thread.join();
}

absl::StatusOr<std::unique_ptr<WebServer>> WebServer::Start(const WebServerOptions& options,
                                                             const WebSources& sources) {
  absl::StatusOr<std::pair<std::string, int>> address = SplitHostPort(options.listen_address);
  if (!address.ok()) return address.status();
  if (absl::Status s = CheckOptions(options); !s.ok()) return s;
  if (!sources.authenticator->has_tokens() && !IsLoopbackHost(address->first)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--http-listen: without --tokens the web page may listen on a loopback address only "
        "(127.0.0.1, ::1, localhost), got '", options.listen_address,
        "': give --tokens (operator or admin tokens view the page) or listen on loopback"));
  }
  if (options.tls_cert_file.empty() != options.tls_key_file.empty()) {
    return absl::InvalidArgumentError("--tls-cert and --tls-key must be given together");
  }
  std::unique_ptr<WebServer> server(new WebServer());
  server->impl_ = std::make_unique<Impl>(options, sources);
  Impl& impl = *server->impl_;
  server->host_ = address->first;
  if (!options.tls_cert_file.empty()) {
    impl.ssl.emplace(net::ssl::context::tls_server);
    beast::error_code ec;
    impl.ssl->set_options(net::ssl::context::default_workarounds | net::ssl::context::no_sslv2 |
                          net::ssl::context::no_sslv3 | net::ssl::context::no_tlsv1 |
                          net::ssl::context::no_tlsv1_1);
    impl.ssl->use_certificate_chain_file(options.tls_cert_file, ec);
    if (!ec) impl.ssl->use_private_key_file(options.tls_key_file, net::ssl::context::pem, ec);
    if (ec || SSL_CTX_check_private_key(impl.ssl->native_handle()) != 1) {
      return absl::InvalidArgumentError(absl::StrCat(
          "--http-listen: cannot serve HTTPS with --tls-cert ", options.tls_cert_file,
          " and --tls-key ", options.tls_key_file, " (unreadable, or not a PEM certificate and key)"));
    }
    server->tls_ = true;
  }
  // Bind the first address the host resolves to. SO_REUSEADDR only: a second server on the
  // same port must fail (as the gRPC side).
  beast::error_code ec;
  tcp::resolver resolver(impl.io);
  const auto endpoints =
      resolver.resolve(address->first, std::to_string(address->second), tcp::resolver::passive, ec);
  bool bound = false;
  for (auto it = endpoints.begin(); !ec && !bound && it != endpoints.end(); ++it) {
    beast::error_code e;
    impl.acceptor.close(e);
    impl.acceptor.open(it->endpoint().protocol(), e);
    if (!e) impl.acceptor.set_option(net::socket_base::reuse_address(true), e);
    if (!e) impl.acceptor.bind(it->endpoint(), e);
    if (!e) impl.acceptor.listen(net::socket_base::max_listen_connections, e);
    bound = !e;
  }
  if (!bound) {
    return absl::UnavailableError(absl::StrCat("--http-listen: cannot listen on ",
                                               options.listen_address,
                                               " (address in use or not local?)"));
  }
  server->port_ = impl.acceptor.local_endpoint().port();
  impl.Accept();
  impl.thread = std::thread([&impl] {
    while (true) {
      try {
        impl.io.run();
        return;
      } catch (const std::exception& e) {  // a handler's bug must not end the web port
        std::cerr << "adit-server: web front end: " << e.what() << "\n";
      }
    }
  });
  return server;
}

WebServer::~WebServer() { Stop(); }

std::string WebServer::url() const {
  const std::string host = host_.find(':') != std::string::npos ? absl::StrCat("[", host_, "]") : host_;
  return absl::StrCat(tls_ ? "https://" : "http://", host, ":", port_, "/");
}

int WebServer::long_polls() const { return impl_->long_polls.load(); }

int WebServer::connections() const { return impl_->table.open(); }

void WebServer::Stop() {
  if (impl_) impl_->Stop();
}

}  // namespace adit::server
