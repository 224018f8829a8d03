// The web page's HTTP side (server/web_server.h) on a real MapServer with --http-listen
// 127.0.0.1:0, through httplib's client: the page without a token, the tokens' roles (401 with
// WWW-Authenticate, 403 for robots), /map.png byte-equal to GetMap's PNG, its parameters'
// errors, the long-poll (answers on a new version, waits its time otherwise, a full set for
// another component, bounded with 503), the loopback rule without tokens, and HTTPS; and the
// front end's limits (issue 27), through raw sockets: long header lines and header floods (431),
// slow and idle connections beside a probe of the page, unknown methods and HTTP/2 (501/505),
// bodies (413), pipelining, the per-IP cap, and a map larger than the whole budget (400).
// httplib is the tests' HTTP(S) client only; the server does not use it.
#include "server/web_server.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <future>
#include <thread>

#include <httplib.h>
#include <nlohmann/json.hpp>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "server/graph_worker.h"
#include "server/map_server.h"
#include "tests/server/test_util.h"
#include "testing/source_dir.h"

namespace adit::server {
namespace {

using ::testing::HasSubstr;
using testing::Context;
using testing::MakeSubmap;
using testing::TempDir;
using testing::Upload;
using Clock = std::chrono::steady_clock;

constexpr char kPng[] = "\x89PNG\r\n\x1a\n";

double SecondsSince(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// A raw TCP connection to the web port, to send what no HTTP client would.
class RawConnection {
 public:
  explicit RawConnection(int port) : fd_(socket(AF_INET, SOCK_STREAM, 0)) {
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_port = htons(uint16_t(port));
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    timeval tv{5, 0};
    setsockopt(fd_, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof(tv));
    connected_ = connect(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0;
  }
  ~RawConnection() { close(fd_); }
  RawConnection(const RawConnection&) = delete;
  RawConnection& operator=(const RawConnection&) = delete;

  bool connected() const { return connected_; }
  // False once the server closed (or stopped reading for 5 s).
  bool Send(std::string_view data) {
    while (!data.empty()) {
      const ssize_t n = send(fd_, data.data(), data.size(), MSG_NOSIGNAL);
      if (n <= 0) return false;
      data.remove_prefix(size_t(n));
    }
    return true;
  }
  // What the server sends until it has sent `responses` whole responses, closes, or `timeout_s`.
  std::string Read(int responses, double timeout_s) {
    const auto end = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                        std::chrono::duration<double>(timeout_s));
    while (Complete(received_) < responses && !closed_) {
      const int ms = int(std::chrono::duration<double, std::milli>(end - Clock::now()).count());
      pollfd p{fd_, POLLIN, 0};
      if (ms <= 0 || poll(&p, 1, ms) <= 0) break;
      char buffer[65536];
      const ssize_t n = recv(fd_, buffer, sizeof(buffer), 0);
      if (n <= 0) {
        closed_ = true;
      } else {
        received_.append(buffer, size_t(n));
      }
    }
    return received_;
  }
  // True when the server closes the connection within `timeout_s` (what it sent is kept).
  bool ClosedWithin(double timeout_s) {
    Read(1 << 20, timeout_s);
    return closed_;
  }

  // The number of whole responses at the start of `data` (Content-Length framed).
  static int Complete(const std::string& data) {
    int count = 0;
    for (size_t at = 0;; ++count) {
      const size_t end = data.find("\r\n\r\n", at);
      if (end == std::string::npos) return count;
      std::string head = data.substr(at, end - at);
      std::transform(head.begin(), head.end(), head.begin(), ::tolower);
      const size_t field = head.find("content-length:");
      const size_t length = field == std::string::npos ? 0 : std::stoul(head.substr(field + 15));
      if (data.size() < end + 4 + length) return count;
      at = end + 4 + length;
    }
  }
  // The status of the first response in `data`, 0 if none.
  static int Status(const std::string& data) {
    return data.rfind("HTTP/1.", 0) == 0 && data.size() > 12 ? std::atoi(data.c_str() + 9) : 0;
  }

 private:
  int fd_;
  bool connected_ = false;
  bool closed_ = false;
  std::string received_;
};

class WebServerTest : public ::testing::Test {
 protected:
  void Start(bool tokens = true, const std::function<void(ServerOptions&)>& change = {}) {
    ServerOptions options;
    options.data_dir = dir_.file("data");
    options.listen_address = "127.0.0.1:0";
    options.http_listen = "127.0.0.1:0";
    options.announce = false;
    tokens_ = tokens;
    if (tokens) {
      std::ofstream(dir_.file("tokens")) << "tok-robot robot alpha\n"
                                            "tok-operator operator\n"
                                            "tok-admin admin\n";
      options.tokens_file = dir_.file("tokens");
    }
    if (change) change(options);
    auto server = MapServer::Start(options);
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = std::move(*server);
    ASSERT_NE(server_->web(), nullptr);
    channel_ = testing::InsecureChannel(server_->address());
    robots_ = adit::v1::RobotService::NewStub(channel_);
    maps_ = adit::v1::MapService::NewStub(channel_);
  }

  // Uploads submaps [from, to) of `robot` (admin token) and waits until they are in the graph.
  void Feed(const std::string& robot, int64_t from, int64_t to) {
    std::vector<adit::v1::Submap> submaps;
    for (int64_t k = from; k < to; ++k) submaps.push_back(MakeSubmap(robot, k));
    const std::string token = tokens_ ? "tok-admin" : "";
    ASSERT_EQ(Upload(*robots_, token, submaps).acks.size(), size_t(to - from));
    server_->WaitUntilIdle();
  }

  httplib::Client Client() {
    httplib::Client client("127.0.0.1", server_->web()->port());
    client.set_read_timeout(30);
    return client;
  }
  static httplib::Headers Bearer(const std::string& token) {
    return {{"Authorization", "Bearer " + token}};
  }
  httplib::Result Get(const std::string& path, const std::string& token = "tok-operator") {
    return Client().Get(path.c_str(), token.empty() ? httplib::Headers{} : Bearer(token));
  }
  nlohmann::json Watch(const std::string& query, const std::string& token = "tok-operator") {
    httplib::Result r = Get("/api/watch?" + query, token);
    EXPECT_TRUE(r) << "no answer";
    if (!r) return {};
    EXPECT_EQ(r->status, 200) << r->body;
    EXPECT_EQ(r->get_header_value("Content-Type"), "application/json");
    return nlohmann::json::parse(r->body);
  }

  TempDir dir_;
  bool tokens_ = true;
  std::unique_ptr<MapServer> server_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<adit::v1::RobotService::Stub> robots_;
  std::unique_ptr<adit::v1::MapService::Stub> maps_;
};

TEST_F(WebServerTest, ThePageIsServedWithoutATokenAndHoldsNoData) {
  Start();
  httplib::Result page = Get("/", "");
  ASSERT_TRUE(page);
  EXPECT_EQ(page->status, 200);
  EXPECT_THAT(page->get_header_value("Content-Type"), HasSubstr("text/html"));
  EXPECT_THAT(page->body, HasSubstr("<canvas id=\"map\""));
  EXPECT_THAT(page->body, HasSubstr("<script src=\"app.js\">"));
  EXPECT_THAT(page->get_header_value("Content-Security-Policy"), HasSubstr("script-src 'self'"));
  httplib::Result script = Get("/app.js", "");
  ASSERT_TRUE(script);
  EXPECT_EQ(script->status, 200);
  EXPECT_THAT(script->body, HasSubstr("DecompressionStream('deflate')"));
  EXPECT_EQ(Get("/style.css", "")->status, 200);
  httplib::Result head = Client().Head("/");  // GET's headers, no body
  ASSERT_TRUE(head);
  EXPECT_EQ(head->status, 200);
  EXPECT_EQ(head->get_header_value("Content-Length"), std::to_string(page->body.size()));
  EXPECT_TRUE(head->body.empty());
  httplib::Result missing = Get("/nothing", "");
  EXPECT_EQ(missing->status, 404);
  EXPECT_THAT(missing->body, HasSubstr("/nothing"));
}

TEST_F(WebServerTest, DataNeedsAnOperatorOrAdminTokenLikeGrpc) {
  Start();
  Feed("alpha", 0, 2);
  for (const std::string path : {"/map.png", "/api/watch?since=0", "/api/joins"}) {
    SCOPED_TRACE(path);
    httplib::Result none = Get(path, "");
    ASSERT_TRUE(none);
    EXPECT_EQ(none->status, 401);
    EXPECT_THAT(none->get_header_value("WWW-Authenticate"), HasSubstr("Bearer"));
    httplib::Result wrong = Get(path, "tok-nobody");
    EXPECT_EQ(wrong->status, 401);
    EXPECT_THAT(wrong->get_header_value("WWW-Authenticate"), HasSubstr("Bearer"));
    httplib::Result not_bearer = Client().Get(path.c_str(), {{"Authorization", "Basic eDp5"}});
    EXPECT_EQ(not_bearer->status, 401);
    httplib::Result robot = Get(path, "tok-robot");
    EXPECT_EQ(robot->status, 403);
    EXPECT_THAT(robot->body, HasSubstr("robot token"));
    EXPECT_EQ(Get(path, "tok-operator")->status, 200);
    EXPECT_EQ(Get(path, "tok-admin")->status, 200);
  }
}

TEST_F(WebServerTest, MapPngIsGetMapsPng) {
  Start();
  Feed("alpha", 0, 4);
  for (const std::string region : {"", "-0.5,-0.5,3.25,0.75"}) {
    SCOPED_TRACE(region);
    adit::v1::GetMapRequest request;
    request.set_format(adit::v1::MAP_FORMAT_PNG);
    std::string path = "/map.png";
    if (!region.empty()) {
      request.set_has_region(true);
      request.set_region_min_x_m(-0.5);
      request.set_region_min_y_m(-0.5);
      request.set_region_max_x_m(3.25);
      request.set_region_max_y_m(0.75);
      path += "?region=" + region;
    }
    adit::v1::GetMapResponse expected;
    auto context = Context("tok-operator");
    ASSERT_TRUE(maps_->GetMap(context.get(), request, &expected).ok());
    httplib::Result png = Get(path);
    ASSERT_TRUE(png);
    ASSERT_EQ(png->status, 200) << png->body;
    EXPECT_EQ(png->get_header_value("Content-Type"), "image/png");
    EXPECT_EQ(png->body.substr(0, 8), std::string(kPng, 8));
    EXPECT_EQ(png->body, expected.image());
    EXPECT_EQ(png->get_header_value("X-Adit-Version"), std::to_string(expected.version()));
    EXPECT_EQ(png->get_header_value("X-Adit-Component"), "alpha");
  }
  // A robot's component, and an unknown robot.
  EXPECT_EQ(Get("/map.png?robot=alpha")->status, 200);
  httplib::Result unknown = Get("/map.png?robot=nobody");
  EXPECT_EQ(unknown->status, 404);
  EXPECT_THAT(unknown->body, HasSubstr("robot: unknown robot 'nobody'"));
}

TEST_F(WebServerTest, AnEmptyMapIsNoContent) {
  Start();
  httplib::Result png = Get("/map.png");
  ASSERT_TRUE(png);
  EXPECT_EQ(png->status, 204);
  EXPECT_TRUE(png->body.empty());
}

TEST_F(WebServerTest, BadParametersAre400NamingTheParameter) {
  Start();
  Feed("alpha", 0, 2);
  for (const std::string query : {"region=1,2,3", "region=a,b,c,d", "region=3,0,1,5",
                                  "region=0,0,1,nan", "region="}) {
    httplib::Result r = Get("/map.png?" + query);
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 400) << query;
    EXPECT_THAT(r->body, ::testing::StartsWith("region: ")) << query;
  }
  httplib::Result resolution = Get("/map.png?resolution=-1");
  EXPECT_EQ(resolution->status, 400);
  EXPECT_THAT(resolution->body, ::testing::StartsWith("resolution: "));
  httplib::Result fine = Get("/map.png?resolution=100");  // BuildMap's own range check
  EXPECT_EQ(fine->status, 400);
  EXPECT_THAT(fine->body, ::testing::StartsWith("resolution: resolution_m: must be in"));
  for (const std::string query : {"since=-1", "since=x", "tail=0", "tail=100001"}) {
    httplib::Result r = Get("/api/watch?" + query);
    EXPECT_EQ(r->status, 400) << query;
    EXPECT_THAT(r->body, ::testing::StartsWith(query.substr(0, query.find('=')) + ": ")) << query;
  }
  EXPECT_EQ(Get("/api/watch?robot=nobody")->status, 404);
}

TEST_F(WebServerTest, WatchAnswersTheLiveViewAsJson) {
  Start();
  Feed("alpha", 0, 3);
  const nlohmann::json first = Watch("since=0&tail=2");
  const uint64_t version = std::stoull(first["version"].get<std::string>());  // uint64: a string
  EXPECT_EQ(version, server_->snapshot()->version);
  EXPECT_TRUE(first["full"].get<bool>());
  EXPECT_EQ(first["component"], "alpha");
  EXPECT_EQ(first["tile_size_cells"], 256);
  ASSERT_FALSE(first["tiles"].empty());
  EXPECT_FALSE(first["tiles"][0]["cells_zlib"].get<std::string>().empty());  // base64
  ASSERT_EQ(first["robots"].size(), 1u);
  EXPECT_EQ(first["robots"][0]["robot"], "alpha");
  EXPECT_EQ(first["robots"][0]["submaps_in_graph"], "3");
  EXPECT_EQ(first["robots"][0]["trajectory_tail"].size(), 2u);
  // Holding that version of another component: every tile again.
  const nlohmann::json other = Watch("since=" + std::to_string(version) + "&component=beta");
  EXPECT_TRUE(other["full"].get<bool>());
  EXPECT_FALSE(other["tiles"].empty());
}

// The page's Joins table: GetGraph's joins as JSON, each with its state and support.
TEST_F(WebServerTest, JoinsAnswerGetGraphsJoinsAsJson) {
  Start();
  Feed("alpha", 0, 3);
  Feed("beta", 0, 2);
  httplib::Result apart = Get("/api/joins");
  ASSERT_TRUE(apart);
  EXPECT_EQ(apart->status, 200) << apart->body;
  EXPECT_EQ(apart->get_header_value("Content-Type"), "application/json");
  EXPECT_TRUE(nlohmann::json::parse(apart->body).value("joins", nlohmann::json::array()).empty());
  const std::shared_ptr<const backend::MapSnapshot> before = server_->snapshot();
  backend::Constraint join;
  join.id.value = -1;
  join.from = core::SubmapId{before->submaps.begin()->first.robot, 2};
  join.to = core::SubmapId{before->submaps.rbegin()->first.robot, 0};
  join.from_to = core::Pose2(2.0, 0.0, 0.0);
  join.information = Eigen::Matrix3d::Identity() * 100.0;
  join.type = backend::ConstraintType::kInterRobot;
  join.status = backend::ConstraintStatus::kActive;
  ASSERT_TRUE(server_->worker().AddConstraintAfterQueued(join).ok());
  httplib::Result joined = Get("/api/joins");
  ASSERT_TRUE(joined);
  ASSERT_EQ(joined->status, 200) << joined->body;
  const nlohmann::json body = nlohmann::json::parse(joined->body);
  ASSERT_EQ(body["joins"].size(), 1u);
  const nlohmann::json& j = body["joins"][0];
  EXPECT_EQ(j["robot_a"], "alpha");
  EXPECT_EQ(j["robot_b"], "beta");
  EXPECT_EQ(j["component_b"], "alpha");
  EXPECT_EQ(j["state"], "JOIN_STATE_ACCEPTED");
  EXPECT_EQ(j["matches"], 1);
  EXPECT_EQ(body["version"], std::to_string(server_->snapshot()->version));
}

TEST_F(WebServerTest, LongPollAnswersWhenANewVersionAppears) {
  Start();
  Feed("alpha", 0, 2);
  const uint64_t version = std::stoull(Watch("since=0")["version"].get<std::string>());
  const auto t0 = Clock::now();
  std::future<nlohmann::json> poll = std::async(std::launch::async, [&] {
    return Watch("since=" + std::to_string(version) + "&component=alpha");
  });
  Feed("alpha", 2, 3);  // before or while the poll waits: either way it answers the new version
  const nlohmann::json next = poll.get();
  EXPECT_LT(std::chrono::duration<double>(Clock::now() - t0).count(), 10.0);  // not the 20 s wait
  EXPECT_GT(std::stoull(next["version"].get<std::string>()), version);
  EXPECT_FALSE(next["full"].get<bool>());
  EXPECT_FALSE(next["tiles"].empty());  // the tile the new submap changed
  EXPECT_EQ(next["robots"][0]["submaps_in_graph"], "3");
}

TEST_F(WebServerTest, LongPollWithoutANewVersionAnswersAfterItsWait) {
  Start(true, [](ServerOptions& o) { o.web.long_poll_s = 0.3; });
  Feed("alpha", 0, 2);
  const std::string version = Watch("since=0")["version"];
  const auto t0 = Clock::now();
  const nlohmann::json same = Watch("since=" + version + "&component=alpha");
  EXPECT_GE(std::chrono::duration<double>(Clock::now() - t0).count(), 0.3);
  EXPECT_EQ(same["version"], version);
  EXPECT_FALSE(same["full"].get<bool>());
  EXPECT_TRUE(same["tiles"].empty());
  EXPECT_EQ(same["robots"].size(), 1u);  // the robots' status still comes
}

TEST_F(WebServerTest, LongPollsBeyondTheLimitAre503AndShutdownEndsTheWaiting) {
  Start(true, [](ServerOptions& o) {
    o.web.threads = 4;
    o.web.max_long_polls = 1;
  });
  Feed("alpha", 0, 1);
  const std::string version = Watch("since=0")["version"];
  std::future<httplib::Result> waiting = std::async(std::launch::async, [&] {
    return Get("/api/watch?since=" + version);
  });
  const auto deadline = Clock::now() + std::chrono::seconds(10);
  while (server_->web()->long_polls() < 1 && Clock::now() < deadline) std::this_thread::yield();
  ASSERT_EQ(server_->web()->long_polls(), 1);
  httplib::Result refused = Get("/api/watch?since=" + version);
  ASSERT_TRUE(refused);
  EXPECT_EQ(refused->status, 503);
  EXPECT_EQ(refused->get_header_value("Retry-After"), "1");
  EXPECT_EQ(Get("/map.png")->status, 200);  // the other threads still serve
  const auto t0 = Clock::now();
  server_->Shutdown();
  httplib::Result ended = waiting.get();
  EXPECT_LT(std::chrono::duration<double>(Clock::now() - t0).count(), 5.0);
  if (ended) {
    EXPECT_EQ(ended->status, 503);  // "shutting down" (or the connection closed)
  }
}

TEST_F(WebServerTest, WithoutTokensOnlyLoopbackIsServed) {
  Start(/*tokens=*/false);
  Feed("alpha", 0, 1);
  EXPECT_EQ(Get("/map.png", "")->status, 200);  // a loopback peer needs no token
  // A non-loopback listener without tokens is refused at start, naming the flag.
  TempDir other;
  ServerOptions options;
  options.data_dir = other.file("data");
  options.listen_address = "127.0.0.1:0";
  options.http_listen = "0.0.0.0:0";
  options.announce = false;
  auto refused = MapServer::Start(options);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(refused.status().message()), HasSubstr("--http-listen"));
  EXPECT_THAT(std::string(refused.status().message()), HasSubstr("--tokens"));
  // With tokens any address may be used.
  std::ofstream(other.file("tokens")) << "t operator\n";
  options.tokens_file = other.file("tokens");
  auto accepted = MapServer::Start(options);
  EXPECT_TRUE(accepted.ok()) << accepted.status();
}

TEST_F(WebServerTest, BadListenAddressesNameTheFlag) {
  for (const std::string address : {"127.0.0.1", "127.0.0.1:x", "127.0.0.1:70000"}) {
    TempDir other;
    ServerOptions options;
    options.data_dir = other.file("data");
    options.listen_address = "127.0.0.1:0";
    options.http_listen = address;
    options.announce = false;
    auto refused = MapServer::Start(options);
    ASSERT_FALSE(refused.ok()) << address;
    EXPECT_THAT(std::string(refused.status().message()), HasSubstr("--http-listen")) << address;
  }
}

TEST_F(WebServerTest, WithTheGrpcSidesCertificateItServesHttpsOnly) {
  const std::string tls = std::string(ADIT_SOURCE_DIR) + "/data/test/tls/";
  Start(true, [&](ServerOptions& o) {
    o.tls_cert_file = tls + "server.crt";
    o.tls_key_file = tls + "server.key";
  });
  EXPECT_TRUE(server_->web()->tls());
  EXPECT_THAT(server_->web()->url(), ::testing::StartsWith("https://127.0.0.1:"));
  httplib::SSLClient secure("127.0.0.1", server_->web()->port());
  secure.set_ca_cert_path((tls + "server.crt").c_str());
  secure.enable_server_certificate_verification(true);
  httplib::Result page = secure.Get("/");
  ASSERT_TRUE(page) << httplib::to_string(page.error());
  EXPECT_EQ(page->status, 200);
  httplib::Result png = secure.Get("/map.png", Bearer("tok-operator"));
  ASSERT_TRUE(png);
  EXPECT_EQ(png->status, 204);  // empty map, but authorised over TLS
  httplib::Client plain("127.0.0.1", server_->web()->port());
  plain.set_read_timeout(5);
  httplib::Result refused = plain.Get("/");
  EXPECT_TRUE(!refused || refused->status != 200);
}

// Issue 27, item 1: header bytes are bounded before routing and auth.
TEST_F(WebServerTest, AOneMegabyteHeaderLineIs431AndTheServerStillAnswers) {
  Start();
  RawConnection big(server_->web()->port());
  ASSERT_TRUE(big.connected());
  big.Send("GET / HTTP/1.1\r\nHost: x\r\nX-Big: ");
  big.Send(std::string(1 << 20, 'v') + "\r\n\r\n");  // may fail: the server closes early
  const std::string answer = big.Read(1, 5);
  EXPECT_TRUE(answer.empty() || RawConnection::Status(answer) == 431) << answer.substr(0, 200);
  EXPECT_TRUE(big.ClosedWithin(5));
  httplib::Result page = Get("/", "");
  ASSERT_TRUE(page);
  EXPECT_EQ(page->status, 200);
}

TEST_F(WebServerTest, HeaderFieldsAreBoundedInNumberAndBytes) {
  Start();
  // Many short fields, far below the byte limit: the count stops them.
  RawConnection many(server_->web()->port());
  std::string request = "GET / HTTP/1.1\r\nHost: x\r\n";
  for (int i = 0; i < 200; ++i) request += "X-H" + std::to_string(i) + ": v\r\n";
  many.Send(request + "\r\n");
  std::string answer = many.Read(1, 5);
  EXPECT_EQ(RawConnection::Status(answer), 431) << answer.substr(0, 200);
  EXPECT_THAT(answer, HasSubstr("header fields"));
  // A flood of 88-byte lines (4 MB): refused at the byte limit, long before its end.
  std::string block;
  for (int i = 0; block.size() < (64 << 10); ++i) {
    char line[128];
    std::snprintf(line, sizeof(line), "X-H%07d: %074d\r\n", i, 0);
    block += line;
  }
  RawConnection flood(server_->web()->port());
  bool all_sent = flood.Send("GET / HTTP/1.1\r\nHost: x\r\n");
  for (int i = 0; all_sent && i < 64; ++i) all_sent = flood.Send(block);
  if (all_sent) flood.Send("\r\n");
  answer = flood.Read(1, 5);
  EXPECT_TRUE(answer.empty() || RawConnection::Status(answer) == 431) << answer.substr(0, 200);
  EXPECT_EQ(Get("/", "")->status, 200);
}

// Issue 27, item 2: slow and idle connections hold no thread; deadlines close them.
TEST_F(WebServerTest, SixteenSlowAndSixtyFourIdleConnectionsLeaveThePageAnswering) {
  Start(true, [](ServerOptions& o) {
    o.web.request_timeout_s = 1.5;
    o.web.idle_timeout_s = 1.5;
  });
  Feed("alpha", 0, 1);
  const int port = server_->web()->port();
  std::vector<std::unique_ptr<RawConnection>> idle, slow;
  for (int i = 0; i < 64; ++i) idle.push_back(std::make_unique<RawConnection>(port));
  for (int i = 0; i < 16; ++i) {
    slow.push_back(std::make_unique<RawConnection>(port));
    ASSERT_TRUE(slow.back()->Send("GET / HTTP/1.1\r\nHost: x\r\nX-Slow: "));
  }
  for (int round = 0; round < 3; ++round) {  // the drip: a byte each, every 0.1 s
    for (auto& c : slow) c->Send("v");
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  for (const std::string path : {"/", "/map.png"}) {
    const auto t0 = Clock::now();
    RawConnection probe(port);
    probe.Send("GET " + path + " HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer tok-operator\r\n\r\n");
    const std::string answer = probe.Read(1, 5);
    EXPECT_EQ(RawConnection::Status(answer), 200) << path;
    EXPECT_LT(SecondsSince(t0), 1.0) << path;
  }
  // The deadlines end them all: the slow ones 1.5 s after their first byte, the idle ones
  // after 1.5 s without one.
  for (auto& c : slow) EXPECT_TRUE(c->ClosedWithin(5));
  for (auto& c : idle) EXPECT_TRUE(c->ClosedWithin(5));
}

TEST_F(WebServerTest, ConnectionsBeyondThePerAddressCapAreRefusedAtOnce) {
  Start(true, [](ServerOptions& o) { o.web.max_connections_per_ip = 4; });
  const int port = server_->web()->port();
  std::vector<std::unique_ptr<RawConnection>> held;
  for (int i = 0; i < 4; ++i) held.push_back(std::make_unique<RawConnection>(port));
  // The server counts a connection once it accepted it: wait until all four are.
  const auto deadline = Clock::now() + std::chrono::seconds(5);
  while (server_->web()->connections() < 4 && Clock::now() < deadline) std::this_thread::yield();
  ASSERT_EQ(server_->web()->connections(), 4);
  RawConnection fifth(port);
  const std::string refused = fifth.Read(1, 5);
  EXPECT_EQ(RawConnection::Status(refused), 503);
  EXPECT_THAT(refused, HasSubstr("Retry-After: 1"));
  EXPECT_TRUE(fifth.ClosedWithin(5));
  held.pop_back();  // one leaves: a newcomer is served again
  while (server_->web()->connections() > 3 && Clock::now() < deadline) std::this_thread::yield();
  RawConnection next(port);
  next.Send("GET / HTTP/1.1\r\nHost: x\r\n\r\n");
  EXPECT_EQ(RawConnection::Status(next.Read(1, 5)), 200);
}

TEST_F(WebServerTest, UnknownMethodsHttp2AndBodiesAreRefusedAtOnce) {
  Start();
  const struct {
    std::string request;
    int status;
  } cases[] = {
      {"BREW / HTTP/1.1\r\nHost: x\r\n\r\n", 501},
      {"DELETE / HTTP/1.1\r\nHost: x\r\n\r\n", 405},
      {"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n", 505},
      {"GET / HTTP/1.1\r\nHost: x\r\nContent-Length: 1000000000\r\n\r\n", 413},
      {"GET / HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n\r\n100000\r\n", 413},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.request.substr(0, c.request.find('\r')));
    const auto t0 = Clock::now();
    RawConnection connection(server_->web()->port());
    connection.Send(c.request);
    const std::string answer = connection.Read(1, 10);
    EXPECT_EQ(RawConnection::Status(answer), c.status) << answer.substr(0, 200);
    EXPECT_LT(SecondsSince(t0), 1.0);
    EXPECT_TRUE(connection.ClosedWithin(5));
  }
}

TEST_F(WebServerTest, PipelinedRequestsGetOneResponseEachInOrder) {
  Start();
  RawConnection connection(server_->web()->port());
  connection.Send("GET / HTTP/1.1\r\nHost: x\r\n\r\n"
                  "GET /nothing HTTP/1.1\r\nHost: x\r\n\r\n"
                  "GET /style.css HTTP/1.1\r\nHost: x\r\n\r\n");
  const std::string answer = connection.Read(3, 5);
  ASSERT_EQ(RawConnection::Complete(answer), 3) << answer.substr(0, 300);
  const size_t second = answer.find("HTTP/1.1 ", 1);
  const size_t third = answer.find("HTTP/1.1 ", second + 1);
  EXPECT_EQ(RawConnection::Status(answer), 200);
  EXPECT_EQ(RawConnection::Status(answer.substr(second)), 404);
  EXPECT_EQ(RawConnection::Status(answer.substr(third)), 200);
  EXPECT_THAT(answer.substr(third), HasSubstr("text/css"));
}

// Issue 27, item 9: a map larger than the whole budget is the request's fault (no retry helps).
TEST_F(WebServerTest, AMapLargerThanTheWholeBudgetIs400NamingTheParameter) {
  Start(true, [](ServerOptions& o) { o.map_query.max_map_cells = 2000; });
  Feed("alpha", 0, 2);
  httplib::Result whole = Get("/map.png?resolution=0.05");
  ASSERT_TRUE(whole);
  EXPECT_EQ(whole->status, 400) << whole->body;
  EXPECT_THAT(whole->body, ::testing::StartsWith("resolution: "));
  EXPECT_THAT(whole->body, HasSubstr("2000 cells"));
  EXPECT_FALSE(whole->has_header("Retry-After"));
  httplib::Result region = Get("/map.png?region=-20,-20,20,20");
  ASSERT_TRUE(region);
  EXPECT_EQ(region->status, 400) << region->body;
  EXPECT_THAT(region->body, ::testing::StartsWith("region: "));
  // gRPC's GetMap: INVALID_ARGUMENT naming the field.
  adit::v1::GetMapRequest request;
  request.set_resolution_m(0.05);
  adit::v1::GetMapResponse response;
  auto context = Context("tok-operator");
  const grpc::Status status = maps_->GetMap(context.get(), request, &response);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), ::testing::StartsWith("resolution_m: "));
}

}  // namespace
}  // namespace adit::server
