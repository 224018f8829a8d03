// The real server on 127.0.0.1:0, in-process: validation, the auth matrix, idempotent
// uploads, queries, TLS, health, message limits, restart.
#include "server/graph_worker.h"
#include "server/map_server.h"

#include <fstream>
#include <future>
#include <limits>

#include <sqlite3.h>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "server/health_probe.h"
#include "server/map_service.h"
#include "server/submap_store.h"
#include "tests/server/test_util.h"
#include "testing/postgres_fixture.h"
#include "testing/source_dir.h"

namespace adit::server {
namespace {

using ::testing::HasSubstr;
using ::testing::StartsWith;
using testing::Context;
using testing::MakeSubmap;
using testing::TempDir;
using testing::Upload;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

ServerOptions Options(const TempDir& dir) {
  ServerOptions o;
  o.data_dir = dir.file("data");
  o.listen_address = "127.0.0.1:0";
  o.announce = false;
  return o;
}

std::unique_ptr<MapServer> StartServer(const ServerOptions& options) {
  auto server = MapServer::Start(options);
  EXPECT_TRUE(server.ok()) << server.status();
  return server.ok() ? std::move(*server) : nullptr;
}

struct Clients {
  explicit Clients(const std::string& address)
      : channel(testing::InsecureChannel(address)),
        robot(adit::v1::RobotService::NewStub(channel)),
        map(adit::v1::MapService::NewStub(channel)) {}
  std::shared_ptr<grpc::Channel> channel;
  std::unique_ptr<adit::v1::RobotService::Stub> robot;
  std::unique_ptr<adit::v1::MapService::Stub> map;
};

adit::v1::ListRobotsResponse ListRobots(Clients& c, const std::string& token = "") {
  adit::v1::ListRobotsResponse r;
  auto ctx = Context(token);
  EXPECT_TRUE(c.map->ListRobots(ctx.get(), {}, &r).ok());
  return r;
}

// --- validation ------------------------------------------------------------------------------

TEST(MapServerTest, RefusesEveryKindOfMalformedSubmapNamingTheFieldAndKeepsTheStream) {
  TempDir dir;
  ServerOptions options = Options(dir);
  options.submap_limits.max_grid_cells = 10000;
  auto server = StartServer(options);
  ASSERT_TRUE(server);
  Clients c(server->address());

  using Mutator = std::function<void(adit::v1::Submap*)>;
  const std::vector<std::pair<std::string, Mutator>> cases = {
      {"submap.robot", [](auto* s) { s->set_robot("no spaces"); }},
      {"submap.robot", [](auto* s) { s->set_robot(""); }},
      {"submap.index", [](auto* s) { s->set_index(-4); }},
      {"submap.first_scan_time_s", [](auto* s) { s->set_first_scan_time_s(kNaN); }},
      {"submap.last_scan_time_s", [](auto* s) { s->set_last_scan_time_s(1.0); }},
      {"submap.grid.geometry", [](auto* s) { s->clear_grid(); }},
      {"submap.grid.geometry.resolution_m",
       [](auto* s) { s->mutable_grid()->mutable_geometry()->set_resolution_m(0.0); }},
      {"submap.grid.geometry.origin_y_m",
       [](auto* s) { s->mutable_grid()->mutable_geometry()->set_origin_y_m(kNaN); }},
      {"submap.grid.geometry.width",
       [](auto* s) { s->mutable_grid()->mutable_geometry()->set_width(0); }},
      {"submap.grid.geometry", [](auto* s) {  // 200 x 150 = 30000 > limit 10000
         s->mutable_grid()->mutable_geometry()->set_width(200);
         s->mutable_grid()->mutable_geometry()->set_height(150);
       }},
      {"submap.grid.cells: 299 bytes for a 20x15 grid",
       [](auto* s) { s->mutable_grid()->mutable_cells()->pop_back(); }},
      {"submap.points_xy", [](auto* s) { s->add_points_xy(1.0f); }},
      {"submap.points_xy[3]",
       [](auto* s) { s->set_points_xy(3, std::numeric_limits<float>::infinity()); }},
      {"submap.scan_poses", [](auto* s) { s->clear_scan_poses(); }},
      {"submap.scan_poses[2].pose.x_m",
       [](auto* s) { s->mutable_scan_poses(2)->mutable_pose()->set_x_m(kNaN); }},
      {"submap.previous_from_this.theta_rad",
       [](auto* s) { s->mutable_previous_from_this()->set_theta_rad(kNaN); }},
      {"submap.local_pose.x_m", [](auto* s) { s->mutable_local_pose()->set_x_m(kNaN); }},
      {"submap.covariance", [](auto* s) { s->mutable_covariance()->mutable_values()->RemoveLast(); }},
      {"submap.covariance: not symmetric positive-definite",
       [](auto* s) { s->mutable_covariance()->set_values(0, -1.0); }},
      {"submap.covariance: not symmetric positive-definite",
       [](auto* s) { s->mutable_covariance()->set_values(1, 0.5); }},
  };

  grpc::ClientContext ctx;
  auto stream = c.robot->UploadSubmaps(&ctx);
  for (const auto& [field, mutate] : cases) {
    adit::v1::UploadSubmapsRequest request;
    *request.mutable_submap() = MakeSubmap("alpha", 0);
    mutate(request.mutable_submap());
    ASSERT_TRUE(stream->Write(request)) << field;
    adit::v1::UploadSubmapsResponse response;
    ASSERT_TRUE(stream->Read(&response)) << field;
    EXPECT_EQ(response.code(), grpc::StatusCode::INVALID_ARGUMENT) << field;
    EXPECT_THAT(response.message(), StartsWith(field));
    EXPECT_FALSE(response.duplicate());
  }
  {  // A request without a submap.
    adit::v1::UploadSubmapsRequest empty;
    ASSERT_TRUE(stream->Write(empty));
    adit::v1::UploadSubmapsResponse response;
    ASSERT_TRUE(stream->Read(&response));
    EXPECT_EQ(response.code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_THAT(response.message(), StartsWith("submap"));
  }
  // Nothing was stored, not even the robot.
  EXPECT_EQ(server->store().submap_count(), 0);
  EXPECT_TRUE(server->store().Robots().empty());

  // The same stream then accepts a good submap.
  adit::v1::UploadSubmapsRequest good;
  *good.mutable_submap() = MakeSubmap("alpha", 0);
  ASSERT_TRUE(stream->Write(good));
  adit::v1::UploadSubmapsResponse response;
  ASSERT_TRUE(stream->Read(&response));
  EXPECT_EQ(response.code(), grpc::StatusCode::OK) << response.message();
  EXPECT_EQ(response.robot(), "alpha");
  EXPECT_EQ(response.index(), 0);
  stream->WritesDone();
  EXPECT_TRUE(stream->Finish().ok());

  // The server is still up and has exactly that submap.
  EXPECT_EQ(server->store().submap_count(), 1);
  const auto robots = ListRobots(c);
  ASSERT_EQ(robots.robots_size(), 1);
  EXPECT_EQ(robots.robots(0).submaps(), 1);
}

TEST(MapServerTest, OversizedMessageFailsOnlyItsStream) {
  TempDir dir;
  ServerOptions options = Options(dir);
  options.max_receive_message_bytes = 64 << 10;
  auto server = StartServer(options);
  ASSERT_TRUE(server);
  Clients c(server->address());
  adit::v1::Submap big = MakeSubmap("alpha", 0);
  for (int i = 0; i < 20000; ++i) big.add_points_xy(0.5f);  // 80 kB of points
  auto result = Upload(*c.robot, "", {big});
  EXPECT_EQ(result.status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_EQ(server->store().submap_count(), 0);
  auto ok = Upload(*c.robot, "", {MakeSubmap("alpha", 0)});
  ASSERT_TRUE(ok.status.ok()) << ok.status.error_message();
  ASSERT_EQ(ok.acks.size(), 1u);
  EXPECT_EQ(ok.acks[0].code(), 0);
}

// --- idempotent upload -----------------------------------------------------------------------

TEST(MapServerTest, ResentSubmapsAreDuplicatesAndConflictsAndGapsAreRefused) {
  TempDir dir;
  auto server = StartServer(Options(dir));
  ASSERT_TRUE(server);
  Clients c(server->address());
  std::vector<adit::v1::Submap> first = {MakeSubmap("alpha", 0), MakeSubmap("alpha", 1),
                                         MakeSubmap("beta", 0)};
  auto r1 = Upload(*c.robot, "", first);
  ASSERT_TRUE(r1.status.ok());
  ASSERT_EQ(r1.acks.size(), 3u);
  for (const auto& a : r1.acks) {
    EXPECT_EQ(a.code(), 0) << a.message();
    EXPECT_FALSE(a.duplicate());
  }
  // Resend (a dropped link): acknowledged as duplicates, nothing stored twice.
  auto r2 = Upload(*c.robot, "", first);
  ASSERT_EQ(r2.acks.size(), 3u);
  for (const auto& a : r2.acks) {
    EXPECT_EQ(a.code(), 0) << a.message();
    EXPECT_TRUE(a.duplicate());
  }
  EXPECT_EQ(server->store().submap_count(), 3);

  adit::v1::Submap changed = MakeSubmap("alpha", 1);
  changed.set_last_scan_time_s(changed.last_scan_time_s() + 1);
  adit::v1::Submap gap = MakeSubmap("alpha", 5);
  adit::v1::Submap unknown_robot_gap = MakeSubmap("gamma", 1);
  auto r3 = Upload(*c.robot, "", {changed, gap, unknown_robot_gap, MakeSubmap("alpha", 2)});
  ASSERT_EQ(r3.acks.size(), 4u);
  EXPECT_EQ(r3.acks[0].code(), grpc::StatusCode::ALREADY_EXISTS);
  EXPECT_THAT(r3.acks[0].message(), StartsWith("submap.index"));
  EXPECT_EQ(r3.acks[1].code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(r3.acks[1].message(), StartsWith("submap.index: expected 2"));
  EXPECT_EQ(r3.acks[2].code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(r3.acks[2].message(), StartsWith("submap.index: expected 0"));
  EXPECT_EQ(r3.acks[3].code(), 0);
  EXPECT_EQ(server->store().submap_count(), 4);
  EXPECT_FALSE(server->store().FindRobot("gamma").has_value());

  // RegisterRobot tells a reconnecting robot where to resume.
  adit::v1::RegisterRobotRequest reg;
  reg.set_robot("alpha");
  adit::v1::RegisterRobotResponse resp;
  auto ctx = Context("");
  ASSERT_TRUE(c.robot->RegisterRobot(ctx.get(), reg, &resp).ok());
  EXPECT_EQ(resp.robot_id(), 0);
  EXPECT_EQ(resp.next_submap_index(), 3);
  reg.set_robot("bad name");
  auto ctx2 = Context("");
  auto bad = c.robot->RegisterRobot(ctx2.get(), reg, &resp);
  EXPECT_EQ(bad.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(bad.error_message(), StartsWith("robot:"));
}

// --- the auth matrix -------------------------------------------------------------------------

struct Expect {
  grpc::StatusCode register_own, register_other;
  grpc::StatusCode upload_stream;            // status of the upload stream
  int upload_own_code, upload_other_code;    // per-submap codes when the stream is allowed
  grpc::StatusCode reads;
};

class AuthMatrixTest : public ::testing::TestWithParam<std::pair<std::string, Expect>> {};

TEST_P(AuthMatrixTest, EnforcesRolesOnEveryRpc) {
  const std::string token = GetParam().first;
  const Expect e = GetParam().second;
  TempDir dir;
  {
    std::ofstream out(dir.file("tokens"));
    out << "# test tokens\n"
           "tok-alpha robot alpha\n"
           "tok-beta robot beta\n"
           "tok-operator operator\n"
           "tok-admin admin\n";
  }
  ServerOptions options = Options(dir);
  options.tokens_file = dir.file("tokens");
  auto server = StartServer(options);
  ASSERT_TRUE(server);
  Clients c(server->address());

  for (const auto& [robot, expected] :
       {std::pair{"alpha", e.register_own}, std::pair{"beta", e.register_other}}) {
    adit::v1::RegisterRobotRequest req;
    req.set_robot(robot);
    adit::v1::RegisterRobotResponse resp;
    auto ctx = Context(token);
    EXPECT_EQ(c.robot->RegisterRobot(ctx.get(), req, &resp).error_code(), expected)
        << "RegisterRobot " << robot;
  }
  auto upload = Upload(*c.robot, token, {MakeSubmap("alpha", 0), MakeSubmap("beta", 0)});
  EXPECT_EQ(upload.status.error_code(), e.upload_stream) << upload.status.error_message();
  if (e.upload_stream == grpc::StatusCode::OK) {
    ASSERT_EQ(upload.acks.size(), 2u);
    EXPECT_EQ(upload.acks[0].code(), e.upload_own_code) << upload.acks[0].message();
    EXPECT_EQ(upload.acks[1].code(), e.upload_other_code) << upload.acks[1].message();
  } else {
    EXPECT_TRUE(upload.acks.empty());
  }
  const int64_t stored = server->store().submap_count();
  EXPECT_EQ(stored, (e.upload_stream == grpc::StatusCode::OK ? (e.upload_own_code == 0) +
                                                                    (e.upload_other_code == 0)
                                                              : 0));

  {
    auto ctx = Context(token);
    adit::v1::GetMapRequest req;
    adit::v1::GetMapResponse resp;
    EXPECT_EQ(c.map->GetMap(ctx.get(), req, &resp).error_code(), e.reads) << "GetMap";
  }
  {
    auto ctx = Context(token);
    adit::v1::GetTrajectoriesResponse resp;
    EXPECT_EQ(c.map->GetTrajectories(ctx.get(), {}, &resp).error_code(), e.reads);
  }
  {
    auto ctx = Context(token);
    adit::v1::GetGraphResponse resp;
    EXPECT_EQ(c.map->GetGraph(ctx.get(), {}, &resp).error_code(), e.reads);
  }
  {
    auto ctx = Context(token);
    adit::v1::ListRobotsResponse resp;
    EXPECT_EQ(c.map->ListRobots(ctx.get(), {}, &resp).error_code(), e.reads);
  }
  if (stored > 0) {
    auto ctx = Context(token);
    adit::v1::GetSubmapRequest req;
    req.set_robot("alpha");
    req.set_index(0);
    adit::v1::GetSubmapResponse resp;
    EXPECT_EQ(c.map->GetSubmap(ctx.get(), req, &resp).error_code(), e.reads);
  }
}

constexpr auto OK = grpc::StatusCode::OK;
constexpr auto UNAUTH = grpc::StatusCode::UNAUTHENTICATED;
constexpr auto DENIED = grpc::StatusCode::PERMISSION_DENIED;
INSTANTIATE_TEST_SUITE_P(
    Roles, AuthMatrixTest,
    ::testing::Values(
        std::pair{std::string(""), Expect{UNAUTH, UNAUTH, UNAUTH, 0, 0, UNAUTH}},
        std::pair{std::string("tok-unknown"), Expect{UNAUTH, UNAUTH, UNAUTH, 0, 0, UNAUTH}},
        std::pair{std::string("tok-alpha"), Expect{OK, DENIED, OK, 0, DENIED, OK}},
        std::pair{std::string("tok-operator"), Expect{DENIED, DENIED, DENIED, 0, 0, OK}},
        std::pair{std::string("tok-admin"), Expect{OK, OK, OK, 0, 0, OK}}),
    [](const auto& info) {
      return info.param.first.empty() ? std::string("NoToken")
                                      : std::string(info.param.first.substr(4));
    });

TEST(MapServerTest, MalformedTokensFileIsAStartError) {
  TempDir dir;
  { std::ofstream(dir.file("tokens")) << "a admin\nb wizard\n"; }
  ServerOptions options = Options(dir);
  options.tokens_file = dir.file("tokens");
  auto server = MapServer::Start(options);
  ASSERT_FALSE(server.ok());
  EXPECT_THAT(std::string(server.status().message()), StartsWith(dir.file("tokens") + ":2:"));
}

// --- queries ---------------------------------------------------------------------------------

TEST(MapServerTest, ServesMapTrajectoriesGraphAndStoredSubmaps) {
  TempDir dir;
  auto server = StartServer(Options(dir));
  ASSERT_TRUE(server);
  Clients c(server->address());
  std::vector<adit::v1::Submap> submaps = {MakeSubmap("alpha", 0), MakeSubmap("alpha", 1),
                                           MakeSubmap("alpha", 2), MakeSubmap("beta", 0)};
  auto up = Upload(*c.robot, "", submaps);
  ASSERT_EQ(up.acks.size(), 4u);
  server->WaitUntilIdle();

  // Graph: 4 nodes, 2 sequential constraints of alpha at least.
  adit::v1::GetGraphResponse graph;
  {
    auto ctx = Context("");
    ASSERT_TRUE(c.map->GetGraph(ctx.get(), {}, &graph).ok());
  }
  ASSERT_EQ(graph.nodes_size(), 4);
  EXPECT_EQ(graph.nodes(0).robot(), "alpha");
  EXPECT_EQ(graph.nodes(3).robot(), "beta");
  int sequential = 0;
  for (const auto& k : graph.constraints()) {
    if (k.type() == adit::v1::CONSTRAINT_TYPE_SEQUENTIAL) {
      ++sequential;
      EXPECT_EQ(k.from_robot(), k.to_robot());
      EXPECT_EQ(k.to_index(), k.from_index() + 1);
      EXPECT_EQ(k.status(), adit::v1::CONSTRAINT_STATUS_ACTIVE);
      EXPECT_EQ(k.information().values_size(), 9);
    }
  }
  EXPECT_EQ(sequential, 2);
  EXPECT_GT(graph.version(), 0u);

  // Trajectories: one pose per scan (5 per submap) with the scans' timestamps.
  adit::v1::GetTrajectoriesRequest treq;
  treq.add_robots("alpha");
  adit::v1::GetTrajectoriesResponse traj;
  {
    auto ctx = Context("");
    ASSERT_TRUE(c.map->GetTrajectories(ctx.get(), treq, &traj).ok());
  }
  ASSERT_EQ(traj.trajectories_size(), 1);
  ASSERT_EQ(traj.trajectories(0).poses_size(), 15);
  EXPECT_EQ(traj.trajectories(0).poses(0).time_s(), 100.0);
  EXPECT_EQ(traj.trajectories(0).poses(14).time_s(), 124.0);
  ASSERT_EQ(traj.trajectories(0).submap_poses_size(), 3);
  EXPECT_EQ(traj.trajectories(0).submap_poses(2).time_s(), 120.0);
  treq.add_robots("nobody");
  {
    auto ctx = Context("");
    auto s = c.map->GetTrajectories(ctx.get(), treq, &traj);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
    EXPECT_THAT(s.error_message(), StartsWith("robots[1]"));
  }

  // Stored submaps come back byte-identical.
  for (const auto& s : submaps) {
    adit::v1::GetSubmapRequest req;
    req.set_robot(s.robot());
    req.set_index(s.index());
    adit::v1::GetSubmapResponse resp;
    auto ctx = Context("");
    ASSERT_TRUE(c.map->GetSubmap(ctx.get(), req, &resp).ok());
    EXPECT_EQ(resp.submap().SerializeAsString(), s.SerializeAsString());
  }
  {
    adit::v1::GetSubmapRequest req;
    req.set_robot("alpha");
    req.set_index(9);
    adit::v1::GetSubmapResponse resp;
    auto ctx = Context("");
    EXPECT_EQ(c.map->GetSubmap(ctx.get(), req, &resp).error_code(), grpc::StatusCode::NOT_FOUND);
  }

  // ListRobots.
  const auto robots = ListRobots(c);
  ASSERT_EQ(robots.robots_size(), 2);
  EXPECT_EQ(robots.robots(0).robot(), "alpha");
  EXPECT_EQ(robots.robots(0).submaps(), 3);
  EXPECT_EQ(robots.robots(1).robot_id(), 1);
}

TEST(MapServerTest, GetMapInEveryFormatWithValidationAndCache) {
  TempDir dir;
  auto server = StartServer(Options(dir));
  ASSERT_TRUE(server);
  Clients c(server->address());

  // Before any submap: an empty map.
  adit::v1::GetMapRequest req;
  adit::v1::GetMapResponse resp;
  {
    auto ctx = Context("");
    ASSERT_TRUE(c.map->GetMap(ctx.get(), req, &resp).ok());
    EXPECT_EQ(resp.geometry().width() * resp.geometry().height(), 0);
  }
  ASSERT_EQ(Upload(*c.robot, "", {MakeSubmap("alpha", 0), MakeSubmap("alpha", 1)}).acks.size(),
            2u);
  server->WaitUntilIdle();

  req.set_format(adit::v1::MAP_FORMAT_GRID);
  req.set_resolution_m(0.1);
  {
    auto ctx = Context("");
    ASSERT_TRUE(c.map->GetMap(ctx.get(), req, &resp).ok());
  }
  // A copy: `resp` is overwritten by the PNG answer below, which has no grid (a reference
  // into it dangled: the heap-use-after-free ASan found here was in this test, not the server).
  const adit::v1::GridGeometry g = resp.grid().geometry();
  EXPECT_EQ(g.resolution_m(), 0.1);
  // Two 2 m x 1.5 m submaps 2 m apart cover about 4 m x 1.5 m.
  EXPECT_NEAR(g.width() * 0.1, 4.0, 0.35);
  EXPECT_NEAR(g.height() * 0.1, 1.5, 0.35);
  EXPECT_EQ(int64_t(resp.grid().cells().size()), int64_t(g.width()) * g.height());
  int occupied = 0, free_cells = 0;
  for (char ch : resp.grid().cells()) {
    const uint8_t b = uint8_t(ch);
    if (b > 200) ++occupied;
    if (b != 0 && b < 60) ++free_cells;
  }
  EXPECT_GT(occupied, 30);  // the wall row
  EXPECT_GT(free_cells, 300);
  const uint64_t version = resp.version();

  // Same request again: served from the cache.
  const int64_t builds = server->map_service().map_builds();
  {
    auto ctx = Context("");
    ASSERT_TRUE(c.map->GetMap(ctx.get(), req, &resp).ok());
  }
  EXPECT_EQ(server->map_service().map_builds(), builds);
  EXPECT_EQ(resp.version(), version);

  req.set_format(adit::v1::MAP_FORMAT_PNG);
  {
    auto ctx = Context("");
    ASSERT_TRUE(c.map->GetMap(ctx.get(), req, &resp).ok());
    ASSERT_GT(resp.image().size(), 8u);
    EXPECT_EQ(resp.image().substr(1, 3), "PNG");
    EXPECT_EQ(resp.geometry().width(), g.width());
  }
  req.set_format(adit::v1::MAP_FORMAT_PGM);
  {
    auto ctx = Context("");
    ASSERT_TRUE(c.map->GetMap(ctx.get(), req, &resp).ok());
    EXPECT_EQ(resp.image().substr(0, 2), "P5");
  }
  // A region and a robot filter.
  req.set_format(adit::v1::MAP_FORMAT_GRID);
  req.set_has_region(true);
  req.set_region_min_x_m(0.0);
  req.set_region_min_y_m(-0.5);
  req.set_region_max_x_m(1.0);
  req.set_region_max_y_m(0.5);
  req.set_robot("alpha");
  {
    auto ctx = Context("");
    ASSERT_TRUE(c.map->GetMap(ctx.get(), req, &resp).ok());
    EXPECT_LE(resp.grid().geometry().width(), 12);
  }
  // A new submap makes a new snapshot version: rebuilt, not the cached map.
  ASSERT_EQ(Upload(*c.robot, "", {MakeSubmap("alpha", 2)}).acks.size(), 1u);
  server->WaitUntilIdle();
  req.set_has_region(false);
  req.clear_robot();
  {
    auto ctx = Context("");
    ASSERT_TRUE(c.map->GetMap(ctx.get(), req, &resp).ok());
    EXPECT_GT(resp.version(), version);
    EXPECT_NEAR(resp.grid().geometry().width() * 0.1, 6.0, 0.35);
  }

  // Refusals name the field.
  const std::vector<std::pair<std::string, std::function<void(adit::v1::GetMapRequest*)>>> bad = {
      {"resolution_m: must be in [0.001, 10]", [](auto* r) { r->set_resolution_m(-1); }},
      {"resolution_m: must be in [0.001, 10]", [](auto* r) { r->set_resolution_m(11); }},
      {"resolution_m: must be in [0.001, 10]", [](auto* r) { r->set_resolution_m(kNaN); }},
      {"resolution_m: must be in [0.001, 10]", [](auto* r) { r->set_resolution_m(1e-9); }},
      {"resolution_m: must be in [0.001, 10], got 10.0000001",
       [](auto* r) { r->set_resolution_m(10.0000001); }},
      {"region_min_x_m: not finite",
       [](auto* r) {
         r->set_has_region(true);
         r->set_region_min_x_m(kNaN);
         r->set_region_max_x_m(1);
         r->set_region_max_y_m(1);
       }},
      {"region_max_y_m: must be greater",
       [](auto* r) {
         r->set_has_region(true);
         r->set_region_max_x_m(1);
         r->set_region_max_y_m(-1);
       }},
      {"robot: unknown robot", [](auto* r) { r->set_robot("nobody"); }},
      {"format", [](auto* r) { r->set_format(adit::v1::MapFormat(42)); }},
  };
  for (const auto& [message, mutate] : bad) {
    adit::v1::GetMapRequest r;
    mutate(&r);
    auto ctx = Context("");
    auto s = c.map->GetMap(ctx.get(), r, &resp);
    EXPECT_NE(s.error_code(), grpc::StatusCode::OK) << message;
    EXPECT_THAT(s.error_message(), StartsWith(message));
  }
}

// --- components ------------------------------------------------------------------------------

adit::v1::GetMapResponse GetMap(Clients& c, const std::string& robot) {
  adit::v1::GetMapRequest req;
  req.set_format(adit::v1::MAP_FORMAT_GRID);
  req.set_resolution_m(0.1);
  req.set_robot(robot);
  adit::v1::GetMapResponse resp;
  auto ctx = Context("");
  const grpc::Status s = c.map->GetMap(ctx.get(), req, &resp);
  EXPECT_TRUE(s.ok()) << s.error_message();
  return resp;
}

std::vector<std::string> Strings(const google::protobuf::RepeatedPtrField<std::string>& field) {
  return {field.begin(), field.end()};
}

using Names = std::vector<std::string>;

// Without the loop-closure search the robots join only by the constraint the test adds.
TEST(MapServerTest, MapsDrawOneComponentAndAnswersNameItUntilAConstraintJoinsTheRobots) {
  TempDir dir;
  ServerOptions options = Options(dir);
  options.map_builder.search_loop_closures = false;
  auto server = StartServer(options);
  ASSERT_TRUE(server);
  Clients c(server->address());
  // alpha: 3 submaps 2 m apart (6 m of map); beta: 2 submaps (4 m), each in its own frame.
  ASSERT_EQ(Upload(*c.robot, "", {MakeSubmap("alpha", 0), MakeSubmap("alpha", 1),
                                  MakeSubmap("alpha", 2), MakeSubmap("beta", 0),
                                  MakeSubmap("beta", 1)})
                .acks.size(),
            5u);
  server->WaitUntilIdle();
  const int32_t alpha = *server->store().FindRobot("alpha");
  const int32_t beta = *server->store().FindRobot("beta");
  ASSERT_LT(alpha, beta);

  // Two components: without a robot the bigger one (alpha's), with robot=beta beta's alone.
  adit::v1::GetMapResponse map = GetMap(c, "");
  EXPECT_EQ(Strings(map.robots()), Names{"alpha"});
  EXPECT_EQ(map.component(), "alpha");
  EXPECT_NEAR(map.grid().geometry().width() * 0.1, 6.0, 0.35);
  map = GetMap(c, "beta");
  EXPECT_EQ(Strings(map.robots()), Names{"beta"});
  EXPECT_EQ(map.component(), "beta");
  EXPECT_NEAR(map.grid().geometry().width() * 0.1, 4.0, 0.35);
  map = GetMap(c, "alpha");  // the same map as without a robot: served from the cache
  const int64_t builds = server->map_service().map_builds();
  EXPECT_EQ(Strings(map.robots()), Names{"alpha"});
  GetMap(c, "");
  EXPECT_EQ(server->map_service().map_builds(), builds);

  auto robots = ListRobots(c);
  ASSERT_EQ(robots.robots_size(), 2);
  EXPECT_EQ(robots.robots(0).component(), "alpha");
  EXPECT_EQ(robots.robots(0).joined_with_size(), 0);
  EXPECT_EQ(robots.robots(1).component(), "beta");
  EXPECT_EQ(robots.robots(1).joined_with_size(), 0);
  adit::v1::GetTrajectoriesResponse traj;
  {
    auto ctx = Context("");
    ASSERT_TRUE(c.map->GetTrajectories(ctx.get(), {}, &traj).ok());
  }
  ASSERT_EQ(traj.trajectories_size(), 2);
  EXPECT_EQ(traj.trajectories(1).robot(), "beta");
  EXPECT_EQ(traj.trajectories(1).component(), "beta");
  EXPECT_EQ(traj.trajectories(1).joined_with_size(), 0);
  adit::v1::GetGraphResponse graph;
  {
    auto ctx = Context("");
    ASSERT_TRUE(c.map->GetGraph(ctx.get(), {}, &graph).ok());
  }
  ASSERT_EQ(graph.nodes_size(), 5);
  for (const auto& node : graph.nodes()) EXPECT_EQ(node.component(), node.robot());
  EXPECT_EQ(graph.joins_size(), 0);

  // An active inter-robot constraint: beta's first submap 2 m beyond alpha's last one.
  backend::Constraint join;
  join.id.value = -1;
  join.from = core::SubmapId{alpha, 2};
  join.to = core::SubmapId{beta, 0};
  join.from_to = core::Pose2(2.0, 0.0, 0.0);
  join.information = Eigen::Matrix3d::Identity() * 100.0;
  join.type = backend::ConstraintType::kInterRobot;
  join.status = backend::ConstraintStatus::kActive;
  absl::StatusOr<core::ConstraintId> id = server->worker().AddConstraintAfterQueued(join);
  ASSERT_TRUE(id.ok()) << id.status();
  ASSERT_TRUE(server->snapshot()->SameFrame(alpha, beta));

  // One component: both robots drawn into one map, whichever robot is asked for.
  map = GetMap(c, "beta");
  EXPECT_EQ(Strings(map.robots()), (Names{"alpha", "beta"}));
  EXPECT_EQ(map.component(), "alpha");
  EXPECT_NEAR(map.grid().geometry().width() * 0.1, 10.0, 0.6);
  map = GetMap(c, "");
  EXPECT_EQ(Strings(map.robots()), (Names{"alpha", "beta"}));
  robots = ListRobots(c);
  ASSERT_EQ(robots.robots_size(), 2);
  EXPECT_EQ(robots.robots(0).component(), "alpha");
  EXPECT_EQ(Strings(robots.robots(0).joined_with()), Names{"beta"});
  EXPECT_EQ(robots.robots(1).component(), "alpha");
  EXPECT_EQ(Strings(robots.robots(1).joined_with()), Names{"alpha"});
  {
    auto ctx = Context("");
    ASSERT_TRUE(c.map->GetTrajectories(ctx.get(), {}, &traj).ok());
  }
  ASSERT_EQ(traj.trajectories_size(), 2);
  EXPECT_EQ(traj.trajectories(1).component(), "alpha");
  EXPECT_EQ(Strings(traj.trajectories(1).joined_with()), Names{"alpha"});
  // beta's poses are now in alpha's frame: its first scan 2 m beyond alpha's last submap.
  ASSERT_GT(traj.trajectories(1).poses_size(), 0);
  EXPECT_NEAR(traj.trajectories(1).poses(0).pose().x_m(), 6.0, 0.1);
  {
    auto ctx = Context("");
    ASSERT_TRUE(c.map->GetGraph(ctx.get(), {}, &graph).ok());
  }
  for (const auto& node : graph.nodes()) EXPECT_EQ(node.component(), "alpha");
  // The join and its support: one match, accepted, both robots in alpha's component.
  ASSERT_EQ(graph.joins_size(), 1);
  EXPECT_EQ(graph.joins(0).robot_a(), "alpha");
  EXPECT_EQ(graph.joins(0).robot_b(), "beta");
  EXPECT_EQ(graph.joins(0).component_a(), "alpha");
  EXPECT_EQ(graph.joins(0).component_b(), "alpha");
  EXPECT_EQ(graph.joins(0).state(), adit::v1::JOIN_STATE_ACCEPTED);
  EXPECT_EQ(graph.joins(0).matches(), 1);
  EXPECT_EQ(graph.joins(0).spread_a_m(), 0.0);
  EXPECT_NEAR(graph.joins(0).structure_ratio(), 1.0, 1e-9);  // isotropic information
  // joins_only: the same joins without the graph.
  adit::v1::GetGraphRequest joins_only;
  joins_only.set_joins_only(true);
  adit::v1::GetGraphResponse joins;
  {
    auto ctx = Context("");
    ASSERT_TRUE(c.map->GetGraph(ctx.get(), joins_only, &joins).ok());
  }
  EXPECT_EQ(joins.nodes_size(), 0);
  EXPECT_EQ(joins.constraints_size(), 0);
  EXPECT_EQ(joins.version(), graph.version());
  ASSERT_EQ(joins.joins_size(), 1);
  EXPECT_EQ(joins.joins(0).DebugString(), graph.joins(0).DebugString());
}

// --- durability across restarts (in-process) -------------------------------------------------

// On either store: "Sqlite" (the data directory) or "Postgres" (a database of its own on the
// test binary's PostgreSQL server, testing/postgres_fixture.h).
class StoreRestartTest : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    options_ = Options(dir_);
    if (GetParam() == "Sqlite") return;
    absl::StatusOr<bench::PostgresServer*> postgres = bench::SharedPostgres();
    ASSERT_TRUE(postgres.ok()) << postgres.status();
    absl::StatusOr<std::string> uri = (*postgres)->CreateDatabase();
    ASSERT_TRUE(uri.ok()) << uri.status();
    options_.data_dir.clear();
    options_.store = *uri;
  }
  TempDir dir_;
  ServerOptions options_;
};

INSTANTIATE_TEST_SUITE_P(Stores, StoreRestartTest, ::testing::Values("Sqlite", "Postgres"),
                         [](const auto& info) { return info.param; });

TEST_P(StoreRestartTest, RestartRestoresGraphFromTheStore) {
  adit::v1::GetGraphResponse before;
  {
    auto server = StartServer(options_);
    ASSERT_TRUE(server);
    Clients c(server->address());
    ASSERT_EQ(Upload(*c.robot, "", {MakeSubmap("alpha", 0), MakeSubmap("beta", 0),
                                    MakeSubmap("alpha", 1)})
                  .acks.size(),
              3u);
    server->WaitUntilIdle();
    auto ctx = Context("");
    ASSERT_TRUE(c.map->GetGraph(ctx.get(), {}, &before).ok());
  }
  auto server = StartServer(options_);
  ASSERT_TRUE(server);
  EXPECT_EQ(server->replayed_submaps(), 3);
  // Restored with their stored decisions, not searched again.
  EXPECT_EQ(server->worker().stats().restored, 3);
  Clients c(server->address());
  adit::v1::GetGraphResponse after;
  auto ctx = Context("");
  ASSERT_TRUE(c.map->GetGraph(ctx.get(), {}, &after).ok());
  // Replayed in arrival order before listening: the same nodes at the same poses.
  ASSERT_EQ(after.nodes_size(), 3);
  ASSERT_EQ(after.nodes_size(), before.nodes_size());
  for (int i = 0; i < after.nodes_size(); ++i) {
    EXPECT_EQ(after.nodes(i).robot(), before.nodes(i).robot());
    EXPECT_EQ(after.nodes(i).index(), before.nodes(i).index());
    EXPECT_NEAR(after.nodes(i).pose().x_m(), before.nodes(i).pose().x_m(), 1e-6);
    EXPECT_NEAR(after.nodes(i).pose().y_m(), before.nodes(i).pose().y_m(), 1e-6);
    EXPECT_NEAR(after.nodes(i).pose().theta_rad(), before.nodes(i).pose().theta_rad(), 1e-6);
  }
  EXPECT_EQ(after.constraints_size(), before.constraints_size());
  // The back-end's constraints are recorded in the store too.
  auto stored = server->store().Constraints();
  ASSERT_TRUE(stored.ok());
  EXPECT_GE(int(stored->size()), before.constraints_size());
  // And it continues where it stopped.
  auto up = Upload(*c.robot, "", {MakeSubmap("alpha", 2)});
  ASSERT_EQ(up.acks.size(), 1u);
  EXPECT_EQ(up.acks[0].code(), 0) << up.acks[0].message();
}

TEST(MapServerTest, DataAndStoreTogetherAreAStartError) {
  TempDir dir;
  ServerOptions options = Options(dir);
  options.store = "postgresql://adit@/maps";
  auto server = MapServer::Start(options);
  ASSERT_FALSE(server.ok());
  EXPECT_EQ(server.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(server.status().message()), HasSubstr("--data and --store: give one"));
}

TEST(MapServerTest, CorruptDatabaseIsAStartErrorNamingTheFile) {
  TempDir dir;
  std::filesystem::create_directories(dir.file("data"));
  { std::ofstream(dir.file("data/adit.sqlite3")) << std::string(4096, 'z'); }
  auto server = MapServer::Start(Options(dir));
  ASSERT_FALSE(server.ok());
  EXPECT_THAT(std::string(server.status().message()), HasSubstr("adit.sqlite3"));
}

// --- TLS and health --------------------------------------------------------------------------

std::string ReadText(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

TEST(MapServerTest, ServesOverTlsWhenGivenACertificate) {
  TempDir dir;
  ServerOptions options = Options(dir);
  options.tls_cert_file = std::string(ADIT_SOURCE_DIR) + "/data/test/tls/server.crt";
  options.tls_key_file = std::string(ADIT_SOURCE_DIR) + "/data/test/tls/server.key";
  auto server = StartServer(options);
  ASSERT_TRUE(server);

  grpc::SslCredentialsOptions ssl;
  ssl.pem_root_certs = ReadText(options.tls_cert_file);
  grpc::ChannelArguments args;
  args.SetSslTargetNameOverride("localhost");
  auto channel = grpc::CreateCustomChannel(server->address(), grpc::SslCredentials(ssl), args);
  auto stub = adit::v1::RobotService::NewStub(channel);
  auto up = Upload(*stub, "", {MakeSubmap("alpha", 0)});
  ASSERT_TRUE(up.status.ok()) << up.status.error_message();
  ASSERT_EQ(up.acks.size(), 1u);
  EXPECT_EQ(up.acks[0].code(), 0);

  // A plaintext client cannot talk to it.
  auto plain = adit::v1::MapService::NewStub(testing::InsecureChannel(server->address()));
  auto ctx = Context("", 2.0);
  adit::v1::ListRobotsResponse resp;
  EXPECT_FALSE(plain->ListRobots(ctx.get(), {}, &resp).ok());

  HealthProbeOptions probe;
  probe.address = server->address();
  probe.tls_ca_file = options.tls_cert_file;
  probe.tls_target_name = "localhost";
  EXPECT_TRUE(ProbeHealth(probe).ok());

  ServerOptions half = Options(dir);
  half.tls_cert_file = options.tls_cert_file;
  EXPECT_FALSE(MapServer::Start(half).ok());  // cert without key
}

TEST(MapServerTest, HealthServiceReportsServingUntilShutdown) {
  TempDir dir;
  auto server = StartServer(Options(dir));
  ASSERT_TRUE(server);
  HealthProbeOptions probe;
  probe.address = server->address();
  EXPECT_TRUE(ProbeHealth(probe).ok());
  server->Shutdown();
  server->Wait();
  probe.timeout_s = 2.0;
  EXPECT_FALSE(ProbeHealth(probe).ok());
}

TEST(MapServerTest, ListeningOnABusyPortIsAStartError) {
  TempDir dir;
  auto first = StartServer(Options(dir));
  ASSERT_TRUE(first);
  TempDir dir2;
  ServerOptions options = Options(dir2);
  options.listen_address = first->address();
  auto second = MapServer::Start(options);
  ASSERT_FALSE(second.ok());
  EXPECT_THAT(std::string(second.status().message()), HasSubstr(first->address()));
  options.listen_address = "no-port";
  EXPECT_FALSE(MapServer::Start(options).ok());
}

// --- hostile clients (issue 13) ----------------------------------------------------------------

using UploadStream =
    grpc::ClientReaderWriter<adit::v1::UploadSubmapsRequest, adit::v1::UploadSubmapsResponse>;

// One upload stream, opened and (if admitted) answered once: `ping` is a request refused
// (by authorisation or validation), so the stream is known to be running on the server and
// nothing is stored.
struct OpenStream {
  std::unique_ptr<grpc::ClientContext> context;
  std::unique_ptr<UploadStream> stream;
  grpc::Status refused;  // the stream's status when it was refused, else OK
};

OpenStream OpenAndPing(adit::v1::RobotService::Stub& stub, const std::string& token) {
  OpenStream s;
  s.context = Context(token);
  s.stream = stub.UploadSubmaps(s.context.get());
  adit::v1::UploadSubmapsRequest ping;
  *ping.mutable_submap() = MakeSubmap("alpha", 0);
  ping.mutable_submap()->set_index(-1);
  s.stream->Write(ping);
  adit::v1::UploadSubmapsResponse ack;
  if (s.stream->Read(&ack)) {
    EXPECT_NE(ack.code(), 0) << ack.message();  // refused (not the robot's, or invalid)
  } else {
    s.refused = s.stream->Finish();
    EXPECT_FALSE(s.refused.ok());
  }
  return s;
}

adit::v1::UploadSubmapsResponse Send(UploadStream& stream, const adit::v1::Submap& submap) {
  adit::v1::UploadSubmapsRequest request;
  *request.mutable_submap() = submap;
  EXPECT_TRUE(stream.Write(request));
  adit::v1::UploadSubmapsResponse ack;
  EXPECT_TRUE(stream.Read(&ack));
  return ack;
}

TEST(MapServerTest, UploadStreamsBeyondTheLimitsAreRefusedAndReadsAndHealthKeepWorking) {
  TempDir dir;
  {
    std::ofstream out(dir.file("tokens"));
    out << "ta robot alpha\ntb robot beta\ntc robot gamma\nop operator\n";
  }
  ServerOptions options = Options(dir);
  options.tokens_file = dir.file("tokens");
  options.max_threads = 8;
  options.upload_streams.max_streams = 4;
  options.upload_streams.max_streams_per_token = 2;
  options.upload_streams.idle_timeout_s = 1.5;
  auto server = StartServer(options);
  ASSERT_TRUE(server);
  Clients c(server->address());

  // alpha: 2 of 3 admitted; beta: 2; gamma: none (4 open in total). Without the limits these 9
  // idle streams would hold 9 of the 8 threads.
  std::vector<OpenStream> alpha, beta, gamma;
  for (int i = 0; i < 3; ++i) alpha.push_back(OpenAndPing(*c.robot, "ta"));
  for (int i = 0; i < 2; ++i) beta.push_back(OpenAndPing(*c.robot, "tb"));
  for (int i = 0; i < 4; ++i) gamma.push_back(OpenAndPing(*c.robot, "tc"));
  EXPECT_TRUE(alpha[0].refused.ok());
  EXPECT_TRUE(alpha[1].refused.ok());
  EXPECT_EQ(alpha[2].refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(alpha[2].refused.error_message(), HasSubstr("at most 2 open at once per token"));
  EXPECT_TRUE(beta[0].refused.ok());
  EXPECT_TRUE(beta[1].refused.ok());
  for (const OpenStream& s : gamma) {
    EXPECT_EQ(s.refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
    EXPECT_THAT(s.refused.error_message(), HasSubstr("at most 4 open at once on this server"));
  }

  // Reads, health and the admitted streams keep working.
  for (int i = 0; i < 6; ++i) {
    adit::v1::ListRobotsResponse robots;
    auto ctx = Context("op");
    EXPECT_TRUE(c.map->ListRobots(ctx.get(), {}, &robots).ok());
  }
  HealthProbeOptions probe;
  probe.address = server->address();
  EXPECT_TRUE(ProbeHealth(probe).ok());
  EXPECT_EQ(Send(*alpha[0].stream, MakeSubmap("alpha", 0)).code(), 0);
  EXPECT_EQ(Send(*beta[0].stream, MakeSubmap("beta", 0)).code(), 0);

  // An idle stream is cancelled after idle_timeout_s, which frees its slot.
  adit::v1::UploadSubmapsResponse none;
  EXPECT_FALSE(alpha[1].stream->Read(&none));
  const grpc::Status idle = alpha[1].stream->Finish();
  EXPECT_EQ(idle.error_code(), grpc::StatusCode::CANCELLED) << idle.error_message();
  OpenStream again = OpenAndPing(*c.robot, "ta");
  EXPECT_TRUE(again.refused.ok()) << again.refused.error_message();
  for (OpenStream* s : {&alpha[0], &beta[0], &beta[1], &again}) {
    s->stream->WritesDone();
    while (s->stream->Read(&none)) {
    }
    s->stream->Finish();
  }
  EXPECT_EQ(server->store().submap_count(), 2);
}

TEST(MapServerTest, UploadStreamLimitsMustLeaveThreadsForReads) {
  TempDir dir;
  ServerOptions options = Options(dir);
  options.max_threads = 16;
  options.upload_streams.max_streams = 13;
  auto server = MapServer::Start(options);
  ASSERT_FALSE(server.ok());
  EXPECT_THAT(std::string(server.status().message()), HasSubstr("--max-upload-streams 13"));
}

// Sends raw (already serialised) requests on one stream, reading one answer after each until
// the stream ends.
struct RawUploadResult {
  std::vector<adit::v1::UploadSubmapsResponse> acks;
  grpc::Status status;
};

RawUploadResult UploadRaw(grpc::Channel* channel, const std::vector<std::string>& requests) {
  RawUploadResult result;
  auto context = Context("");
  // What the generated stub does, with bytes instead of messages.
  std::unique_ptr<grpc::ClientReaderWriter<grpc::ByteBuffer, grpc::ByteBuffer>> stream(
      grpc::internal::ClientReaderWriterFactory<grpc::ByteBuffer, grpc::ByteBuffer>::Create(
          channel,
          grpc::internal::RpcMethod("/adit.v1.RobotService/UploadSubmaps",
                                    grpc::internal::RpcMethod::BIDI_STREAMING),
          context.get()));
  for (const std::string& bytes : requests) {
    grpc::Slice slice(bytes);
    if (!stream->Write(grpc::ByteBuffer(&slice, 1))) break;
    grpc::ByteBuffer answer;
    if (!stream->Read(&answer)) break;
    std::vector<grpc::Slice> slices;
    EXPECT_TRUE(answer.Dump(&slices).ok());
    std::string text;
    for (const grpc::Slice& s : slices) text.append(reinterpret_cast<const char*>(s.begin()), s.size());
    result.acks.emplace_back().ParseFromString(text);
  }
  stream->WritesDone();
  grpc::ByteBuffer extra;
  while (stream->Read(&extra)) {
  }
  result.status = stream->Finish();
  return result;
}

std::string Serialized(const adit::v1::Submap& submap) {
  adit::v1::UploadSubmapsRequest request;
  *request.mutable_submap() = submap;
  return request.SerializeAsString();
}

TEST(MapServerTest, RequestThatDoesNotParseEndsTheStreamWithAnError) {
  TempDir dir;
  auto server = StartServer(Options(dir));
  ASSERT_TRUE(server);
  auto channel = testing::InsecureChannel(server->address());
  // Robot name "Qz" replaced by the bytes ff fe: same length, not UTF-8.
  std::string bad = Serialized(MakeSubmap("Qz", 1));
  const size_t at = bad.find("Qz");
  ASSERT_NE(at, std::string::npos);
  ASSERT_EQ(at, bad.rfind("Qz"));
  bad.replace(at, 2, "\xff\xfe");
  const RawUploadResult r =
      UploadRaw(channel.get(), {Serialized(MakeSubmap("alpha", 0)), bad,
                                Serialized(MakeSubmap("alpha", 1)), Serialized(MakeSubmap("alpha", 2))});
  ASSERT_EQ(r.acks.size(), 1u);
  EXPECT_EQ(r.acks[0].code(), 0) << r.acks[0].message();
  EXPECT_EQ(r.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(r.status.error_message(), StartsWith("request 1 of this stream does not parse"));
  EXPECT_EQ(server->store().submap_count(), 1);
  // Not protobuf at all.
  const RawUploadResult garbage = UploadRaw(channel.get(), {std::string("\x0a\xff\xff\xff", 4)});
  EXPECT_EQ(garbage.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
}

TEST(MapServerTest, ARobotNamedManyTimesIsAnsweredOnce) {
  TempDir dir;
  auto server = StartServer(Options(dir));
  ASSERT_TRUE(server);
  Clients c(server->address());
  ASSERT_EQ(Upload(*c.robot, "", {MakeSubmap("alpha", 0), MakeSubmap("beta", 0)}).acks.size(), 2u);
  server->WaitUntilIdle();
  adit::v1::GetTrajectoriesRequest request;
  for (int i = 0; i < 20000; ++i) request.add_robots(i % 3 == 2 ? "beta" : "alpha");
  adit::v1::GetTrajectoriesResponse response;
  auto ctx = Context("");
  ASSERT_TRUE(c.map->GetTrajectories(ctx.get(), request, &response).ok());
  ASSERT_EQ(response.trajectories_size(), 2);
  EXPECT_EQ(response.trajectories(0).robot(), "alpha");  // in the order first named
  EXPECT_EQ(response.trajectories(1).robot(), "beta");
}

TEST(MapServerTest, AStoredSubmapBeyondTheBoundsIsSkippedAtRestoreAndMapsStayDrawable) {
  TempDir dir;
  {
    // Stored as an older server (no coordinate bounds) acknowledged it.
    auto store = SubmapStore::Open(dir.file("data"));
    ASSERT_TRUE(store.ok()) << store.status();
    const absl::StatusOr<int32_t> alpha = (*store)->GetOrCreateRobot("alpha");
    ASSERT_TRUE(alpha.ok());
    adit::v1::Submap far = MakeSubmap("alpha", 1);
    far.mutable_grid()->mutable_geometry()->set_origin_x_m(1e12);
    ASSERT_TRUE((*store)->PutSubmap(*alpha, 0, MakeSubmap("alpha", 0).SerializeAsString()).ok());
    ASSERT_TRUE((*store)->PutSubmap(*alpha, 1, far.SerializeAsString()).ok());
  }
  auto server = StartServer(Options(dir));
  ASSERT_TRUE(server);
  EXPECT_EQ(server->replayed_submaps(), 1);
  EXPECT_EQ(server->skipped_submaps(), 1);
  Clients c(server->address());
  adit::v1::GetMapResponse map;
  auto ctx = Context("");
  const grpc::Status s = c.map->GetMap(ctx.get(), {}, &map);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_GT(map.geometry().width(), 0);
  EXPECT_LT(map.geometry().width(), 100);
  // And a live upload of such a submap is refused, naming the field.
  adit::v1::Submap far = MakeSubmap("beta", 0);
  far.mutable_previous_from_this()->set_x_m(1e300);
  const testing::UploadResult up = Upload(*c.robot, "", {far});
  ASSERT_EQ(up.acks.size(), 1u);
  EXPECT_EQ(up.acks[0].code(), int(grpc::StatusCode::INVALID_ARGUMENT));
  EXPECT_THAT(up.acks[0].message(), StartsWith("submap.previous_from_this.x_m"));
}

TEST(MapServerTest, AuthorisationComesBeforeValidation) {
  TempDir dir;
  { std::ofstream(dir.file("tokens")) << "ta robot alpha\nadm admin\n"; }
  ServerOptions options = Options(dir);
  options.tokens_file = dir.file("tokens");
  auto server = StartServer(options);
  ASSERT_TRUE(server);
  Clients c(server->address());
  adit::v1::Submap malformed = MakeSubmap("beta", 0);
  malformed.mutable_covariance()->clear_values();
  const testing::UploadResult robot = Upload(*c.robot, "ta", {malformed});
  ASSERT_EQ(robot.acks.size(), 1u);
  EXPECT_EQ(robot.acks[0].code(), int(grpc::StatusCode::PERMISSION_DENIED)) << robot.acks[0].message();
  const testing::UploadResult admin = Upload(*c.robot, "adm", {malformed});
  ASSERT_EQ(admin.acks.size(), 1u);
  EXPECT_EQ(admin.acks[0].code(), int(grpc::StatusCode::INVALID_ARGUMENT)) << admin.acks[0].message();
}

TEST(MapServerTest, AFirstSubmapRefusedByTheDiskLeavesNoRobot) {
  TempDir dir;
  { ASSERT_TRUE(SubmapStore::Open(dir.file("data")).ok()); }
  {  // every submap insert fails as on a full disk
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open((dir.file("data") + "/adit.sqlite3").c_str(), &db), SQLITE_OK);
    EXPECT_EQ(sqlite3_exec(db,
                           "CREATE TRIGGER full BEFORE INSERT ON submaps BEGIN"
                           " SELECT RAISE(ABORT, 'database or disk is full'); END;",
                           nullptr, nullptr, nullptr),
              SQLITE_OK);
    sqlite3_close(db);
  }
  auto server = StartServer(Options(dir));
  ASSERT_TRUE(server);
  Clients c(server->address());
  const testing::UploadResult up = Upload(*c.robot, "", {MakeSubmap("alpha", 0)});
  ASSERT_EQ(up.acks.size(), 1u);
  EXPECT_EQ(up.acks[0].code(), int(grpc::StatusCode::UNAVAILABLE));
  EXPECT_THAT(up.acks[0].message(), HasSubstr("disk is full"));
  EXPECT_EQ(ListRobots(c).robots_size(), 0);
}

// Stores `submaps` through a server on `dir` that is then shut down.
void StoreThroughAServer(const TempDir& dir, const std::vector<adit::v1::Submap>& submaps) {
  auto server = StartServer(Options(dir));
  ASSERT_TRUE(server);
  Clients c(server->address());
  ASSERT_EQ(Upload(*c.robot, "", submaps).acks.size(), submaps.size());
}

// A server on `dir` (listening) whose restore waits until `released` is ready.
absl::StatusOr<std::unique_ptr<MapServer>> CreateWithHeldRestore(const TempDir& dir,
                                                                 std::shared_future<void> released) {
  ServerOptions options = Options(dir);
  options.before_restore = [released] { released.wait(); };
  return MapServer::Create(options);
}

TEST(MapServerTest, ListensWhileRestoringWithHealthNotServingAndRpcsUnavailable) {
  TempDir dir;
  StoreThroughAServer(dir, {MakeSubmap("alpha", 0), MakeSubmap("alpha", 1)});
  std::promise<void> release;
  absl::StatusOr<std::unique_ptr<MapServer>> server =
      CreateWithHeldRestore(dir, release.get_future().share());
  ASSERT_TRUE(server.ok()) << server.status();
  Clients c((*server)->address());
  HealthProbeOptions probe;
  probe.address = (*server)->address();
  const absl::Status restoring = ProbeHealth(probe);
  EXPECT_THAT(std::string(restoring.message()), HasSubstr("not serving (status 2)"));  // NOT_SERVING
  {
    adit::v1::ListRobotsResponse robots;
    auto ctx = Context("");
    const grpc::Status s = c.map->ListRobots(ctx.get(), {}, &robots);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAVAILABLE);
    EXPECT_THAT(s.error_message(), HasSubstr("restoring its store (2 submaps)"));
  }
  const testing::UploadResult early = Upload(*c.robot, "", {MakeSubmap("alpha", 2)});
  EXPECT_EQ(early.status.error_code(), grpc::StatusCode::UNAVAILABLE);
  release.set_value();
  ASSERT_TRUE((*server)->WaitUntilReady().ok());
  EXPECT_TRUE(ProbeHealth(probe).ok());
  EXPECT_EQ(ListRobots(c).robots(0).submaps(), 2);
  EXPECT_EQ(Upload(*c.robot, "", {MakeSubmap("alpha", 2)}).acks.at(0).code(), 0);
}

TEST(MapServerTest, ShutdownDuringTheRestoreCancelsItAndNeverServes) {
  TempDir dir;
  StoreThroughAServer(dir, {MakeSubmap("alpha", 0)});
  std::promise<void> release;
  absl::StatusOr<std::unique_ptr<MapServer>> server =
      CreateWithHeldRestore(dir, release.get_future().share());
  ASSERT_TRUE(server.ok()) << server.status();
  (*server)->Shutdown();
  release.set_value();
  EXPECT_EQ((*server)->WaitUntilReady().code(), absl::StatusCode::kCancelled);
  EXPECT_EQ((*server)->replayed_submaps(), 0);
}


// A store whose graph was behind when the server stopped: alpha's 3 submaps decided (in the
// graph, their decisions stored), beta's 5 stored but never added (acknowledged, undecided).
void StoreBehindABacklog(const TempDir& dir) {
  {
    auto server = StartServer(Options(dir));
    ASSERT_TRUE(server);
    Clients c(server->address());
    ASSERT_EQ(Upload(*c.robot, "", {MakeSubmap("alpha", 0), MakeSubmap("alpha", 1),
                                    MakeSubmap("alpha", 2)})
                  .acks.size(),
              3u);
    server->WaitUntilIdle();
  }
  auto store = SubmapStore::Open(dir.file("data"));
  ASSERT_TRUE(store.ok()) << store.status();
  auto first = (*store)->PutFirstSubmap("beta", MakeSubmap("beta", 0).SerializeAsString());
  ASSERT_TRUE(first.ok()) << first.status();
  for (int64_t i = 1; i < 5; ++i) {
    ASSERT_TRUE((*store)->PutSubmap(first->first, i, MakeSubmap("beta", i).SerializeAsString()).ok());
  }
}

TEST(MapServerTest, ServesOnceTheDecidedSubmapsAreRestoredWhileTheBacklogIsSearched) {
  TempDir dir;
  StoreBehindABacklog(dir);
  // The graph's search is held: before the fix the server waited for it to serve.
  std::promise<void> release;
  std::shared_future<void> released = release.get_future().share();
  std::atomic<int> held{0};
  ServerOptions options = Options(dir);
  options.before_add_submap = [released, &held](const core::SubmapId&) {
    ++held;
    released.wait();
  };
  std::future<absl::StatusOr<std::unique_ptr<MapServer>>> starting =
      std::async(std::launch::async, [&options] { return MapServer::Start(options); });
  if (starting.wait_for(std::chrono::seconds(30)) != std::future_status::ready) {
    release.set_value();
    FAIL() << "not serving while the backlog's search is held";
  }
  absl::StatusOr<std::unique_ptr<MapServer>> server = starting.get();
  ASSERT_TRUE(server.ok()) << server.status();
  HealthProbeOptions probe;
  probe.address = (*server)->address();
  EXPECT_TRUE(ProbeHealth(probe).ok());
  EXPECT_EQ((*server)->worker().stats().restored, 3);
  Clients c((*server)->address());
  adit::v1::ListRobotsResponse robots = ListRobots(c);
  ASSERT_EQ(robots.robots_size(), 2);
  EXPECT_EQ(robots.robots(0).submaps_in_graph(), 3);
  EXPECT_EQ(robots.robots(0).submaps_queued(), 0);
  EXPECT_EQ(robots.robots(1).submaps(), 5);
  EXPECT_EQ(robots.robots(1).submaps_in_graph(), 0);
  EXPECT_EQ(robots.robots(1).submaps_queued(), 5);  // queued, or being added (held)
  EXPECT_EQ(robots.submaps_queued(), 5);
  {  // Reads are served from the restored graph.
    adit::v1::GetMapRequest request;
    request.set_robot("alpha");
    adit::v1::GetMapResponse map;
    auto ctx = Context("");
    ASSERT_TRUE(c.map->GetMap(ctx.get(), request, &map).ok());
    EXPECT_GT(map.geometry().width(), 0);
  }
  // An upload meanwhile is stored (durable) and acknowledged, and joins the backlog.
  const testing::UploadResult up = Upload(*c.robot, "", {MakeSubmap("beta", 5)});
  ASSERT_EQ(up.acks.size(), 1u);
  EXPECT_EQ(up.acks[0].code(), 0) << up.acks[0].message();
  EXPECT_EQ((*server)->store().NextIndex(1), 6);
  EXPECT_EQ(ListRobots(c).robots(1).submaps_queued(), 6);
  {  // The live view shows the backlog.
    adit::v1::WatchMapRequest request;
    auto ctx = Context("");
    auto reader = c.map->WatchMap(ctx.get(), request);
    adit::v1::WatchMapUpdate update;
    ASSERT_TRUE(reader->Read(&update));
    EXPECT_EQ(update.submaps_queued(), 6);
    ctx->TryCancel();
    while (reader->Read(&update)) {
    }
    reader->Finish().IgnoreError();
  }
  EXPECT_GE(held.load(), 1);
  release.set_value();
  (*server)->WaitUntilIdle();
  robots = ListRobots(c);
  EXPECT_EQ(robots.robots(1).submaps_in_graph(), 6);
  EXPECT_EQ(robots.robots(1).submaps_queued(), 0);
  EXPECT_EQ(robots.submaps_queued(), 0);
}

// --- salvage ---------------------------------------------------------------------------------

// Runs `sql` on the store of `dir` (no server open).
void ExecOnStore(const TempDir& dir, const std::string& sql) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open((dir.file("data") + "/adit.sqlite3").c_str(), &db), SQLITE_OK);
  char* error = nullptr;
  EXPECT_EQ(sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &error), SQLITE_OK)
      << (error ? error : "");
  sqlite3_free(error);
  sqlite3_close(db);
}

TEST(MapServerTest, DamagedSubmapsRefuseTheStartUnlessSalvageQuarantinesThem) {
  TempDir dir;
  {
    auto server = StartServer(Options(dir));
    ASSERT_TRUE(server);
    Clients c(server->address());
    ASSERT_EQ(Upload(*c.robot, "", {MakeSubmap("alpha", 0), MakeSubmap("alpha", 1),
                                    MakeSubmap("alpha", 2), MakeSubmap("beta", 0),
                                    MakeSubmap("beta", 1), MakeSubmap("gamma", 0),
                                    MakeSubmap("gamma", 1)})
                  .acks.size(),
              7u);
    server->WaitUntilIdle();
  }
  // alpha/2: bytes that do not parse (no checksum: a row of an older schema); beta/0: a flipped
  // byte (checksum mismatch).
  ExecOnStore(dir, "UPDATE submaps SET bytes = X'FFFFFFFF', crc32 = NULL WHERE robot = 0 AND idx = 2;"
                   "UPDATE submaps SET bytes = CAST(bytes || X'00' AS BLOB) WHERE robot = 1 AND idx = 0;");
  auto refused = MapServer::Start(Options(dir));
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kDataLoss);
  EXPECT_THAT(std::string(refused.status().message()), HasSubstr("stored submap 0/2"));
  EXPECT_THAT(std::string(refused.status().message()), HasSubstr("--salvage"));

  ServerOptions options = Options(dir);
  options.salvage = true;
  ::testing::internal::CaptureStderr();
  auto server = MapServer::Start(options);
  const std::string err = ::testing::internal::GetCapturedStderr();
  ASSERT_TRUE(server.ok()) << server.status();
  EXPECT_EQ((*server)->quarantined_submaps(), 2);
  EXPECT_THAT(err, HasSubstr("quarantined submap alpha/2 (robot id 0): "));
  EXPECT_THAT(err, HasSubstr("quarantined submap beta/0 (robot id 1): checksum mismatch"));
  EXPECT_THAT(err, HasSubstr("2 damaged submaps moved to the quarantine table"));
  absl::StatusOr<std::vector<DamagedSubmap>> quarantined = (*server)->store().Quarantined();
  ASSERT_TRUE(quarantined.ok()) << quarantined.status();
  ASSERT_EQ(quarantined->size(), 2u);
  EXPECT_EQ((*quarantined)[0].robot, 0);
  EXPECT_EQ((*quarantined)[0].index, 2);
  EXPECT_EQ((*quarantined)[1].robot, 1);
  EXPECT_EQ((*quarantined)[1].index, 0);
  EXPECT_EQ((*server)->store().submap_count(), 5);
  // The rest is restored in one batch; beta/1 cannot chain past beta/0 (refused).
  (*server)->WaitUntilIdle();
  EXPECT_EQ((*server)->worker().stats().restored, 4);
  EXPECT_EQ((*server)->worker().stats().failed, 1);
  Clients c((*server)->address());
  adit::v1::ListRobotsResponse robots = ListRobots(c);
  ASSERT_EQ(robots.robots_size(), 3);
  EXPECT_EQ(robots.robots(0).submaps_in_graph(), 2);
  EXPECT_EQ(robots.robots(1).submaps_in_graph(), 0);
  EXPECT_EQ(robots.robots(2).submaps_in_graph(), 2);  // gamma intact
  EXPECT_EQ(robots.robots(0).submaps(), 3);  // the quarantined index stays taken
  server->reset();

  // Started again without --salvage: nothing is damaged any more; a resend of a quarantined
  // index is refused naming the quarantine.
  server = MapServer::Start(Options(dir));
  ASSERT_TRUE(server.ok()) << server.status();
  EXPECT_EQ((*server)->worker().stats().restored, 4);  // the batch still stops at the quarantine
  Clients again((*server)->address());
  const testing::UploadResult resent = Upload(*again.robot, "", {MakeSubmap("alpha", 2)});
  ASSERT_EQ(resent.acks.size(), 1u);
  EXPECT_NE(resent.acks[0].code(), 0);
  EXPECT_THAT(resent.acks[0].message(), HasSubstr("quarantined"));
}

TEST(MapServerTest, TheWebPagesUrlIsPrintedAtOnceNotAfterTheRestore) {
  TempDir dir;
  StoreThroughAServer(dir, {MakeSubmap("alpha", 0)});
  std::promise<void> release;
  ServerOptions options = Options(dir);
  std::shared_future<void> released = release.get_future().share();
  options.before_restore = [released] { released.wait(); };
  options.announce = true;
  options.http_listen = "127.0.0.1:0";
  ::testing::internal::CaptureStdout();
  absl::StatusOr<std::unique_ptr<MapServer>> server = MapServer::Create(options);
  const std::string out = ::testing::internal::GetCapturedStdout();
  ASSERT_TRUE(server.ok()) << server.status();
  EXPECT_THAT(out, HasSubstr("adit-server: web page on " + (*server)->web()->url()));
  EXPECT_THAT(out, HasSubstr("answer 503 until the restore is done"));
  ::testing::internal::CaptureStdout();
  release.set_value();
  EXPECT_TRUE((*server)->WaitUntilReady().ok());
  const std::string ready = ::testing::internal::GetCapturedStdout();
  EXPECT_THAT(ready, HasSubstr("adit-server listening on"));
  EXPECT_THAT(ready, ::testing::Not(HasSubstr("web page on")));  // said once
}

}  // namespace
}  // namespace adit::server
