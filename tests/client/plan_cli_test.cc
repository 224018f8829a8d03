// `adit plan` (the real binary): offline on a small committed map_server map
// (data/test/plan_rooms.yaml: two rooms joined by a door, a pillar, unknown outside), and the
// --server form against an in-process MapServer on 127.0.0.1 port 0.
#include <filesystem>
#include <fstream>
#include <sstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/map_io.h"
#include "server/map_server.h"
#include "tests/client/run_command.h"
#include "tests/server/test_util.h"
#include "testing/source_dir.h"

namespace adit::client {
namespace {

using ::testing::HasSubstr;
using testing::LastJsonLine;
using testing::RunAdit;

const std::string kMap = std::string(ADIT_SOURCE_DIR) + "/data/test/plan_rooms.yaml";

TEST(PlanCli, PlansThroughTheDoorAndDrawsThePath) {
  const std::string png = (std::filesystem::temp_directory_path() /
                           ("adit_plan_cli_" + std::to_string(getpid()) + ".png")).string();
  const auto r = RunAdit("plan --map " + kMap + " --from 0,0,0 --to 4,0 --out " + png);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = LastJsonLine(r.out);
  ASSERT_TRUE(j.is_object()) << r.out;
  EXPECT_TRUE(j["found"].get<bool>());
  for (const char* key : {"length_m", "cost", "seconds", "path"}) EXPECT_TRUE(j.contains(key)) << key;
  // The C-space build (lazily, inside the plan) and the search are told apart.
  EXPECT_GT(j["cspace_build_seconds"].get<double>(), 0) << j;
  EXPECT_GE(j["search_seconds"].get<double>(), 0) << j;
  EXPECT_LE(j["cspace_build_seconds"].get<double>(), j["seconds"].get<double>()) << j;
  EXPECT_FALSE(j.contains("reason"));
  const auto& path = j["path"];
  ASSERT_GE(path.size(), 2u);
  EXPECT_EQ(path[0].size(), 3u);
  EXPECT_DOUBLE_EQ(path[0][0].get<double>(), 0.0);
  // The wall between the rooms (x = 2) is crossed only through the door (y in [1.6, 2.6]).
  bool crossed = false;
  for (const auto& p : path) {
    if (std::abs(p[0].get<double>() - 2.0) < 0.1) {
      crossed = true;
      EXPECT_GT(p[1].get<double>(), 1.6) << p;
      EXPECT_LT(p[1].get<double>(), 2.6) << p;
    }
  }
  EXPECT_TRUE(crossed);
  EXPECT_GT(j["length_m"].get<double>(), 4.5);  // longer than the straight 4 m through the wall
  std::ifstream in(png, std::ios::binary);
  std::stringstream bytes;
  bytes << in.rdbuf();
  auto image = core::DecodePng(bytes.str());
  ASSERT_TRUE(image.ok()) << image.status();
  EXPECT_EQ(image->width, 120);
  EXPECT_EQ(image->height, 80);
  EXPECT_NE(std::count(image->pixels.begin(), image->pixels.end(), uint8_t{96}), 0);  // the path
  std::filesystem::remove(png);
}

TEST(PlanCli, GoalInUnknownSpaceIsUnnavigableWithAReason) {
  const auto r = RunAdit("plan --map " + kMap + " --from 0,0,0 --to 8,0");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = LastJsonLine(r.out);
  EXPECT_FALSE(j["found"].get<bool>());
  EXPECT_THAT(j["reason"].get<std::string>(), HasSubstr("unnavigable"));
  EXPECT_TRUE(j["path"].empty());
}

TEST(PlanCli, BadInputIsAOneLineErrorNamingTheFlagOrFile) {
  auto r = RunAdit("plan --map " + kMap + " --from 0,0 --to 4,0");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("--from"));
  r = RunAdit("plan --map " + kMap + " --from 0,0,0 --to 4,x");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("--to"));
  r = RunAdit("plan --map /nonexistent/map.yaml --from 0,0,0 --to 4,0");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("/nonexistent/map.yaml"));
  r = RunAdit("plan --from 0,0,0 --to 4,0");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("--map"));
}

TEST(PlanCli, PlansOnAServer) {
  server::testing::TempDir dir;
  server::ServerOptions options;
  options.data_dir = dir.file("data");
  options.listen_address = "127.0.0.1:0";
  options.announce = false;
  auto server = server::MapServer::Start(options);
  ASSERT_TRUE(server.ok()) << server.status();
  auto stub = adit::v1::RobotService::NewStub(server::testing::InsecureChannel((*server)->address()));
  auto up = server::testing::Upload(*stub, "", {server::testing::MakeSubmap("alpha", 0),
                                                server::testing::MakeSubmap("alpha", 1)});
  ASSERT_EQ(up.acks.size(), 2u);
  (*server)->WaitUntilIdle();
  const std::string address = (*server)->address();
  auto r = RunAdit("plan --server " + address + " --robot alpha --from=0,-0.25,0 --to=2.5,-0.25");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  nlohmann::json j = LastJsonLine(r.out);
  EXPECT_TRUE(j["found"].get<bool>()) << j;
  EXPECT_GT(j["path"].size(), 2u);
  EXPECT_GT(j["length_m"].get<double>(), 2.0);
  // Go ahead 1 m along the robot's recent direction (+x), from a given start.
  r = RunAdit("plan --server " + address + " --robot alpha --from=0,-0.25,0 --ahead 1");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  j = LastJsonLine(r.out);
  ASSERT_EQ(j["goal"].size(), 3u) << j;
  EXPECT_NEAR(j["goal"][2].get<double>(), 0.0, 0.1);
  r = RunAdit("plan --server " + address + " --robot alpha --ahead 1 --to=1,1");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("--ahead"));
  r = RunAdit("plan --server " + address + " --robot nobody --to=2.5,-0.25");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("nobody"));
  r = RunAdit("plan --server " + address + " --to=2.5,-0.25");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("--robot"));
}

}  // namespace
}  // namespace adit::client
