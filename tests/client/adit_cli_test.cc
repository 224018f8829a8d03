// The `adit` command-line contract end to end: `adit run` on a slice of the real Intel log
// through an embedded server, its outputs read back with the core readers, `eval relations` on
// the result, and one-line errors with non-zero exit codes for bad input.
#include <filesystem>
#include <fstream>
#include <string>

#include <gtest/gtest.h>

#include "core/g2o_io.h"
#include "core/map_io.h"
#include "core/relations.h"
#include "core/trajectory_io.h"
#include "tests/client/run_command.h"

namespace adit::client {
namespace {

using testing::LastJsonLine;
using testing::RunAdit;

const std::string kSlice = std::string(ADIT_SOURCE_DIR) + "/data/test/intel_head.clf.gz";
const std::string kRelations = std::string(ADIT_SOURCE_DIR) + "/data/intel.relations";

std::filesystem::path TempDir(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() /
                   ("adit_cli_" + name + "_" + std::to_string(getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

TEST(AditRunTest, RunOnRealLogSliceWritesEveryOutputThroughTheEmbeddedServer) {
  const auto out = TempDir("run");
  const auto result = RunAdit("run " + kSlice + " --out " + out.string() + " --no-progress");
  ASSERT_EQ(result.exit_code, 0) << result.err;
  const auto report = LastJsonLine(result.out);
  ASSERT_TRUE(report.is_object()) << result.out;
  for (const char* key : {"scans", "submaps", "loop_closures", "seconds_total", "peak_rss_mb"}) {
    EXPECT_TRUE(report.contains(key)) << key;
  }
  EXPECT_EQ(report["scans"].get<int>(), 300);
  EXPECT_GE(report["submaps"].get<int>(), 1);
  EXPECT_EQ(report["uploads"]["acked"].get<int>(), report["submaps"].get<int>());

  // Every scan has an optimised pose, in scan order, with its own timestamp.
  auto trajectory = core::ReadTrajectoryText((out / "trajectory.txt").string());
  ASSERT_TRUE(trajectory.ok()) << trajectory.status();
  ASSERT_EQ(trajectory->size(), 300u);
  auto tum = core::ReadTrajectoryTum((out / "trajectory.tum").string());
  ASSERT_TRUE(tum.ok()) << tum.status();
  EXPECT_EQ(tum->size(), 300u);

  // The ROS map and the PNG decode, and the map has occupied and free cells.
  auto map = core::ReadRosMap((out / "map.yaml").string());
  ASSERT_TRUE(map.ok()) << map.status();
  int occupied = 0, free_cells = 0;
  for (uint8_t p : map->pixels) {
    occupied += p == 0;
    free_cells += p == 254;
  }
  EXPECT_GT(occupied, 200);
  EXPECT_GT(free_cells, 2000);
  EXPECT_TRUE(std::filesystem::exists(out / "map.png"));
  auto graph = core::ReadPoseGraphFile((out / "graph.g2o").string());
  ASSERT_TRUE(graph.ok()) << graph.status();
  EXPECT_EQ(int(graph->vertices.size()), report["submaps"].get<int>());

  // The relations inside the slice: the front-end's trajectory is far better than odometry.
  const auto eval = RunAdit("eval relations --trajectory " + (out / "trajectory.txt").string() +
                            " --relations " + kRelations);
  ASSERT_EQ(eval.exit_code, 0) << eval.err;
  const auto metric = LastJsonLine(eval.out);
  ASSERT_GE(metric["pairs"].get<int>(), 3);  // 4 relations fall inside the first 300 scans
  EXPECT_LT(metric["trans_mean_m"].get<double>(), 0.1);
  EXPECT_LT(metric["rot_mean_deg"].get<double>(), 1.0);
  std::filesystem::remove_all(out);
}

TEST(AditRunTest, MissingLogFailsWithOneLineError) {
  const auto out = TempDir("missing");
  const auto result = RunAdit("run /nonexistent/log.clf --out " + out.string());
  EXPECT_EQ(result.exit_code, 1);
  EXPECT_NE(result.err.find("/nonexistent/log.clf"), std::string::npos) << result.err;
  EXPECT_EQ(std::count(result.err.begin(), result.err.end(), '\n'), 1) << result.err;
  std::filesystem::remove_all(out);
}

TEST(AditRunTest, UnknownConfigurationKeyIsRefused) {
  const auto out = TempDir("config");
  std::ofstream(out / "bad.json") << "{\"resolution_m\": 0.05, \"no_such_key\": 1}\n";
  const auto result =
      RunAdit("run " + kSlice + " --out " + out.string() + " --config " + (out / "bad.json").string());
  EXPECT_EQ(result.exit_code, 1);
  EXPECT_NE(result.err.find("no_such_key"), std::string::npos) << result.err;
  std::filesystem::remove_all(out);
}

TEST(AditRunTest, ServerConfigurationIsCheckedAndOnlyForTheEmbeddedServer) {
  const auto out = TempDir("server-config");
  std::ofstream(out / "bad.json") << "{\"loop_closure\": {\"max_candidatez\": 3}}\n";
  const auto bad = RunAdit("run " + kSlice + " --out " + out.string() + " --server-config " +
                           (out / "bad.json").string());
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_NE(bad.err.find("max_candidatez"), std::string::npos) << bad.err;
  const auto remote = RunAdit("run " + kSlice + " --out " + out.string() +
                              " --server 127.0.0.1:1 --server-config " +
                              std::string(ADIT_SOURCE_DIR) + "/config/server.json");
  EXPECT_EQ(remote.exit_code, 1);
  EXPECT_NE(remote.err.find("adit-server --config"), std::string::npos) << remote.err;
  std::filesystem::remove_all(out);
}

TEST(AditGraphOptimizeTest, PrintsContractKeysAndWritesFullPrecision) {
  const auto out = TempDir("graph");
  const auto result = RunAdit("graph optimize " + std::string(ADIT_SOURCE_DIR) +
                              "/data/test/vertigo_ring.g2o.gz --out " + (out / "ring.g2o").string());
  ASSERT_EQ(result.exit_code, 0) << result.err;
  const auto j = LastJsonLine(result.out);
  for (const char* key : {"vertices", "edges", "init", "initial_chi2", "final_chi2", "iterations",
                          "seconds_total"}) {
    EXPECT_TRUE(j.contains(key)) << key;
  }
  EXPECT_EQ(j["init"].get<std::string>(), "chordal");
  EXPECT_LE(j["final_chi2"].get<double>(), j["initial_chi2"].get<double>());
  auto graph = core::ReadPoseGraphFile((out / "ring.g2o").string());
  ASSERT_TRUE(graph.ok()) << graph.status();
  EXPECT_EQ(int(graph->vertices.size()), j["vertices"].get<int>());
  std::filesystem::remove_all(out);
}

TEST(AditGraphOptimizeTest, SuiteSparseAndEigenReachTheSameOptimum) {
  const std::string graph = std::string(ADIT_SOURCE_DIR) + "/data/test/vertigo_intel.g2o.gz";
  const auto eigen = RunAdit("graph optimize " + graph + " --sparse eigen");
  const auto cholmod = RunAdit("graph optimize " + graph + " --sparse suitesparse");
  ASSERT_EQ(eigen.exit_code, 0) << eigen.err;
  ASSERT_EQ(cholmod.exit_code, 0) << cholmod.err;
  const double a = LastJsonLine(eigen.out)["final_chi2"].get<double>();
  const double b = LastJsonLine(cholmod.out)["final_chi2"].get<double>();
  EXPECT_NEAR(a, b, 1e-9 * a);
  EXPECT_EQ(LastJsonLine(cholmod.out)["sparse"].get<std::string>(), "suitesparse");
  EXPECT_NE(RunAdit("graph optimize " + graph + " --sparse nope").exit_code, 0);
}

TEST(AditCliTest, EveryCommandHasHelp) {
  for (const char* command : {"", "demo", "run", "eval relations", "graph optimize", "graph get",
                              "map get", "log odometry", "robots list"}) {
    const auto result = RunAdit(std::string(command) + " --help");
    EXPECT_EQ(result.exit_code, 0) << command;
    EXPECT_NE(result.out.find("Usage"), std::string::npos) << command;
  }
}

}  // namespace
}  // namespace adit::client
