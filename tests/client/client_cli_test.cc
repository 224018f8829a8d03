// The `adit map get`, `adit graph get` and `adit robots list` commands (their own sources, built
// into adit_client_commands), run as a process against an in-process fake MapService on 127.0.0.1 port 0: files written (PNG, PGM + ROS YAML,
// g2o), one JSON line printed, token from --token or ADIT_TOKEN, one-line errors with a non-zero
// exit code.
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "core/g2o_io.h"
#include "core/grid_cells.h"
#include "core/map_io.h"
#include "tests/client/fake_services.h"
#include "tests/client/run_command.h"

namespace adit::client {
namespace {

using ::adit::client::testing::CheckAuth;
using ::adit::client::testing::FakeServer;
using ::adit::client::testing::LastJsonLine;
using ::adit::client::testing::RunAdit;
using ::adit::client::testing::RunResult;
using ::testing::HasSubstr;

core::MapImage TestImage() {
  core::MapImage image;
  image.width = 5;
  image.height = 3;
  image.resolution_m = 0.1;
  image.origin_m = {-0.5, -0.25};
  image.pixels = {0, 254, 205, 254, 0, 205, 205, 0, 205, 205, 254, 254, 254, 0, 0};
  return image;
}

class CliMapService final : public v1::MapService::Service {
 public:
  grpc::Status GetMap(grpc::ServerContext* context, const v1::GetMapRequest* request,
                      v1::GetMapResponse* response) override {
    if (grpc::Status s = CheckAuth(context); !s.ok()) return s;
    const core::MapImage image = TestImage();
    response->set_version(17);
    response->add_robots("r");
    response->add_robots("s");
    response->set_component("r");
    v1::GridGeometry* g = response->mutable_geometry();
    g->set_resolution_m(image.resolution_m);
    g->set_origin_x_m(image.origin_m.x());
    g->set_origin_y_m(image.origin_m.y());
    g->set_width(image.width);
    g->set_height(image.height);
    if (request->format() == v1::MAP_FORMAT_PGM) {
      response->set_image(core::EncodePgm(image));
    } else if (request->format() == v1::MAP_FORMAT_PNG) {
      absl::StatusOr<std::string> png = core::EncodePng(image);
      if (!png.ok()) return grpc::Status(grpc::StatusCode::INTERNAL, "png");
      response->set_image(*png);
    } else {
      return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "format: expected an image");
    }
    return grpc::Status::OK;
  }

  grpc::Status GetGraph(grpc::ServerContext* context, const v1::GetGraphRequest*,
                        v1::GetGraphResponse* response) override {
    if (grpc::Status s = CheckAuth(context); !s.ok()) return s;
    response->set_version(3);
    for (int i = 0; i < 3; ++i) {
      v1::GraphNode* n = response->add_nodes();
      n->set_robot("r");
      n->set_index(i);
      n->mutable_pose()->set_x_m(0.1 * i + 1.0 / 3.0);
      n->mutable_pose()->set_theta_rad(0.01 * i);
    }
    for (int i = 0; i < 2; ++i) {
      v1::GraphConstraint* c = response->add_constraints();
      c->set_id(i);
      c->set_from_robot("r");
      c->set_from_index(i);
      c->set_to_robot("r");
      c->set_to_index(i + 1);
      c->mutable_from_to()->set_x_m(0.1);
      const double info[9] = {500, 0.5, 0, 0.5, 400, 0, 0, 0, 900};
      for (double v : info) c->mutable_information()->add_values(v);
      c->set_type(v1::CONSTRAINT_TYPE_SEQUENTIAL);
      c->set_status(v1::CONSTRAINT_STATUS_ACTIVE);
    }
    return grpc::Status::OK;
  }

  // Two updates of a 4-cell-tile map at 0.1 m, then the end of the stream (or NOT_FOUND for the
  // robot "nobody").
  grpc::Status WatchMap(grpc::ServerContext* context, const v1::WatchMapRequest* request,
                        grpc::ServerWriter<v1::WatchMapUpdate>* writer) override {
    if (grpc::Status s = CheckAuth(context); !s.ok()) return s;
    if (request->robot() == "nobody") {
      return grpc::Status(grpc::StatusCode::NOT_FOUND, "robot: unknown robot 'nobody'");
    }
    const auto tile = [](v1::WatchMapUpdate* u, int x, uint8_t value) {
      v1::MapTile* t = u->add_tiles();
      t->set_tile_x(x);
      t->set_version(u->version());
      std::vector<uint8_t> cells(16, 0);
      for (int i = 0; i < 8; ++i) cells[size_t(i)] = value;  // the bottom two rows known
      const core::GridCells zlib(cells);
      t->set_cells_zlib(std::string(zlib.zlib()));
    };
    v1::WatchMapUpdate first;
    first.set_version(5);
    first.set_component("r");
    first.add_components("r");
    first.set_resolution_m(0.1);
    first.set_tile_size_cells(4);
    first.set_full(true);
    tile(&first, 0, 255);  // occupied
    v1::RobotStatus* r = first.add_robots();
    r->set_robot("r");
    r->set_connected(true);
    r->set_submaps_in_graph(2);
    r->set_submaps_acknowledged(3);
    r->mutable_pose()->set_x_m(0.2);
    if (!writer->Write(first)) return grpc::Status::OK;
    v1::WatchMapUpdate second = first;
    second.clear_tiles();
    second.set_version(6);
    second.set_full(false);
    tile(&second, 1, 1);  // free, beside it
    second.mutable_robots(0)->set_submaps_in_graph(3);
    v1::LoopClosure* c = second.add_loop_closures();
    c->set_status(v1::CONSTRAINT_STATUS_REJECTED);
    writer->Write(second);
    return grpc::Status::OK;
  }

  grpc::Status ListRobots(grpc::ServerContext* context, const v1::ListRobotsRequest*,
                          v1::ListRobotsResponse* response) override {
    if (grpc::Status s = CheckAuth(context); !s.ok()) return s;
    v1::RobotInfo* r = response->add_robots();
    r->set_robot("r");
    r->set_robot_id(0);
    r->set_submaps(3);
    r->set_component("r");
    r->add_joined_with("s");
    v1::RobotInfo* s = response->add_robots();
    s->set_robot("s");
    s->set_robot_id(1);
    s->set_submaps(1);
    s->set_component("r");
    s->add_joined_with("r");
    s->set_submaps_queued(1);  // behind the graph
    response->set_submaps_queued(1);
    return grpc::Status::OK;
  }
};

std::string ReadAll(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

class ClientCliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    server_ = std::make_unique<FakeServer>(std::vector<grpc::Service*>{&service_});
    ASSERT_TRUE(server_->ok());
    dir_ = std::filesystem::temp_directory_path() /
           ("adit_client_cli_" + std::to_string(getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  std::string ServerFlags() const {
    return "--server " + server_->address() + " --token " + ::adit::client::testing::kToken;
  }

  CliMapService service_;
  std::unique_ptr<FakeServer> server_;
  std::filesystem::path dir_;
};

TEST_F(ClientCliTest, MapWatchKeepsThePngYamlAndStatusCurrentUntilTheStreamEnds) {
  const std::filesystem::path out = dir_ / "live";
  RunResult r = RunAdit("map watch " + ServerFlags() + " --out " + out.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = LastJsonLine(r.out);
  EXPECT_EQ(j.value("updates", 0), 2);
  EXPECT_EQ(j.value("version", 0), 6);
  EXPECT_EQ(j.value("tiles", 0), 2);
  EXPECT_EQ(j["loop_closures"]["rejected"], 1);
  ASSERT_EQ(j["robots"].size(), 1u);
  EXPECT_EQ(j["robots"][0]["lag_submaps"], 0);
  absl::StatusOr<core::MapImage> map = core::ReadRosMap((out / "map.yaml").string());
  ASSERT_TRUE(map.ok()) << map.status();
  // Both tiles' known rows: 8 x 2 cells, occupied then free, at the lattice's origin.
  EXPECT_EQ(map->width, 8);
  EXPECT_EQ(map->height, 2);
  EXPECT_DOUBLE_EQ(map->resolution_m, 0.1);
  EXPECT_NEAR(map->origin_m.x(), 0.0, 1e-12);
  EXPECT_EQ(map->pixels[0], 0);    // occupied
  EXPECT_EQ(map->pixels[7], 254);  // free
  const nlohmann::json status = nlohmann::json::parse(ReadAll(out / "status.json"));
  EXPECT_EQ(status["version"], 6);
  EXPECT_EQ(status["robots"][0]["submaps_in_graph"], 3);
  EXPECT_EQ(status["robots"][0]["connected"], true);

  r = RunAdit("map watch " + ServerFlags() + " --out " + out.string() + " --updates 1");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(LastJsonLine(r.out).value("updates", 0), 1);

  r = RunAdit("map watch " + ServerFlags() + " --robot nobody --out " + out.string());
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("robot: unknown robot 'nobody'"));
  r = RunAdit("map watch " + ServerFlags() + " --out " + out.string() + " --min-interval 0");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("--min-interval"));
}

TEST_F(ClientCliTest, MapGetWritesPgmAndRosYamlAndPrintsJson) {
  const std::filesystem::path pgm = dir_ / "map.pgm";
  const RunResult r = RunAdit("map get " + ServerFlags() + " --out " + pgm.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = LastJsonLine(r.out);
  EXPECT_EQ(j.value("width", 0), 5);
  EXPECT_EQ(j.value("height", 0), 3);
  EXPECT_EQ(j.value("version", 0), 17);
  EXPECT_EQ(j.value("out", ""), pgm.string());
  EXPECT_EQ(j.value("component", ""), "r");
  EXPECT_EQ(j["robots"], nlohmann::json({"r", "s"}));
  ASSERT_TRUE(std::filesystem::exists(dir_ / "map.yaml"));
  absl::StatusOr<core::MapImage> read = core::ReadRosMap((dir_ / "map.yaml").string());
  ASSERT_TRUE(read.ok()) << read.status();
  EXPECT_EQ(read->pixels, TestImage().pixels);
  EXPECT_DOUBLE_EQ(read->resolution_m, 0.1);
  EXPECT_DOUBLE_EQ(read->origin_m.x(), -0.5);
  EXPECT_DOUBLE_EQ(read->origin_m.y(), -0.25);
}

TEST_F(ClientCliTest, MapGetWritesPngWithTokenFromEnvironment) {
  const std::filesystem::path png = dir_ / "map.png";
  const RunResult r =
      RunAdit("map get --server " + server_->address() + " --out " + png.string() +
                  " --resolution 0.1 --region=-1,-1,2,2",
              std::string("ADIT_TOKEN=") + ::adit::client::testing::kToken);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  absl::StatusOr<core::MapImage> decoded = core::DecodePng(ReadAll(png));
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  EXPECT_EQ(decoded->pixels, TestImage().pixels);
}

TEST_F(ClientCliTest, GraphGetWritesG2oThatReadsBack) {
  const std::filesystem::path g2o = dir_ / "graph.g2o";
  const RunResult r = RunAdit("graph get " + ServerFlags() + " --out " + g2o.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = LastJsonLine(r.out);
  EXPECT_EQ(j.value("vertices", 0), 3);
  EXPECT_EQ(j.value("edges", 0), 2);
  EXPECT_EQ(j.value("version", 0), 3);
  absl::StatusOr<core::PoseGraphFile> file = core::ReadPoseGraphFile(g2o.string());
  ASSERT_TRUE(file.ok()) << file.status();
  ASSERT_EQ(file->vertices.size(), 3u);
  EXPECT_EQ(file->vertices.at(2).x(), 0.2 + 1.0 / 3.0);  // 17 digits: exact round trip
  ASSERT_EQ(file->edges.size(), 2u);
  EXPECT_EQ(file->edges[1].from, 1);
  EXPECT_EQ(file->edges[1].to, 2);
  EXPECT_DOUBLE_EQ(file->edges[0].information(0, 1), 0.5);
  EXPECT_DOUBLE_EQ(file->edges[0].information(2, 2), 900.0);
}

TEST_F(ClientCliTest, RobotsListPrintsTheRobots) {
  const RunResult r = RunAdit("robots list " + ServerFlags());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = LastJsonLine(r.out);
  EXPECT_EQ(j.value("count", 0), 2);
  EXPECT_EQ(j.value("submaps", 0), 4);
  EXPECT_EQ(j.value("components", 0), 1);
  ASSERT_EQ(j["robots"].size(), 2u);
  EXPECT_EQ(j["robots"][1]["component"], "r");
  EXPECT_EQ(j["robots"][1]["joined_with"], nlohmann::json({"r"}));
  EXPECT_EQ(j["robots"][1]["in_graph"], 0);
  EXPECT_EQ(j["robots"][1]["queued"], 1);  // the graph's backlog
  EXPECT_EQ(j.value("queued", 0), 1);
}

TEST_F(ClientCliTest, WrongTokenAndBadOutputFailWithOneLineErrors) {
  RunResult r = RunAdit("graph get --server " + server_->address() + " --token nope --out " +
                        (dir_ / "g.g2o").string());
  EXPECT_NE(r.exit_code, 0);
  EXPECT_THAT(r.err, HasSubstr("unknown token"));
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_FALSE(std::filesystem::exists(dir_ / "g.g2o"));
  r = RunAdit("map get " + ServerFlags() + " --out " + (dir_ / "map.jpg").string());
  EXPECT_NE(r.exit_code, 0);
  EXPECT_THAT(r.err, HasSubstr(".png or .pgm"));
  r = RunAdit("map get " + ServerFlags() + " --out " + (dir_ / "m.png").string() +
              " --region 1,2,3");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_THAT(r.err, HasSubstr("--region"));
}

}  // namespace
}  // namespace adit::client
