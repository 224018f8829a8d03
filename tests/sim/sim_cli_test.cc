// `adit sim worlds`, `adit sim run` and `adit eval ate` with the real binary: the worlds' JSON,
// a short run whose log and truth the core readers read (and whose odometry is not the truth),
// ATE of the truth against itself and against a rotated and shifted copy (0 after alignment) and
// against a copy with a known error, and one-line errors for bad input.
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "core/carmen_reader.h"
#include "core/trajectory_io.h"
#include "tests/client/run_command.h"

namespace adit::sim {
namespace {

using client::testing::LastJsonLine;
using client::testing::RunAdit;

std::filesystem::path TempDir(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() /
                   ("adit_sim_cli_" + name + "_" + std::to_string(getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

TEST(SimCliTest, WorldsListsTheBuiltinWorldsAsJson) {
  const auto r = RunAdit("sim worlds");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto json = LastJsonLine(r.out);
  ASSERT_TRUE(json.contains("worlds")) << r.out;
  std::vector<std::string> names;
  for (const auto& w : json["worlds"]) {
    names.push_back(w["name"]);
    EXPECT_GT(w["route_length_m"].get<double>(), 50.0);
    EXPECT_EQ(w["size_m"].size(), 2u);
  }
  EXPECT_EQ(names, (std::vector<std::string>{"corridor_loop", "nested_loops", "parallel_hallways",
                                             "mine_grid"}));
}

// A 12 s run of corridor_loop with a laser offset; returns the log path.
std::string ShortRun(const std::filesystem::path& dir) {
  const std::string log = (dir / "s.clf").string();
  const auto r = RunAdit("sim run --world corridor_loop --seed 3 --duration-s 12 --laser-offset "
                         "0.1,0,0 --p-dropout 0.01 --odom-drift 0.5 --out " + log);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  const auto json = LastJsonLine(r.out);
  EXPECT_EQ(json["scans"].get<int>(), 61) << r.out;  // 5 Hz over 0 .. 12 s
  EXPECT_EQ(json["truth"], log + ".truth");
  EXPECT_NEAR(json["seconds"].get<double>(), 12.0, 1e-9);
  EXPECT_GT(json["distance_m"].get<double>(), 3.0);
  EXPECT_FALSE(json["route_completed"].get<bool>());
  return log;
}

TEST(SimCliTest, RunWritesALogAndTruthTheReadersRead) {
  const auto dir = TempDir("run");
  const std::string log = ShortRun(dir);
  core::CarmenReaderOptions strict;
  strict.strict = true;
  absl::StatusOr<core::CarmenLog> read = core::ReadCarmenLog(log, strict);
  ASSERT_TRUE(read.ok()) << read.status();
  EXPECT_EQ(read->scans.size(), 61u);
  EXPECT_NEAR(read->scans.front().base_from_laser.x(), 0.1, 1e-6);
  absl::StatusOr<std::vector<core::TimedPose2>> truth = core::ReadTrajectoryText(log + ".truth");
  ASSERT_TRUE(truth.ok()) << truth.status();
  ASSERT_EQ(truth->size(), 61u);
  EXPECT_EQ(truth->back().time_s, read->scans.back().time_s);
  // The odometry drifts 0.5°/m: the last scan's odometry heading is off the truth.
  EXPECT_GT(std::abs(core::NormalizeAngle(read->scans.back().laser_pose.theta() -
                                          truth->back().pose.theta())),
            0.01);
}

TEST(SimCliTest, EvalAteIsZeroForTheTruthAndRigidCopiesAndKnownForAKnownError) {
  const auto dir = TempDir("ate");
  const std::string truth_path = ShortRun(dir) + ".truth";
  absl::StatusOr<std::vector<core::TimedPose2>> truth = core::ReadTrajectoryText(truth_path);
  ASSERT_TRUE(truth.ok()) << truth.status();

  auto ate = [&](const std::vector<core::TimedPose2>& trajectory, const std::string& name) {
    const std::string path = (dir / name).string();
    EXPECT_TRUE(core::WriteTrajectoryText(path, trajectory).ok());
    const auto r = RunAdit("eval ate --trajectory " + path + " --truth " + truth_path);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    return LastJsonLine(r.out);
  };
  const auto self = ate(*truth, "self.txt");
  for (const char* key : {"rmse_m", "mean_m", "rpe_trans_m", "rpe_rot_deg"}) {
    ASSERT_TRUE(self.contains(key)) << key;
    EXPECT_NEAR(self[key].get<double>(), 0.0, 1e-9) << key;
  }
  EXPECT_EQ(self["matched"].get<int>(), 61);

  // Rotated by 30° and shifted: the same after the alignment.
  const core::Pose2 moved(5.0, -3.0, 30 * M_PI / 180);
  std::vector<core::TimedPose2> rigid = *truth;
  for (core::TimedPose2& p : rigid) p.pose = moved * p.pose;
  const auto aligned = ate(rigid, "rigid.txt");
  EXPECT_NEAR(aligned["rmse_m"].get<double>(), 0.0, 1e-9);
  EXPECT_NEAR(aligned["rpe_trans_m"].get<double>(), 0.0, 1e-9);
  EXPECT_NEAR(aligned["alignment"][2].get<double>(), -30 * M_PI / 180, 1e-9);

  // Every other pose 5 cm to one side of the truth, the others 5 cm to the other side (an error
  // no rigid motion removes, with zero mean): RMSE = mean = 5 cm.
  std::vector<core::TimedPose2> noisy = *truth;
  for (size_t i = 0; i < noisy.size(); ++i) {
    noisy[i].pose = noisy[i].pose * core::Pose2(0, i % 2 == 0 ? 0.05 : -0.05, 0);
  }
  noisy.pop_back();  // an even count: the ±5 cm errors cancel in the mean
  const auto known = ate(noisy, "known.txt");
  EXPECT_NEAR(known["rmse_m"].get<double>(), 0.05, 0.002);
  EXPECT_NEAR(known["mean_m"].get<double>(), 0.05, 0.002);
}

// `adit sim world`: a world drawn from a run's scans at their true poses (LOG.truth), which
// `adit sim run --world W.yaml` drives in; a trajectory that does not fit the log is refused.
TEST(SimCliTest, WorldFromLogIsDrawnFromTheTruthAndDrivable) {
  const auto dir = TempDir("world");
  const std::string log = ShortRun(dir);
  const std::string world = (dir / "w.yaml").string();
  auto r = RunAdit("sim world --from-log " + log + " --trajectory " + log + ".truth --out " + world);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto json = LastJsonLine(r.out);
  EXPECT_EQ(json["scans"].get<int>(), 61) << r.out;
  EXPECT_EQ(json["poses_on_free"].get<int>(), 61) << r.out;
  EXPECT_EQ(json["scans_without_pose"].get<int>(), 0) << r.out;
  EXPECT_GT(json["free_area_m2"].get<double>(), 10.0) << r.out;
  EXPECT_TRUE(std::filesystem::exists(dir / "w.pgm"));
  // Drive the first metres of the logged path again, in the drawn world.
  auto truth = core::ReadTrajectory(log + ".truth");
  ASSERT_TRUE(truth.ok()) << truth.status();
  const core::Pose2& a = truth->front().pose;
  const core::Pose2& b = (*truth)[truth->size() / 2].pose;
  r = RunAdit("sim run --world " + world + " --seed 1 --waypoints '" + std::to_string(a.x()) + "," +
              std::to_string(a.y()) + ";" + std::to_string(b.x()) + "," + std::to_string(b.y()) +
              "' --out " + (dir / "again.clf").string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  json = LastJsonLine(r.out);
  EXPECT_TRUE(json["route_completed"].get<bool>()) << r.out;
  // A pose whose timestamp is no scan's: refused, naming the file.
  const std::string bad = (dir / "bad.txt").string();
  ASSERT_TRUE(core::WriteTrajectoryText(bad, {{12345.0, core::Pose2()}}).ok());
  r = RunAdit("sim world --from-log " + log + " --trajectory " + bad + " --out " + world);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.err.find(bad), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("matches no later scan"), std::string::npos) << r.err;
  r = RunAdit("sim world --from-log " + log + " --out " + (dir / "w.png").string());
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.err.find("--out"), std::string::npos) << r.err;
}

// `adit explore`: a short run writes the log with its truth, the map, the trajectory and a
// report with the keys; the active strategy runs too; bad choices and the mapper not
// built are refused by name.
TEST(SimCliTest, ExploreWritesItsFilesAndReport) {
  const auto dir = TempDir("explore");
  auto r = RunAdit("explore --world corridor_loop --particles 5 --seed 2 --time-limit-s 20 "
                   "--no-progress --out " + dir.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto json = LastJsonLine(r.out);
  for (const char* key : {"coverage", "path_length_m", "sim_time_s", "wall_s", "stopped", "ate_m",
                          "loop_closings", "decision_ms"}) {
    EXPECT_TRUE(json.contains(key)) << key << ": " << r.out;
  }
  EXPECT_EQ(json["stopped"], "time_limit") << r.out;
  EXPECT_NEAR(json["sim_time_s"].get<double>(), 20.0, 0.05);
  EXPECT_GT(json["coverage"].get<double>(), 0.0);
  for (const char* file : {"log.clf", "log.clf.truth", "map.png", "map.yaml", "trajectory.txt",
                           "report.json"}) {
    EXPECT_TRUE(std::filesystem::exists(dir / file)) << file;
  }
  r = RunAdit("explore --world corridor_loop --strategy active --stop threshold --particles 5 "
              "--time-limit-s 10 --no-progress --out " + dir.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(LastJsonLine(r.out)["stop_rule"], "threshold") << r.out;
  EXPECT_TRUE(LastJsonLine(r.out).contains("relative_error_m")) << r.out;
  for (const char* bad : {"--strategy greedy", "--stop never", "--threshold -1", "--mapper graph"}) {
    r = RunAdit(std::string("explore --world corridor_loop ") + bad + " --out " + dir.string());
    EXPECT_NE(r.exit_code, 0) << bad;
    const std::string flag(bad, std::string(bad).find(' '));
    EXPECT_NE(r.err.find(flag), std::string::npos) << bad << ": " << r.err;
  }
}

TEST(SimCliTest, BadInputGivesAOneLineErrorAndNonZeroExit) {
  const auto dir = TempDir("errors");
  const auto unknown = RunAdit("sim run --world atlantis --out " + (dir / "x.clf").string());
  EXPECT_NE(unknown.exit_code, 0);
  EXPECT_NE(unknown.err.find("unknown world 'atlantis'"), std::string::npos) << unknown.err;
  const auto bad_offset = RunAdit("sim run --world mine_grid --laser-offset 1,2 --out " +
                                  (dir / "x.clf").string());
  EXPECT_NE(bad_offset.exit_code, 0);
  EXPECT_NE(bad_offset.err.find("--laser-offset"), std::string::npos) << bad_offset.err;
  const auto bad_p = RunAdit("sim run --world mine_grid --p-dropout 2 --out " + (dir / "x.clf").string());
  EXPECT_NE(bad_p.exit_code, 0);
  EXPECT_NE(bad_p.err.find("p_dropout"), std::string::npos) << bad_p.err;
  const auto missing = RunAdit("eval ate --trajectory " + (dir / "none.txt").string() + " --truth " +
                               (dir / "none.truth").string());
  EXPECT_NE(missing.exit_code, 0);
  EXPECT_NE(missing.err.find("none.txt"), std::string::npos) << missing.err;
}

TEST(SimCliTest, SimAndEvalAteCommandsHaveHelp) {
  for (const char* command : {"sim", "sim worlds", "sim run", "eval ate"}) {
    const auto result = RunAdit(std::string(command) + " --help");
    EXPECT_EQ(result.exit_code, 0) << command;
    EXPECT_NE(result.out.find("Usage"), std::string::npos) << command;
  }
}

}  // namespace
}  // namespace adit::sim
