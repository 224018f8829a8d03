// The client library against the real in-process MapServer (server/map_server.h) on 127.0.0.1
// port 0 with a temporary data directory: upload, flush, then the graph has every node, the map
// is a non-empty grid, trajectories are per scan; a resend is a duplicate, not a second copy; a
// malformed submap is refused naming the field; a restarted server (same port and data) ends with
// every submap; TLS with the test certificate; the map get / graph get / trajectory get commands
// on its answers, for one robot and for a component of two.
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <set>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "client/map_client.h"
#include "client/submap_uploader.h"
#include "core/trajectory_io.h"
#include "server/graph_worker.h"
#include "server/map_server.h"
#include "server/submap_store.h"
#include "tests/client/run_command.h"
#include "testing/source_dir.h"

namespace adit::client {
namespace {

using ::testing::HasSubstr;

constexpr char kRobot[] = "e2e-bot";
constexpr int kScansPerSubmap = 3;

// A 40 x 20 cell submap (2 m x 1 m at 5 cm) with a wall along its top row, free space below.
core::Submap MakeSubmap(int64_t index) {
  core::Submap s;
  s.id.index = index;
  s.first_scan_time_s = 10.0 * double(index);
  s.last_scan_time_s = s.first_scan_time_s + 1.0;
  s.grid_geometry.resolution_m = 0.05;
  s.grid_geometry.origin_m = {-1.0, -0.5};
  s.grid_geometry.width = 40;
  s.grid_geometry.height = 20;
  std::vector<uint8_t> cells(40 * 20, 0);
  for (int y = 0; y < 20; ++y) {
    for (int x = 0; x < 40; ++x) cells[y * 40 + x] = (y == 19) ? 250 : (y > 5 ? 20 : 0);
  }
  s.grid_cells = core::GridCells(cells);
  for (int x = 0; x < 40; ++x) s.points.push_back({float(-1.0 + 0.05 * x), 0.47f});
  for (int k = 0; k < kScansPerSubmap; ++k) {
    s.scan_poses.push_back({s.first_scan_time_s + 0.5 * k, core::Pose2(0.3 * k, 0, 0)});
  }
  s.previous_from_this = index == 0 ? core::Pose2() : core::Pose2(1.0, 0.0, 0.02);
  s.covariance = Eigen::Matrix3d::Identity() * 0.01;
  s.local_pose = core::Pose2(1.0 * double(index), 0, 0.02 * double(index));
  return s;
}

class ClientServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    data_dir_ = std::filesystem::temp_directory_path() /
                ("adit_client_e2e_" + std::to_string(getpid()) + "_" +
                 ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(data_dir_);
    StartServer("127.0.0.1:0");
  }
  void TearDown() override {
    server_.reset();
    std::filesystem::remove_all(data_dir_);
  }
  // Without the loop-closure search robots join only by a constraint the test adds.
  void StartServer(const std::string& listen, bool search_loop_closures = true) {
    server::ServerOptions options;
    options.data_dir = data_dir_.string();
    options.listen_address = listen;
    options.announce = false;
    options.map_builder.search_loop_closures = search_loop_closures;
    auto server = server::MapServer::Start(options);
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = std::move(*server);
  }
  void StartTlsServer() {
    server::ServerOptions options;
    options.data_dir = data_dir_.string();
    options.listen_address = "127.0.0.1:0";
    options.announce = false;
    options.tls_cert_file = std::string(ADIT_SOURCE_DIR) + "/data/test/tls/server.crt";
    options.tls_key_file = std::string(ADIT_SOURCE_DIR) + "/data/test/tls/server.key";
    auto server = server::MapServer::Start(options);
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = std::move(*server);
  }
  ClientOptions Options() const {
    ClientOptions options;
    options.server = server_->address();  // no tokens file: loopback clients, no token
    options.rpc_timeout_s = 10;
    options.min_reconnect_backoff_s = 0.01;
    options.max_reconnect_backoff_s = 0.1;
    return options;
  }
  static UploaderOptions Fast() {
    UploaderOptions options;
    options.initial_backoff_s = 0.01;
    options.max_backoff_s = 0.1;
    options.patience_s = 20;
    return options;
  }

  std::filesystem::path data_dir_;
  std::unique_ptr<server::MapServer> server_;
};

TEST_F(ClientServerTest, UploadedSubmapsAppearInGraphMapAndTrajectories) {
  auto client = MapClient::Connect(Options());
  ASSERT_TRUE(client.ok()) << client.status();
  auto uploader = (*client)->OpenUploader(kRobot, Fast());
  ASSERT_TRUE(uploader.ok()) << uploader.status();
  EXPECT_EQ((*uploader)->registration().next_submap_index, 0);
  constexpr int kCount = 8;
  for (int i = 0; i < kCount; ++i) ASSERT_TRUE((*uploader)->Send(MakeSubmap(i)).ok());
  const absl::Status flushed = (*uploader)->Flush(20);
  ASSERT_TRUE(flushed.ok()) << flushed;
  EXPECT_EQ((*uploader)->stats().acked, kCount);
  server_->WaitUntilIdle();

  absl::StatusOr<GraphResult> graph = (*client)->GetGraph();
  ASSERT_TRUE(graph.ok()) << graph.status();
  ASSERT_EQ(graph->nodes.size(), size_t(kCount));
  std::set<int64_t> indices;
  for (const GraphNode& node : graph->nodes) {
    EXPECT_EQ(node.robot, kRobot);
    indices.insert(node.index);
  }
  EXPECT_EQ(indices.size(), size_t(kCount));
  int sequential = 0;
  for (const GraphConstraint& c : graph->constraints) {
    if (c.type == ConstraintType::kSequential && c.status == ConstraintStatus::kActive) ++sequential;
  }
  EXPECT_EQ(sequential, kCount - 1);
  absl::StatusOr<core::PoseGraphFile> g2o = ToPoseGraphFile(*graph);
  ASSERT_TRUE(g2o.ok()) << g2o.status();
  EXPECT_EQ(g2o->vertices.size(), size_t(kCount));

  MapQuery query;
  query.format = MapFormat::kGrid;
  absl::StatusOr<MapResult> map = (*client)->GetMap(query);
  ASSERT_TRUE(map.ok()) << map.status();
  absl::StatusOr<core::OccupancyGrid> grid = map->ToOccupancyGrid();
  ASSERT_TRUE(grid.ok()) << grid.status();
  EXPECT_GT(grid->width(), 40);  // the chain spans several metres
  int known = 0, occupied = 0;
  for (int y = 0; y < grid->height(); ++y) {
    for (int x = 0; x < grid->width(); ++x) {
      if (!grid->IsKnown(x, y)) continue;
      ++known;
      if (grid->Probability(x, y) > 0.65) ++occupied;
    }
  }
  EXPECT_GT(known, 500);
  EXPECT_GT(occupied, 40);

  query.format = MapFormat::kPng;
  absl::StatusOr<MapResult> png = (*client)->GetMap(query);
  ASSERT_TRUE(png.ok()) << png.status();
  EXPECT_EQ(png->image.substr(1, 3), "PNG");

  absl::StatusOr<TrajectoriesResult> trajectories = (*client)->GetTrajectories({kRobot});
  ASSERT_TRUE(trajectories.ok()) << trajectories.status();
  ASSERT_EQ(trajectories->trajectories.size(), 1u);
  EXPECT_EQ(trajectories->trajectories[0].scan_poses.size(), size_t(kCount * kScansPerSubmap));

  absl::StatusOr<std::vector<RobotInfo>> robots = (*client)->ListRobots();
  ASSERT_TRUE(robots.ok()) << robots.status();
  ASSERT_EQ(robots->size(), 1u);
  EXPECT_EQ((*robots)[0].submaps, kCount);

  absl::StatusOr<core::Submap> stored = (*client)->GetSubmap(kRobot, 3);
  ASSERT_TRUE(stored.ok()) << stored.status();
  EXPECT_EQ(stored->grid_cells.Decode(), MakeSubmap(3).grid_cells.Decode());
  EXPECT_EQ(stored->scan_poses.size(), size_t(kScansPerSubmap));

  // The commands on the same server.
  using ::adit::client::testing::LastJsonLine;
  using ::adit::client::testing::RunAdit;
  const std::string pgm = (data_dir_ / "map.pgm").string();
  auto r = RunAdit("map get --server " + server_->address() + " --out " + pgm);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  nlohmann::json j = LastJsonLine(r.out);
  EXPECT_EQ(j.value("width", 0), grid->width());
  EXPECT_EQ(j.value("height", 0), grid->height());
  EXPECT_TRUE(std::filesystem::exists(data_dir_ / "map.yaml"));
  r = RunAdit("graph get --server " + server_->address() + " --out " +
              (data_dir_ / "graph.g2o").string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  j = LastJsonLine(r.out);
  EXPECT_EQ(j.value("vertices", 0), kCount);
  EXPECT_EQ(j.value("edges", 0), int(g2o->edges.size()));
}

TEST_F(ClientServerTest, TlsClientTrustingTheCertificateUploadsAndPlainClientCannot) {
  server_.reset();
  StartTlsServer();
  ClientOptions options = Options();
  options.tls_root_cert_file = std::string(ADIT_SOURCE_DIR) + "/data/test/tls/server.crt";
  auto client = MapClient::Connect(options);
  ASSERT_TRUE(client.ok()) << client.status();
  auto uploader = (*client)->OpenUploader(kRobot, Fast());
  ASSERT_TRUE(uploader.ok()) << uploader.status();
  for (int i = 0; i < 2; ++i) ASSERT_TRUE((*uploader)->Send(MakeSubmap(i)).ok());
  ASSERT_TRUE((*uploader)->Flush(20).ok());
  server_->WaitUntilIdle();
  absl::StatusOr<GraphResult> graph = (*client)->GetGraph();
  ASSERT_TRUE(graph.ok()) << graph.status();
  EXPECT_EQ(graph->nodes.size(), 2u);

  ClientOptions plain = Options();
  plain.rpc_timeout_s = 2;
  auto plain_client = MapClient::Connect(plain);
  ASSERT_TRUE(plain_client.ok());
  EXPECT_FALSE((*plain_client)->GetGraph().ok());
}

TEST_F(ClientServerTest, ResendIsAcknowledgedAsDuplicateAndMalformedSubmapIsRefused) {
  auto client = MapClient::Connect(Options());
  ASSERT_TRUE(client.ok()) << client.status();
  {
    auto uploader = (*client)->OpenUploader(kRobot, Fast());
    ASSERT_TRUE(uploader.ok()) << uploader.status();
    for (int i = 0; i < 3; ++i) ASSERT_TRUE((*uploader)->Send(MakeSubmap(i)).ok());
    ASSERT_TRUE((*uploader)->Flush(20).ok());
  }
  // A robot that restarts and resends its last submap: acknowledged, not stored twice.
  auto uploader = (*client)->OpenUploader(kRobot, Fast());
  ASSERT_TRUE(uploader.ok()) << uploader.status();
  EXPECT_EQ((*uploader)->registration().next_submap_index, 3);
  ASSERT_TRUE((*uploader)->Send(MakeSubmap(2)).ok());
  ASSERT_TRUE((*uploader)->Flush(20).ok());
  EXPECT_EQ((*uploader)->stats().duplicates, 1);

  core::Submap bad = MakeSubmap(3);
  bad.covariance(0, 1) = 5.0;  // not symmetric
  ASSERT_TRUE((*uploader)->Send(bad).ok());
  const absl::Status flushed = (*uploader)->Flush(20);
  EXPECT_EQ(flushed.code(), absl::StatusCode::kInvalidArgument) << flushed;
  EXPECT_THAT(std::string(flushed.message()), HasSubstr("covariance"));
  absl::StatusOr<std::vector<RobotInfo>> robots = (*client)->ListRobots();
  ASSERT_TRUE(robots.ok());
  ASSERT_EQ(robots->size(), 1u);
  EXPECT_EQ((*robots)[0].submaps, 3);
}

TEST_F(ClientServerTest, RestartedServerEndsWithEverySubmap) {
  auto client = MapClient::Connect(Options());
  ASSERT_TRUE(client.ok()) << client.status();
  auto uploader = (*client)->OpenUploader(kRobot, Fast());
  ASSERT_TRUE(uploader.ok()) << uploader.status();
  for (int i = 0; i < 4; ++i) ASSERT_TRUE((*uploader)->Send(MakeSubmap(i)).ok());
  ASSERT_TRUE((*uploader)->Flush(20).ok());
  const std::string address = server_->address();
  server_.reset();  // the server goes away
  for (int i = 4; i < 8; ++i) ASSERT_TRUE((*uploader)->Send(MakeSubmap(i)).ok());
  StartServer(address);  // and comes back on the same port with the same data
  const absl::Status flushed = (*uploader)->Flush(20);
  ASSERT_TRUE(flushed.ok()) << flushed;
  EXPECT_GE((*uploader)->stats().reconnects, 1);
  EXPECT_EQ((*uploader)->stats().server_next_index, 4);
  server_->WaitUntilIdle();
  absl::StatusOr<GraphResult> graph = (*client)->GetGraph();
  ASSERT_TRUE(graph.ok()) << graph.status();
  EXPECT_EQ(graph->nodes.size(), 8u);
}

TEST_F(ClientServerTest, TrajectoryGetWritesOneComponentOrOneRobotAndRefusesAnUnknownRobot) {
  using ::adit::client::testing::LastJsonLine;
  using ::adit::client::testing::RunAdit;
  server_.reset();
  StartServer("127.0.0.1:0", /*search_loop_closures=*/false);
  auto client = MapClient::Connect(Options());
  ASSERT_TRUE(client.ok()) << client.status();
  // kRobot: 4 submaps; "other": 2, each in its own frame (two components).
  for (const auto& [robot, count] : {std::pair{std::string(kRobot), 4}, std::pair{std::string("other"), 2}}) {
    auto uploader = (*client)->OpenUploader(robot, Fast());
    ASSERT_TRUE(uploader.ok()) << uploader.status();
    for (int i = 0; i < count; ++i) ASSERT_TRUE((*uploader)->Send(MakeSubmap(i)).ok());
    ASSERT_TRUE((*uploader)->Flush(20).ok());
  }
  server_->WaitUntilIdle();
  const std::string server = "--server " + server_->address();

  // Without --robot: the component with the most submaps, kRobot's alone.
  const std::filesystem::path all = data_dir_ / "all.txt";
  auto r = RunAdit("trajectory get " + server + " --out " + all.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  nlohmann::json j = LastJsonLine(r.out);
  EXPECT_EQ(j["robots"], nlohmann::json({kRobot}));
  EXPECT_EQ(j.value("component", ""), kRobot);
  EXPECT_EQ(j.value("poses", 0), 4 * kScansPerSubmap);
  EXPECT_EQ(j.value("out", ""), all.string());
  EXPECT_GT(j.value("version", 0), 0);
  auto text = core::ReadTrajectoryText(all.string());
  ASSERT_TRUE(text.ok()) << text.status();
  EXPECT_EQ(text->size(), size_t(4 * kScansPerSubmap));

  // --robot: that robot's trajectory; .tum writes TUM.
  const std::filesystem::path other = data_dir_ / "other.tum";
  r = RunAdit("trajectory get " + server + " --robot other --out " + other.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  j = LastJsonLine(r.out);
  EXPECT_EQ(j["robots"], nlohmann::json({"other"}));
  EXPECT_EQ(j.value("component", ""), "other");
  EXPECT_EQ(j["joined_with"], nlohmann::json::array());
  EXPECT_EQ(j.value("format", ""), "tum");
  auto tum = core::ReadTrajectoryTum(other.string());
  ASSERT_TRUE(tum.ok()) << tum.status();
  EXPECT_EQ(tum->size(), size_t(2 * kScansPerSubmap));

  // An unknown robot: a one-line error naming the flag, no file.
  const std::filesystem::path none = data_dir_ / "none.txt";
  r = RunAdit("trajectory get " + server + " --robot nobody --out " + none.string());
  EXPECT_NE(r.exit_code, 0);
  EXPECT_THAT(r.err, HasSubstr("--robot"));
  EXPECT_THAT(r.err, HasSubstr("'nobody'"));
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_FALSE(std::filesystem::exists(none));

  // An accepted inter-robot constraint joins them: one component, merged by timestamp.
  backend::Constraint join;
  join.from = core::SubmapId{*server_->store().FindRobot(kRobot), 3};
  join.to = core::SubmapId{*server_->store().FindRobot("other"), 0};
  join.from_to = core::Pose2(1.0, 0.0, 0.0);
  join.information = Eigen::Matrix3d::Identity() * 100.0;
  join.type = backend::ConstraintType::kInterRobot;
  join.status = backend::ConstraintStatus::kActive;
  ASSERT_TRUE(server_->worker().AddConstraintAfterQueued(join).ok());
  r = RunAdit("trajectory get " + server + " --out " + all.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  j = LastJsonLine(r.out);
  EXPECT_EQ(j["robots"], nlohmann::json({kRobot, "other"}));
  EXPECT_EQ(j.value("component", ""), kRobot);
  EXPECT_EQ(j.value("poses", 0), 6 * kScansPerSubmap);
  text = core::ReadTrajectoryText(all.string());
  ASSERT_TRUE(text.ok()) << text.status();
  ASSERT_EQ(text->size(), size_t(6 * kScansPerSubmap));
  for (size_t i = 1; i < text->size(); ++i) EXPECT_LE((*text)[i - 1].time_s, (*text)[i].time_s);
  r = RunAdit("trajectory get " + server + " --robot other --out " + other.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  j = LastJsonLine(r.out);
  EXPECT_EQ(j.value("component", ""), kRobot);
  EXPECT_EQ(j["joined_with"], nlohmann::json({kRobot}));
  EXPECT_EQ(j.value("poses", 0), 2 * kScansPerSubmap);

  // map get draws the joined component whichever robot is asked for; robots list shows it.
  r = RunAdit("map get " + server + " --robot other --out " + (data_dir_ / "map.png").string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  j = LastJsonLine(r.out);
  EXPECT_EQ(j.value("component", ""), kRobot);
  EXPECT_EQ(j["robots"], nlohmann::json({kRobot, "other"}));
  r = RunAdit("robots list " + server);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  j = LastJsonLine(r.out);
  EXPECT_EQ(j.value("components", 0), 1);
  EXPECT_EQ(j["robots"][1]["joined_with"], nlohmann::json({kRobot}));
}

}  // namespace
}  // namespace adit::client
