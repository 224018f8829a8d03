// `adit rbpf` end to end on the committed Intel slice (data/test/intel_1000.clf.gz): the
// outputs of docs/design.md's contract, the report keys, the last stdout line as JSON, errors.
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "core/map_io.h"
#include "core/trajectory_io.h"
#include "tests/client/run_command.h"
#include "testing/source_dir.h"

namespace adit {
namespace {

using client::testing::LastJsonLine;
using client::testing::RunAdit;

std::filesystem::path TempDir(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() /
                   ("adit_rbpf_cli_" + name + "_" + std::to_string(getpid()));
  std::filesystem::remove_all(dir);
  return dir;
}

TEST(AditRbpfTest, WritesEveryOutputAndTheContractKeys) {
  const auto out = TempDir("run");
  const std::string log = std::string(ADIT_SOURCE_DIR) + "/data/test/intel_1000.clf.gz";
  const auto r = RunAdit("rbpf " + log + " --particles 4 --seed 3 --no-progress --out " + out.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = LastJsonLine(r.out);
  ASSERT_TRUE(j.is_object()) << r.out;
  for (const char* key : {"scans", "particles", "resamplings", "seconds_total", "peak_rss_mb"}) {
    EXPECT_TRUE(j.contains(key)) << key;
  }
  EXPECT_EQ(j["scans"], 1000);
  EXPECT_EQ(j["particles"], 4);
  for (const char* file : {"map.png", "map.pgm", "map.yaml", "trajectory.txt", "trajectory.tum",
                           "graph.g2o", "report.json"}) {
    EXPECT_TRUE(std::filesystem::exists(out / file)) << file;
  }
  std::ifstream in(out / "report.json");
  const nlohmann::json report = nlohmann::json::parse(in);
  EXPECT_EQ(report["resamplings"], j["resamplings"]);
  const int64_t processed = report["scans_processed"];
  ASSERT_GT(processed, 10);
  EXPECT_EQ(report["neff"].size(), size_t(processed));
  EXPECT_EQ(report["uncertainty_volume"].size(), size_t(processed));
  EXPECT_EQ(report["resampled_at"].size(), size_t(report["resamplings"].get<int64_t>()));
  EXPECT_EQ(report["motion"]["source"], "checked");
  EXPECT_GE(report["motion"]["steps_replaced"].get<int64_t>(), 0);
  EXPECT_LE(report["motion"]["steps_replaced"].get<int64_t>(), processed - 1);
  EXPECT_GT(report["motion"]["seconds_front_end"].get<double>(), 0);
  auto trajectory = core::ReadTrajectoryText((out / "trajectory.txt").string());
  ASSERT_TRUE(trajectory.ok()) << trajectory.status();
  EXPECT_EQ(trajectory->size(), 1000u);
  auto map = core::ReadRosMap((out / "map.yaml").string());
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_GT(map->width, 100);
  std::filesystem::remove_all(out);
}

TEST(AditRbpfTest, MissingLogAndBadConfigurationFailWithOneLineErrors) {
  const auto out = TempDir("errors");
  auto r = RunAdit("rbpf /nonexistent.clf --no-progress --out " + out.string());
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.err.find("/nonexistent.clf"), std::string::npos) << r.err;
  std::filesystem::create_directories(out);
  const auto config = out / "bad.json";
  std::ofstream(config) << R"({"filter": {"particles": 10, "proposal": "improved"}})";
  r = RunAdit("rbpf " + std::string(ADIT_SOURCE_DIR) + "/data/test/intel_1000.clf.gz --no-progress --config " +
              config.string() + " --out " + out.string());
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.err.find("\"proposal\""), std::string::npos) << r.err;
  // The front-end configuration of the motion input's check: a bad key is named with its file.
  const auto frontend = out / "bad_frontend.json";
  std::ofstream(frontend) << R"({"point_filters": {"voxel_filter_size": 0.05}})";
  r = RunAdit("rbpf " + std::string(ADIT_SOURCE_DIR) + "/data/test/intel_1000.clf.gz --no-progress --frontend-config " +
              frontend.string() + " --out " + out.string());
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.err.find("bad_frontend.json"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("\"voxel_filter_size\""), std::string::npos) << r.err;
  std::filesystem::remove_all(out);
}

}  // namespace
}  // namespace adit
