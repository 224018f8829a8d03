// The `adit` command-line contract end to end: `adit run` on a slice of the real Intel log
// through an embedded server, its outputs read back with the core readers, `eval relations` on
// the result, and one-line errors with non-zero exit codes for bad input.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "core/carmen_reader.h"
#include "core/g2o_io.h"
#include "core/map_io.h"
#include "core/relations.h"
#include "core/trajectory_io.h"
#include "tests/client/run_command.h"
#include "testing/source_dir.h"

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
  // Alone on its embedded server: its own component, joined with none, the map drawn from it.
  EXPECT_EQ(report["robot"], "robot0");
  EXPECT_EQ(report["component"], "robot0");
  EXPECT_EQ(report["joined_with"], nlohmann::json::array());
  EXPECT_EQ(report["map"]["robots"], nlohmann::json({"robot0"}));
  EXPECT_GE(report["submaps"].get<int>(), 1);
  EXPECT_EQ(report["uploads"]["acked"].get<int>(), report["submaps"].get<int>());
  // What the front-end's odometry check and the loop-closure search did.
  EXPECT_EQ(report["frontend"]["scans"].get<int>(), 300);
  for (const char* key : {"matches_inconsistent", "matches_overriding_odometry",
                          "matches_confined_to_odometry", "matches_replaced_by_odometry"}) {
    EXPECT_GE(report["frontend"][key].get<int>(), 0) << key;
  }
  EXPECT_GE(report["frontend"]["matches_inconsistent"].get<int>(),
            report["frontend"]["matches_overriding_odometry"].get<int>() +
                report["frontend"]["matches_confined_to_odometry"].get<int>() +
                report["frontend"]["matches_replaced_by_odometry"].get<int>());
  EXPECT_EQ(report["loop_closure_search"]["searches"].get<int>(), report["submaps"].get<int>());
  EXPECT_TRUE(report["loop_closure_search"].contains("global_searches"));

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
  std::ofstream(out / "bad.json") << "{\"submaps\": {\"resolution_m\": 0.05}, \"no_such_key\": 1}\n";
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

// `adit run --http-listen`: the embedded server serves the live view (its URL on stderr); only on
// loopback (the embedded server has no tokens) and not with a remote --server.
TEST(AditRunTest, HttpListenServesTheEmbeddedServersPageOnLoopbackOnly) {
  const auto out = TempDir("http");
  const auto run = RunAdit("run " + kSlice + " --out " + out.string() +
                           " --no-progress --http-listen 127.0.0.1:0");
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_NE(run.err.find("adit run: live view on http://127.0.0.1:"), std::string::npos) << run.err;
  EXPECT_TRUE(LastJsonLine(run.out).is_object()) << run.out;
  const auto open = RunAdit("run " + kSlice + " --out " + out.string() + " --http-listen 0.0.0.0:0");
  EXPECT_EQ(open.exit_code, 1);
  EXPECT_NE(open.err.find("--http-listen"), std::string::npos) << open.err;
  EXPECT_NE(open.err.find("loopback"), std::string::npos) << open.err;
  const auto remote = RunAdit("run " + kSlice + " --out " + out.string() +
                              " --server 127.0.0.1:1 --http-listen 127.0.0.1:0");
  EXPECT_EQ(remote.exit_code, 1);
  EXPECT_NE(remote.err.find("adit-server --http-listen"), std::string::npos) << remote.err;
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

// Issue 27, item 10: a measurement at the edge of `double` used to exit 0 with "final_chi2":
// null and "converged": true; now the file, the line and the field are named, exit 1.
TEST(AditGraphOptimizeTest, AMeasurementBeyondItsRangeExitsNonZeroNamingFileLineAndField) {
  const auto dir = TempDir("graph_far");
  const std::string path = (dir / "far.g2o").string();
  std::ofstream(path) << "EDGE_SE2 0 1 1e308 1e308 1e308 1 0 0 1 0 1\n";
  for (const char* init : {"chordal", "odometry"}) {
    const auto result = RunAdit("graph optimize " + path + " --init " + init);
    EXPECT_EQ(result.exit_code, 1) << result.out;
    EXPECT_EQ(result.out.find("converged"), std::string::npos) << result.out;
    EXPECT_NE(result.err.find(path + ":1: EDGE_SE2: field 3 (x) '1e308' is outside"),
              std::string::npos)
        << result.err;
  }
  std::filesystem::remove_all(dir);
}

const char* const kGapBins[] = {"lt_2s", "lt_10s", "lt_60s", "ge_60s"};
const char* const kGapFields[] = {"pairs",       "trans_mean_m", "trans_std_m", "rot_mean_deg",
                                  "rot_std_deg", "trans_max_m",  "rot_max_deg"};

TEST(AditEvalRelationsTest, ByGapAndBaselineOnIntelOdometry) {
  const auto out = TempDir("eval-gap");
  const std::string odometry = (out / "odometry.txt").string();
  const auto log = RunAdit("log odometry " + std::string(ADIT_SOURCE_DIR) +
                           "/data/test/intel_1000.clf.gz --out " + odometry);
  ASSERT_EQ(log.exit_code, 0) << log.err;

  const auto plain = RunAdit("eval relations --trajectory " + odometry + " --relations " + kRelations);
  ASSERT_EQ(plain.exit_code, 0) << plain.err;
  const auto j = LastJsonLine(plain.out);
  ASSERT_TRUE(j.contains("by_gap")) << plain.out;
  EXPECT_FALSE(j.contains("baseline"));
  EXPECT_FALSE(j.contains("worse_than_baseline_bins"));
  ASSERT_EQ(j["by_gap"].size(), 4u);
  int pairs = 0;
  for (const char* bin : kGapBins) {
    ASSERT_TRUE(j["by_gap"].contains(bin)) << bin;
    EXPECT_EQ(j["by_gap"][bin].size(), 7u) << bin;
    for (const char* field : kGapFields) EXPECT_TRUE(j["by_gap"][bin].contains(field)) << bin << field;
    pairs += j["by_gap"][bin]["pairs"].get<int>();
  }
  EXPECT_EQ(pairs, j["pairs"].get<int>());
  EXPECT_GT(j["by_gap"]["lt_2s"]["pairs"].get<int>(), 0);

  // The trajectory against itself: the same numbers, and worse in no bin.
  const auto self = RunAdit("eval relations --trajectory " + odometry + " --relations " + kRelations +
                            " --baseline " + odometry);
  ASSERT_EQ(self.exit_code, 0) << self.err;
  const auto k = LastJsonLine(self.out);
  ASSERT_TRUE(k.contains("baseline")) << self.out;
  ASSERT_TRUE(k.contains("worse_than_baseline_bins")) << self.out;
  EXPECT_TRUE(k["worse_than_baseline_bins"].is_array());
  EXPECT_TRUE(k["worse_than_baseline_bins"].empty());
  nlohmann::json top = k;
  top.erase("baseline");
  top.erase("worse_than_baseline_bins");
  EXPECT_EQ(top, j);
  EXPECT_EQ(k["baseline"], j);

  const auto missing = RunAdit("eval relations --trajectory " + odometry + " --relations " + kRelations +
                               " --baseline /nonexistent/odometry.txt");
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_NE(missing.err.find("/nonexistent/odometry.txt"), std::string::npos) << missing.err;
  std::filesystem::remove_all(out);
}

TEST(AditEvalRelationsTest, WorseThanBaselineBinsComparesOnlyBinsWithPairsInBoth) {
  const auto out = TempDir("eval-baseline");
  // A straight line, one pose every 0.5 s from t = 100 s.
  std::vector<core::TimedPose2> truth;
  for (int i = 0; i < 140; ++i) truth.push_back({100.0 + 0.5 * i, core::Pose2(0.1 * i, 0.0, 0.0)});
  {
    std::ofstream rel(out / "line.relations");
    rel.precision(17);
    // Gaps 0.5 s, 5 s, 20 s and 65 s: one relation per bin, the exact relative poses.
    for (int j : {1, 10, 40, 130}) {
      const core::Pose2 d = truth[0].pose.between(truth[j].pose);
      rel << truth[0].time_s << " " << truth[j].time_s << " " << d.x() << " " << d.y() << " 0 0 0 "
          << d.theta() << "\n";
    }
  }
  // The trajectory: exact up to index 20, then shifted by 0.5 m (errs in lt_60s and ge_60s).
  std::vector<core::TimedPose2> trajectory = truth;
  for (int i = 21; i < 140; ++i) trajectory[i].pose = core::Pose2(0.0, 0.5, 0.0) * truth[i].pose;
  // The baseline: worse in lt_2s, exact in lt_10s and lt_60s, no pose for the ge_60s relation.
  std::vector<core::TimedPose2> baseline = truth;
  baseline[1].pose = core::Pose2(0.2, 0.0, 0.0) * truth[1].pose;
  baseline.erase(baseline.begin() + 130);
  ASSERT_TRUE(core::WriteTrajectoryText((out / "trajectory.txt").string(), trajectory).ok());
  ASSERT_TRUE(core::WriteTrajectoryText((out / "baseline.txt").string(), baseline).ok());

  const auto eval = RunAdit("eval relations --trajectory " + (out / "trajectory.txt").string() +
                            " --relations " + (out / "line.relations").string() + " --baseline " +
                            (out / "baseline.txt").string());
  ASSERT_EQ(eval.exit_code, 0) << eval.err;
  const auto j = LastJsonLine(eval.out);
  ASSERT_TRUE(j.is_object()) << eval.out;
  EXPECT_EQ(j["pairs"].get<int>(), 4);
  for (const char* bin : kGapBins) EXPECT_EQ(j["by_gap"][bin]["pairs"].get<int>(), 1) << bin;
  EXPECT_NEAR(j["by_gap"]["lt_60s"]["trans_mean_m"].get<double>(), 0.5, 1e-9);
  EXPECT_NEAR(j["by_gap"]["lt_2s"]["trans_mean_m"].get<double>(), 0.0, 1e-9);
  EXPECT_EQ(j["baseline"]["pairs"].get<int>(), 3);
  EXPECT_EQ(j["baseline"]["missing"].get<int>(), 1);
  EXPECT_EQ(j["baseline"]["by_gap"]["ge_60s"]["pairs"].get<int>(), 0);
  EXPECT_EQ(j["baseline"]["by_gap"]["ge_60s"]["trans_mean_m"].get<double>(), 0.0);
  EXPECT_NEAR(j["baseline"]["by_gap"]["lt_2s"]["trans_mean_m"].get<double>(), 0.2, 1e-9);
  EXPECT_EQ(j["worse_than_baseline_bins"], nlohmann::json::array({"lt_60s"}));
  std::filesystem::remove_all(out);
}

TEST(AditLogPerturbTest, WritesAReadablePerturbedLogAndPrintsContractKeys) {
  const auto out = TempDir("perturb");
  const std::string log = (out / "perturbed.clf.gz").string();
  const std::string args = "log perturb " + kSlice + " --out " + log +
                           " --rot-bias 2 --trans-scale 1.05 --rot-noise 0.5 --seed 3";
  const auto result = RunAdit(args);
  ASSERT_EQ(result.exit_code, 0) << result.err;
  const auto j = LastJsonLine(result.out);
  ASSERT_TRUE(j.is_object()) << result.out;
  for (const char* key : {"log", "out", "scans", "odometry", "rot_bias_deg_per_m", "trans_scale",
                          "rot_noise_deg_per_m", "seed", "final_diff_m", "final_diff_deg"}) {
    EXPECT_TRUE(j.contains(key)) << key;
  }
  EXPECT_EQ(j["log"].get<std::string>(), kSlice);
  EXPECT_EQ(j["out"].get<std::string>(), log);
  EXPECT_EQ(j["scans"].get<int>(), 300);
  EXPECT_EQ(j["odometry"].get<int>(), 586);
  EXPECT_DOUBLE_EQ(j["rot_bias_deg_per_m"].get<double>(), 2.0);
  EXPECT_DOUBLE_EQ(j["trans_scale"].get<double>(), 1.05);
  EXPECT_DOUBLE_EQ(j["rot_noise_deg_per_m"].get<double>(), 0.5);
  EXPECT_EQ(j["seed"].get<uint64_t>(), 3u);
  EXPECT_GT(j["final_diff_m"].get<double>(), 0.01);
  EXPECT_GT(j["final_diff_deg"].get<double>(), 0.1);

  auto read = core::ReadCarmenLog(log, {.strict = true});
  ASSERT_TRUE(read.ok()) << read.status();
  EXPECT_EQ(read->scans.size(), 300u);
  EXPECT_EQ(read->odometry.size(), 586u);

  // Deterministic: the same seed prints the same result; zero perturbation moves nothing.
  const auto again = RunAdit(args);
  ASSERT_EQ(again.exit_code, 0) << again.err;
  EXPECT_EQ(LastJsonLine(again.out)["final_diff_m"], j["final_diff_m"]);
  const auto zero = RunAdit("log perturb " + kSlice + " --out " + (out / "zero.clf").string());
  ASSERT_EQ(zero.exit_code, 0) << zero.err;
  EXPECT_LT(LastJsonLine(zero.out)["final_diff_m"].get<double>(), 1e-9);
  std::filesystem::remove_all(out);
}

TEST(AditLogPerturbTest, BadInputFailsWithOneLineError) {
  const auto out = TempDir("perturb-bad");
  const std::string log = (out / "p.clf").string();
  const auto scale = RunAdit("log perturb " + kSlice + " --out " + log + " --trans-scale 0");
  EXPECT_EQ(scale.exit_code, 1);
  EXPECT_NE(scale.err.find("trans_scale"), std::string::npos) << scale.err;
  EXPECT_EQ(std::count(scale.err.begin(), scale.err.end(), '\n'), 1) << scale.err;

  std::ofstream(out / "bad.clf") << "# header\nFLASER 3 1 2 3 0 0 0 0 0 0 1.0 nohost 1\n"
                                    "FLASER 3 1 2 0 0 0 0 0 0 2.0 nohost 2\n";
  const std::string bad = (out / "bad.clf").string();
  const auto malformed = RunAdit("log perturb " + bad + " --out " + log);
  EXPECT_EQ(malformed.exit_code, 1);
  EXPECT_NE(malformed.err.find(bad + ":3:"), std::string::npos) << malformed.err;
  EXPECT_EQ(std::count(malformed.err.begin(), malformed.err.end(), '\n'), 1) << malformed.err;
  EXPECT_FALSE(std::filesystem::exists(log));

  const auto missing = RunAdit("log perturb /nonexistent/log.clf --out " + log);
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_NE(missing.err.find("/nonexistent/log.clf"), std::string::npos) << missing.err;
  EXPECT_NE(RunAdit("log perturb " + kSlice).exit_code, 0);  // --out is required
  std::filesystem::remove_all(out);
}

const std::string kIntel1000 = std::string(ADIT_SOURCE_DIR) + "/data/test/intel_1000.clf.gz";

// Reads a trajectory file, maps every pose by `frame_from_file` and writes it to `out`.
void WriteMovedTrajectory(const std::string& in, const core::Pose2& frame_from_file,
                          const std::string& out) {
  auto trajectory = core::ReadTrajectory(in);
  ASSERT_TRUE(trajectory.ok()) << trajectory.status();
  for (core::TimedPose2& p : *trajectory) p.pose = frame_from_file * p.pose;
  ASSERT_TRUE(core::WriteTrajectoryText(out, *trajectory).ok());
}

// DIR/STEM<part>EXT.
std::string PartFile(const std::filesystem::path& dir, const std::string& stem, int part,
                     const std::string& ext) {
  std::string name = stem;
  name += std::to_string(part);
  name += ext;
  return (dir / name).string();
}

core::Pose2 PoseFromJson(const nlohmann::json& j) {
  return core::Pose2(j[0].get<double>(), j[1].get<double>(), j[2].get<double>());
}

TEST(AditLogSplitTest, PartsAreRebasedLogsAndTheirAlignedOdometryScoresAsTheWholeLog) {
  const auto out = TempDir("split");
  const auto result = RunAdit("log split " + kIntel1000 + " --parts 2 --out " + (out / "robot").string());
  ASSERT_EQ(result.exit_code, 0) << result.err;
  const auto j = LastJsonLine(result.out);
  ASSERT_TRUE(j.is_object()) << result.out;
  EXPECT_EQ(j["log"].get<std::string>(), kIntel1000);
  EXPECT_EQ(j["scans"].get<int>(), 1000);
  EXPECT_EQ(j["overlap_scans"].get<int>(), 0);
  ASSERT_EQ(j["parts"].size(), 2u);
  auto whole = core::ReadCarmenLog(kIntel1000, {.strict = true});
  ASSERT_TRUE(whole.ok()) << whole.status();
  std::vector<core::Pose2> odom_from_part;
  for (int p = 0; p < 2; ++p) {
    const auto& part = j["parts"][p];
    for (const char* key : {"file", "first_scan", "scans", "rear_scans", "odometry", "first_time_s",
                            "last_time_s", "odom_from_part", "part_from_odom"}) {
      EXPECT_TRUE(part.contains(key)) << key;
    }
    const std::string file = part["file"].get<std::string>();
    EXPECT_EQ(file, PartFile(out, "robot", p, ".clf.gz"));
    EXPECT_EQ(part["first_scan"].get<int>(), 500 * p);
    EXPECT_EQ(part["scans"].get<int>(), 500);
    EXPECT_EQ(part["first_time_s"].get<double>(), whole->scans[size_t(500 * p)].time_s);
    EXPECT_EQ(part["last_time_s"].get<double>(), whole->scans[size_t(500 * p + 499)].time_s);
    odom_from_part.push_back(PoseFromJson(part["odom_from_part"]));
    const core::Pose2 back = odom_from_part.back() * PoseFromJson(part["part_from_odom"]);
    EXPECT_NEAR(back.translation().norm() + std::abs(back.theta()), 0.0, 1e-9);
    auto read = core::ReadCarmenLog(file, {.strict = true});
    ASSERT_TRUE(read.ok()) << read.status();
    ASSERT_EQ(read->scans.size(), 500u);
    EXPECT_EQ(int(read->odometry.size()), part["odometry"].get<int>());
    EXPECT_NEAR(read->scans[0].odom_pose.translation().norm(), 0.0, 1e-6);
    EXPECT_NEAR(read->scans[0].odom_pose.theta(), 0.0, 1e-6);
  }

  // Each part's raw odometry, moved into one frame (part 0's) with the printed transforms, is
  // the whole log's odometry: merged, it scores like it, pairs across the two parts included.
  const std::string whole_odometry = (out / "whole.txt").string();
  ASSERT_EQ(RunAdit("log odometry " + kIntel1000 + " --out " + whole_odometry).exit_code, 0);
  std::vector<std::string> own, aligned;
  for (int p = 0; p < 2; ++p) {
    own.push_back(PartFile(out, "own", p, ".txt"));
    aligned.push_back(PartFile(out, "aligned", p, ".txt"));
    const auto odometry = RunAdit("log odometry " + PartFile(out, "robot", p, ".clf.gz") +
                                  " --out " + own.back());
    ASSERT_EQ(odometry.exit_code, 0) << odometry.err;
    WriteMovedTrajectory(own.back(), odom_from_part[0].inverse() * odom_from_part[size_t(p)],
                         aligned.back());
  }
  const auto single = RunAdit("eval relations --trajectory " + whole_odometry + " --relations " + kRelations);
  ASSERT_EQ(single.exit_code, 0) << single.err;
  const auto s = LastJsonLine(single.out);
  EXPECT_TRUE(s["trajectory"].is_string());
  EXPECT_FALSE(s.contains("poses_per_trajectory"));
  const auto merged = RunAdit("eval relations --trajectory " + aligned[0] + " --trajectory " +
                              aligned[1] + " --relations " + kRelations);
  ASSERT_EQ(merged.exit_code, 0) << merged.err;
  const auto m = LastJsonLine(merged.out);
  ASSERT_TRUE(m.is_object()) << merged.out;
  EXPECT_EQ(m["trajectory"], nlohmann::json::array({aligned[0], aligned[1]}));
  EXPECT_EQ(m["poses"].get<int>(), 1000);
  EXPECT_EQ(m["poses_per_trajectory"], nlohmann::json::array({500, 500}));
  EXPECT_EQ(m["duplicate_times"].get<int>(), 0);
  EXPECT_EQ(m["pairs"], s["pairs"]);
  EXPECT_EQ(m["missing"], s["missing"]);
  EXPECT_NEAR(m["trans_mean_m"].get<double>(), s["trans_mean_m"].get<double>(), 1e-5);
  EXPECT_NEAR(m["rot_mean_deg"].get<double>(), s["rot_mean_deg"].get<double>(), 1e-4);
  EXPECT_NEAR(m["trans_max_m"].get<double>(), s["trans_max_m"].get<double>(), 1e-5);
  for (const char* bin : kGapBins) EXPECT_EQ(m["by_gap"][bin]["pairs"], s["by_gap"][bin]["pairs"]) << bin;

  // Some relations span the two parts: each part alone has fewer pairs than the merged two.
  int pairs_within_parts = 0;
  for (const std::string& t : aligned) {
    const auto one = RunAdit("eval relations --trajectory " + t + " --relations " + kRelations);
    ASSERT_EQ(one.exit_code, 0) << one.err;
    pairs_within_parts += LastJsonLine(one.out)["pairs"].get<int>();
  }
  EXPECT_LT(pairs_within_parts, m["pairs"].get<int>());

  // Left in their own frames, the pairs across the parts are wrong: the same pairs, worse errors.
  const auto unaligned = RunAdit("eval relations --trajectory " + own[0] + " --trajectory " + own[1] +
                                 " --relations " + kRelations);
  ASSERT_EQ(unaligned.exit_code, 0) << unaligned.err;
  const auto u = LastJsonLine(unaligned.out);
  EXPECT_EQ(u["pairs"], s["pairs"]);
  EXPECT_GT(u["trans_max_m"].get<double>(), s["trans_max_m"].get<double>() + 0.5);
  std::filesystem::remove_all(out);
}

TEST(AditLogSplitTest, OverlapSharesScansAndMergingDropsTheRepeatedTimestamps) {
  const auto out = TempDir("split-overlap");
  const auto result = RunAdit("log split " + kIntel1000 + " --parts 3 --overlap-scans 4 --out " +
                              (out / "r.clf").string());
  ASSERT_EQ(result.exit_code, 0) << result.err;
  const auto j = LastJsonLine(result.out);
  ASSERT_EQ(j["parts"].size(), 3u);
  EXPECT_EQ(j["overlap_scans"].get<int>(), 4);
  EXPECT_EQ(j["parts"][0]["scans"].get<int>(), 338);
  EXPECT_EQ(j["parts"][1]["first_scan"].get<int>(), 334);
  EXPECT_EQ(j["parts"][2]["scans"].get<int>(), 333);
  EXPECT_EQ(j["parts"][2]["file"].get<std::string>(), (out / "r2.clf").string());
  std::vector<std::string> trajectories;
  for (int p = 0; p < 3; ++p) {
    trajectories.push_back(PartFile(out, "t", p, ".txt"));
    ASSERT_EQ(RunAdit("log odometry " + PartFile(out, "r", p, ".clf") +
                      " --out " + trajectories.back())
                  .exit_code,
              0);
  }
  const auto merged = RunAdit("eval relations --trajectory " + trajectories[0] + " --trajectory " +
                              trajectories[1] + " --trajectory " + trajectories[2] +
                              " --relations " + kRelations);
  ASSERT_EQ(merged.exit_code, 0) << merged.err;
  const auto m = LastJsonLine(merged.out);
  EXPECT_EQ(m["poses_per_trajectory"], nlohmann::json::array({338, 337, 333}));
  EXPECT_EQ(m["duplicate_times"].get<int>(), 8);
  EXPECT_EQ(m["poses"].get<int>(), 1000);
  std::filesystem::remove_all(out);
}

TEST(AditLogSplitTest, BadInputFailsWithOneLineErrorNamingTheOptionOrLine) {
  const auto out = TempDir("split-bad");
  const std::string prefix = (out / "p").string();
  for (const auto& [args, names] : std::vector<std::pair<std::string, std::string>>{
           {" --parts 0", "parts must be >= 1"},
           {" --parts 2000", "parts (2000)"},
           {" --parts 2 --overlap-scans -1", "overlap_scans must be >= 0"}}) {
    const auto r = RunAdit("log split " + kIntel1000 + " --out " + prefix + args);
    EXPECT_EQ(r.exit_code, 1) << args;
    EXPECT_NE(r.err.find(names), std::string::npos) << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  }
  std::ofstream(out / "bad.clf") << "# header\nFLASER 3 1 2 3 0 0 0 0 0 0 1.0 nohost 1\n"
                                    "FLASER 3 1 2 0 0 0 0 0 0 2.0 nohost 2\n";
  const std::string bad = (out / "bad.clf").string();
  const auto malformed = RunAdit("log split " + bad + " --parts 1 --out " + prefix);
  EXPECT_EQ(malformed.exit_code, 1);
  EXPECT_NE(malformed.err.find(bad + ":3:"), std::string::npos) << malformed.err;
  EXPECT_FALSE(std::filesystem::exists(prefix + "0.clf.gz"));
  EXPECT_NE(RunAdit("log split " + kIntel1000 + " --parts 2").exit_code, 0);  // --out is required
  EXPECT_NE(RunAdit("log split " + kIntel1000 + " --out " + prefix).exit_code, 0);  // and --parts
  std::filesystem::remove_all(out);
}

TEST(AditCliTest, EveryCommandHasHelp) {
  for (const char* command : {"", "demo", "run", "eval relations", "graph optimize", "graph get",
                              "map get", "map watch", "trajectory get", "log odometry", "log perturb",
                              "log split", "robots list"}) {
    const auto result = RunAdit(std::string(command) + " --help");
    EXPECT_EQ(result.exit_code, 0) << command;
    EXPECT_NE(result.out.find("Usage"), std::string::npos) << command;
  }
}

TEST(AditLogOdometryTest, BytesThatAreNotUtf8InAWarningAreReplacedNotAJsonError) {
  const auto dir = TempDir("utf8");
  const std::string log = (dir / "bad_bytes.clf").string();
  {
    std::ofstream out(log, std::ios::binary);
    std::string scan = "FLASER 3 1.0 1.1 1.2 0 0 0 0 0 0 1.0 robot 1.0\n";
    out << scan << "FLASER 3 1.0 \xff\xfe 1.2 0 0 0 0 0 0 2.0 robot 2.0\n" << scan;
  }
  const auto result = RunAdit("log odometry " + log);
  EXPECT_EQ(result.exit_code, 0) << result.err;
  EXPECT_EQ(result.err.find("json.exception"), std::string::npos) << result.err;
  const nlohmann::json j = LastJsonLine(result.out);
  ASSERT_TRUE(j.contains("warning_messages")) << result.out;
  ASSERT_EQ(j["warning_messages"].size(), 1u) << result.out;
  EXPECT_NE(j["warning_messages"][0].get<std::string>().find("\xef\xbf\xbd"), std::string::npos)
      << "U+FFFD for the bytes ff fe";
}

}  // namespace
}  // namespace adit::client
