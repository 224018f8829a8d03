// The web page's HTTP side (server/web_server.h) on a real MapServer with --http-listen
// 127.0.0.1:0, through httplib's client: the page without a token, the tokens' roles (401 with
// WWW-Authenticate, 403 for robots), /map.png byte-equal to GetMap's PNG, its parameters'
// errors, the long-poll (answers on a new version, waits its time otherwise, a full set for
// another component, bounded with 503), the loopback rule without tokens, and HTTPS.
#include "server/web_server.h"

#include <chrono>
#include <fstream>
#include <future>
#include <thread>

#include <httplib.h>
#include <nlohmann/json.hpp>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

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
  httplib::Result missing = Get("/nothing", "");
  EXPECT_EQ(missing->status, 404);
  EXPECT_THAT(missing->body, HasSubstr("/nothing"));
}

TEST_F(WebServerTest, DataNeedsAnOperatorOrAdminTokenLikeGrpc) {
  Start();
  Feed("alpha", 0, 2);
  for (const std::string path : {"/map.png", "/api/watch?since=0"}) {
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

}  // namespace
}  // namespace adit::server
