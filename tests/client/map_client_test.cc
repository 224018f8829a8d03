// MapClient queries against an in-process fake MapService: requests carry the token, a deadline
// and every query field; answers are converted to core types; server errors keep their gRPC code
// and message; the graph converts to g2o with dense ids and active constraints only.
#include "client/map_client.h"

#include <condition_variable>
#include <mutex>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/g2o_io.h"
#include "tests/client/fake_services.h"

namespace adit::client {
namespace {

using ::adit::client::testing::CheckAuth;
using ::adit::client::testing::FakeServer;
using ::testing::HasSubstr;

MapQuery Query(MapFormat format, const std::string& robot = "") {
  MapQuery query;
  query.format = format;
  query.robot = robot;
  return query;
}

void SetPose(v1::Pose2* p, double x, double y, double th) {
  p->set_x_m(x);
  p->set_y_m(y);
  p->set_theta_rad(th);
}

class FakeMapService final : public v1::MapService::Service {
 public:
  grpc::Status GetMap(grpc::ServerContext* context, const v1::GetMapRequest* request,
                      v1::GetMapResponse* response) override {
    if (grpc::Status s = CheckAuth(context); !s.ok()) return s;
    {
      std::lock_guard<std::mutex> lock(mu);
      last_map_request = *request;
      deadline_left_s = std::chrono::duration<double>(context->deadline() -
                                                      std::chrono::system_clock::now())
                            .count();
    }
    if (request->robot() == "ghost") {
      return grpc::Status(grpc::StatusCode::NOT_FOUND, "robot: 'ghost' is not known");
    }
    if (request->robot() == "slow") {
      // Blocks until the client's deadline cancels the call (or the test ends).
      std::unique_lock<std::mutex> lock(mu);
      cv.wait_for(lock, std::chrono::seconds(20), [&] { return context->IsCancelled() || release; });
      return grpc::Status(grpc::StatusCode::UNAVAILABLE, "too late");
    }
    response->set_version(42);
    response->add_robots("a");
    response->add_robots("b");
    response->set_component("a");
    v1::GridGeometry* g = response->mutable_geometry();
    g->set_resolution_m(0.1);
    g->set_origin_x_m(-1.0);
    g->set_origin_y_m(-2.0);
    g->set_width(3);
    g->set_height(2);
    if (request->format() == v1::MAP_FORMAT_GRID) {
      *response->mutable_grid()->mutable_geometry() = *g;
      // 0 unknown, 1 = p 0, 255 = p 1, 128 = p 0.5
      response->mutable_grid()->set_cells(std::string("\x00\x01\xff\x80\x01\x01", 6));
    } else {
      response->set_image(request->format() == v1::MAP_FORMAT_PNG ? "png-bytes" : "pgm-bytes");
    }
    return grpc::Status::OK;
  }

  grpc::Status GetTrajectories(grpc::ServerContext* context,
                               const v1::GetTrajectoriesRequest* request,
                               v1::GetTrajectoriesResponse* response) override {
    if (grpc::Status s = CheckAuth(context); !s.ok()) return s;
    response->set_version(5);
    for (const std::string& robot : request->robots()) {
      v1::Trajectory* t = response->add_trajectories();
      t->set_robot(robot);
      t->set_component("a");
      t->add_joined_with(robot == "a" ? "b" : "a");
      for (int i = 0; i < 3; ++i) {
        v1::TimedPose2* p = t->add_poses();
        p->set_time_s(10.0 + i);
        SetPose(p->mutable_pose(), i, 2.0 * i, 0.1 * i);
      }
      v1::TimedPose2* sp = t->add_submap_poses();
      sp->set_time_s(10.0);
      SetPose(sp->mutable_pose(), 0, 0, 0);
    }
    return grpc::Status::OK;
  }

  grpc::Status GetGraph(grpc::ServerContext* context, const v1::GetGraphRequest*,
                        v1::GetGraphResponse* response) override {
    if (grpc::Status s = CheckAuth(context); !s.ok()) return s;
    response->set_version(9);
    response->set_final_chi2(1.5);
    // Nodes out of order on purpose: b/0, a/1, a/0.
    const std::vector<std::tuple<std::string, int64_t, double>> nodes = {
        {"b", 0, 10.0}, {"a", 1, 1.0}, {"a", 0, 0.0}};
    for (const auto& [robot, index, x] : nodes) {
      v1::GraphNode* n = response->add_nodes();
      n->set_robot(robot);
      n->set_index(index);
      n->set_component("a");
      SetPose(n->mutable_pose(), x, 0.5, 0.25);
    }
    auto add = [&](int64_t id, std::string fr, int64_t fi, std::string tr, int64_t ti,
                   v1::ConstraintStatus status) {
      v1::GraphConstraint* c = response->add_constraints();
      c->set_id(id);
      c->set_from_robot(fr);
      c->set_from_index(fi);
      c->set_to_robot(tr);
      c->set_to_index(ti);
      SetPose(c->mutable_from_to(), 1.0, 0.0, 0.0);
      const double info[9] = {100, 1, 2, 1, 200, 3, 2, 3, 300};
      for (double v : info) c->mutable_information()->add_values(v);
      c->set_type(id == 0 ? v1::CONSTRAINT_TYPE_SEQUENTIAL : v1::CONSTRAINT_TYPE_INTER_ROBOT);
      c->set_status(status);
    };
    add(0, "a", 0, "a", 1, v1::CONSTRAINT_STATUS_ACTIVE);
    add(1, "a", 1, "b", 0, v1::CONSTRAINT_STATUS_ACTIVE);
    add(2, "a", 0, "b", 0, v1::CONSTRAINT_STATUS_REJECTED);
    return grpc::Status::OK;
  }

  grpc::Status ListRobots(grpc::ServerContext* context, const v1::ListRobotsRequest*,
                          v1::ListRobotsResponse* response) override {
    if (grpc::Status s = CheckAuth(context); !s.ok()) return s;
    v1::RobotInfo* r = response->add_robots();
    r->set_robot("a");
    r->set_robot_id(0);
    r->set_submaps(2);
    r->set_component("a");
    r->add_joined_with("b");
    return grpc::Status::OK;
  }

  std::mutex mu;
  std::condition_variable cv;
  bool release = false;
  v1::GetMapRequest last_map_request;
  double deadline_left_s = 0;
};

class MapClientTest : public ::testing::Test {
 protected:
  void SetUp() override {
    server_ = std::make_unique<FakeServer>(std::vector<grpc::Service*>{&service_});
    ASSERT_TRUE(server_->ok());
    options_.server = server_->address();
    options_.token = ::adit::client::testing::kToken;
    options_.rpc_timeout_s = 5;
    auto client = MapClient::Connect(options_);
    ASSERT_TRUE(client.ok()) << client.status();
    client_ = std::move(*client);
  }
  void TearDown() override {
    {
      std::lock_guard<std::mutex> lock(service_.mu);
      service_.release = true;
    }
    service_.cv.notify_all();
    server_.reset();
  }

  FakeMapService service_;
  std::unique_ptr<FakeServer> server_;
  ClientOptions options_;
  std::unique_ptr<MapClient> client_;
};

TEST_F(MapClientTest, GridMapArrivesAsOccupancyGridWithQueryFieldsAndDeadline) {
  MapQuery query;
  query.resolution_m = 0.1;
  query.region = Region{-1, -2, 3, 4};
  query.robot = "a";
  absl::StatusOr<MapResult> map = client_->GetMap(query);
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_EQ(map->version, 42u);
  EXPECT_EQ(map->robots, (std::vector<std::string>{"a", "b"}));
  EXPECT_EQ(map->component, "a");
  EXPECT_EQ(map->geometry.width, 3);
  EXPECT_EQ(map->geometry.height, 2);
  EXPECT_DOUBLE_EQ(map->geometry.origin_m.y(), -2.0);
  absl::StatusOr<core::OccupancyGrid> grid = map->ToOccupancyGrid();
  ASSERT_TRUE(grid.ok()) << grid.status();
  EXPECT_FALSE(grid->IsKnown(0, 0));
  EXPECT_NEAR(grid->Probability(1, 0), 0.0, 1e-3);
  EXPECT_NEAR(grid->Probability(2, 0), 1.0, 1e-3);
  EXPECT_NEAR(grid->Probability(0, 1), 0.5, 1e-2);
  std::lock_guard<std::mutex> lock(service_.mu);
  EXPECT_EQ(service_.last_map_request.format(), v1::MAP_FORMAT_GRID);
  EXPECT_TRUE(service_.last_map_request.has_region());
  EXPECT_DOUBLE_EQ(service_.last_map_request.region_max_y_m(), 4.0);
  EXPECT_DOUBLE_EQ(service_.last_map_request.resolution_m(), 0.1);
  EXPECT_EQ(service_.last_map_request.robot(), "a");
  EXPECT_GT(service_.deadline_left_s, 0.0);  // every unary call has a deadline
  EXPECT_LE(service_.deadline_left_s, 5.1);  // gRPC rounds the wire timeout up slightly
}

TEST_F(MapClientTest, EncodedMapIsReturnedAsBytes) {
  absl::StatusOr<MapResult> map = client_->GetMap(Query(MapFormat::kPng));
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_EQ(map->image, "png-bytes");
  EXPECT_EQ(map->geometry.width, 3);
  map = client_->GetMap(Query(MapFormat::kPgm));
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_EQ(map->image, "pgm-bytes");
}

TEST_F(MapClientTest, ServerErrorKeepsItsCodeAndMessage) {
  absl::StatusOr<MapResult> map = client_->GetMap(Query(MapFormat::kGrid, "ghost"));
  ASSERT_FALSE(map.ok());
  EXPECT_EQ(map.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(map.status().message()), HasSubstr("'ghost' is not known"));
}

TEST_F(MapClientTest, SlowAnswerFailsWithDeadlineExceeded) {
  ClientOptions options = options_;
  options.rpc_timeout_s = 0.2;
  auto client = MapClient::Connect(options);
  ASSERT_TRUE(client.ok());
  absl::StatusOr<MapResult> map = (*client)->GetMap(Query(MapFormat::kGrid, "slow"));
  ASSERT_FALSE(map.ok());
  EXPECT_EQ(map.status().code(), absl::StatusCode::kDeadlineExceeded);
}

TEST_F(MapClientTest, MissingTokenIsUnauthenticated) {
  ClientOptions options = options_;
  options.token.clear();
  auto client = MapClient::Connect(options);
  ASSERT_TRUE(client.ok());
  absl::StatusOr<GraphResult> graph = (*client)->GetGraph();
  ASSERT_FALSE(graph.ok());
  EXPECT_EQ(graph.status().code(), absl::StatusCode::kUnauthenticated);
}

TEST_F(MapClientTest, TrajectoriesArePerScanTimedPoses) {
  absl::StatusOr<TrajectoriesResult> result = client_->GetTrajectories({"a", "b"});
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->version, 5u);
  ASSERT_EQ(result->trajectories.size(), 2u);
  EXPECT_EQ(result->trajectories[1].robot, "b");
  EXPECT_EQ(result->trajectories[1].component, "a");
  EXPECT_EQ(result->trajectories[1].joined_with, std::vector<std::string>{"a"});
  ASSERT_EQ(result->trajectories[0].scan_poses.size(), 3u);
  EXPECT_DOUBLE_EQ(result->trajectories[0].scan_poses[2].time_s, 12.0);
  EXPECT_DOUBLE_EQ(result->trajectories[0].scan_poses[2].pose.y(), 4.0);
  EXPECT_EQ(result->trajectories[0].submap_poses.size(), 1u);
}

TEST_F(MapClientTest, GraphConvertsToG2oWithDenseIdsAndActiveEdgesOnly) {
  absl::StatusOr<GraphResult> graph = client_->GetGraph();
  ASSERT_TRUE(graph.ok()) << graph.status();
  EXPECT_EQ(graph->version, 9u);
  ASSERT_EQ(graph->nodes.size(), 3u);
  EXPECT_EQ(graph->nodes[0].component, "a");
  ASSERT_EQ(graph->constraints.size(), 3u);
  EXPECT_EQ(graph->constraints[1].type, ConstraintType::kInterRobot);
  EXPECT_EQ(graph->constraints[2].status, ConstraintStatus::kRejected);
  EXPECT_DOUBLE_EQ(graph->constraints[0].information(1, 2), 3.0);

  std::vector<std::pair<std::string, int64_t>> first;
  absl::StatusOr<core::PoseGraphFile> file = ToPoseGraphFile(*graph, &first);
  ASSERT_TRUE(file.ok()) << file.status();
  // (robot, index) order: a/0 -> 0, a/1 -> 1, b/0 -> 2.
  ASSERT_EQ(file->vertices.size(), 3u);
  EXPECT_DOUBLE_EQ(file->vertices.at(0).x(), 0.0);
  EXPECT_DOUBLE_EQ(file->vertices.at(1).x(), 1.0);
  EXPECT_DOUBLE_EQ(file->vertices.at(2).x(), 10.0);
  ASSERT_EQ(file->edges.size(), 2u);  // the rejected one is left out
  EXPECT_EQ(file->edges[0].from, 0);
  EXPECT_EQ(file->edges[0].to, 1);
  EXPECT_EQ(file->edges[1].from, 1);
  EXPECT_EQ(file->edges[1].to, 2);
  EXPECT_DOUBLE_EQ(file->edges[1].information(2, 2), 300.0);
  EXPECT_EQ(first, (std::vector<std::pair<std::string, int64_t>>{{"a", 0}, {"b", 2}}));
}

TEST(MapClientGraphTest, ActiveConstraintToMissingNodeIsAnError) {
  GraphResult graph;
  graph.nodes.push_back({"a", 0, core::Pose2(), "a"});
  GraphConstraint c;
  c.from_robot = "a";
  c.to_robot = "a";
  c.to_index = 1;
  c.status = ConstraintStatus::kActive;
  graph.constraints.push_back(c);
  EXPECT_EQ(ToPoseGraphFile(graph).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST_F(MapClientTest, RobotsAreListed) {
  absl::StatusOr<std::vector<RobotInfo>> robots = client_->ListRobots();
  ASSERT_TRUE(robots.ok()) << robots.status();
  ASSERT_EQ(robots->size(), 1u);
  EXPECT_EQ((*robots)[0].submaps, 2);
  EXPECT_EQ((*robots)[0].component, "a");
  EXPECT_EQ((*robots)[0].joined_with, std::vector<std::string>{"b"});
}

RobotTrajectory Trajectory(const std::string& robot, const std::string& component, int submaps,
                           std::vector<double> times_s) {
  RobotTrajectory t;
  t.robot = robot;
  t.component = component;
  t.submap_poses.resize(size_t(submaps));
  for (double time_s : times_s) t.scan_poses.push_back({time_s, core::Pose2(time_s, 0, 0)});
  return t;
}

TEST(MapClientComponentTest, LargestComponentByItsSubmapsAndItsTrajectoriesMergedByTime) {
  TrajectoriesResult result;
  EXPECT_EQ(LargestComponent(result), "");
  // Robot id order: a (alone, 3 submaps), b and d (joined, 2 + 2), c (alone, 0).
  result.trajectories = {Trajectory("a", "a", 3, {1, 2, 3}), Trajectory("b", "b", 2, {2.5, 4}),
                         Trajectory("c", "c", 0, {}), Trajectory("d", "b", 2, {0.5, 2.5, 5})};
  EXPECT_EQ(LargestComponent(result), "b");
  const ComponentTrajectory merged = MergeComponent(result, "b");
  EXPECT_EQ(merged.robots, (std::vector<std::string>{"b", "d"}));
  std::vector<double> times;
  for (const core::TimedPose2& p : merged.scan_poses) times.push_back(p.time_s);
  EXPECT_EQ(times, (std::vector<double>{0.5, 2.5, 2.5, 4, 5}));
  EXPECT_TRUE(MergeComponent(result, "nobody").scan_poses.empty());
  // A tie goes to the component listed first (the smaller root robot id).
  result.trajectories[0].submap_poses.resize(4);
  EXPECT_EQ(LargestComponent(result), "a");
}

TEST(MapClientOptionsTest, BadAddressAndMissingCertificateAreRefused) {
  ClientOptions options;
  options.server = "localhost";
  EXPECT_EQ(MapClient::Connect(options).status().code(), absl::StatusCode::kInvalidArgument);
  options.server = "127.0.0.1:1";
  options.tls_root_cert_file = "/nonexistent/ca.pem";
  EXPECT_EQ(MapClient::Connect(options).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(MapClientOptionsTest, UnreachableServerIsUnavailable) {
  // Find a free port, then close it again: nothing listens there.
  int port;
  {
    FakeMapService service;
    ::adit::client::testing::FakeServer probe({&service});
    ASSERT_TRUE(probe.ok());
    port = probe.port();
  }
  ClientOptions options;
  options.server = "127.0.0.1:" + std::to_string(port);
  options.rpc_timeout_s = 5;
  auto client = MapClient::Connect(options);
  ASSERT_TRUE(client.ok());
  EXPECT_EQ((*client)->RegisterRobot("r").status().code(), absl::StatusCode::kUnavailable);
}

}  // namespace
}  // namespace adit::client
