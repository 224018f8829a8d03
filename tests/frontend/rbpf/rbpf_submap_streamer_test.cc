// The RBPF's submap streaming (frontend/rbpf/rbpf_submap_streamer.h) on the committed Intel
// slice (data/test/intel_1000.clf.gz): into a recording sink, every scan is sent once, in
// order, in submaps 0, 1, 2, ... at the pose it was committed with, close to the filter's own
// final trajectory; a sink's error stops the run and comes back. End to end: `adit rbpf
// --server` against the real in-process MapServer on 127.0.0.1 port 0: the server's graph gets
// every submap, the robot's trajectory is finished there, and the server's trajectory is close
// to the filter's own (a bound the odometry fails).
#include "frontend/rbpf/rbpf_submap_streamer.h"

#include <cmath>
#include <filesystem>
#include <iostream>
#include <memory>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "core/carmen_reader.h"
#include "core/submap.h"
#include "core/trajectory_io.h"
#include "frontend/rbpf/rbpf_run.h"
#include "server/map_server.h"
#include "tests/client/run_command.h"
#include "tests/server/test_util.h"
#include "testing/source_dir.h"

namespace adit::frontend {
namespace {

using client::testing::LastJsonLine;
using client::testing::RunAdit;

const char kLog[] = "/data/test/intel_1000.clf.gz";

class RecordingSink : public core::SubmapSink {
 public:
  explicit RecordingSink(int fail_at = -1) : fail_at_(fail_at) {}
  absl::Status Add(std::shared_ptr<const core::Submap> submap) override {
    if (int(submaps.size()) == fail_at_) return absl::UnavailableError("sink went away");
    submaps.push_back(std::move(submap));
    return absl::OkStatus();
  }
  absl::Status Flush() override {
    ++flushes;
    return absl::OkStatus();
  }
  const std::string& robot() const override { return robot_; }

  std::vector<std::shared_ptr<const core::Submap>> submaps;
  int flushes = 0;

 private:
  int fail_at_;
  std::string robot_ = "recorder";
};

// RMS of the translation and rotation differences of two equally long pose lists.
std::pair<double, double> RmsDifference(const std::vector<core::Pose2>& a, const std::vector<core::Pose2>& b) {
  double t = 0, r = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    t += (a[i].translation() - b[i].translation()).squaredNorm();
    r += std::pow(core::NormalizeAngle(a[i].theta() - b[i].theta()), 2);
  }
  return {std::sqrt(t / double(a.size())), std::sqrt(r / double(a.size()))};
}

RbpfOptions TestOptions() {
  RbpfOptions options;
  options.filter.particles = 8;
  options.filter.seed = 1;
  return options;
}

TEST(RbpfSubmapStreamerTest, EveryScanIsSentOnceInOrderInNumberedSubmapsAtItsCommittedPose) {
  auto log = core::ReadCarmenLog(std::string(ADIT_SOURCE_DIR) + kLog);
  ASSERT_TRUE(log.ok()) << log.status();
  RecordingSink sink;
  auto run = RunRbpf(log->scans, TestOptions(), {}, &sink);
  ASSERT_TRUE(run.ok()) << run.status();
  EXPECT_EQ(sink.flushes, 1);
  ASSERT_GE(sink.submaps.size(), 3u);
  EXPECT_EQ(run->submaps, int64_t(sink.submaps.size()));
  ASSERT_EQ(run->streamed_trajectory.size(), log->scans.size());  // every scan of the slice has beams
  size_t k = 0;
  for (size_t s = 0; s < sink.submaps.size(); ++s) {
    const core::Submap& submap = *sink.submaps[s];
    EXPECT_EQ(submap.id.index, int64_t(s));
    EXPECT_FALSE(submap.grid_cells.empty());
    EXPECT_FALSE(submap.points.empty());
    ASSERT_FALSE(submap.scan_poses.empty()) << s;
    for (const core::TimedPose2& p : submap.scan_poses) {
      ASSERT_LT(k, run->streamed_trajectory.size());
      const core::Pose2 local = submap.local_pose * p.pose;
      EXPECT_EQ(p.time_s, run->streamed_trajectory[k].time_s) << k;
      EXPECT_NEAR((local.translation() - run->streamed_trajectory[k].pose.translation()).norm(), 0, 1e-6) << k;
      ++k;
    }
    if (s > 0) {
      // The sequential constraint: the origins' relative pose on one path, close to the
      // origins as placed (which may come from an earlier best particle).
      const core::Pose2 placed = sink.submaps[s - 1]->local_pose.between(submap.local_pose);
      EXPECT_NEAR((placed.translation() - submap.previous_from_this.translation()).norm(), 0, 0.2) << s;
    }
  }
  EXPECT_EQ(k, run->streamed_trajectory.size());  // each scan in exactly one submap
  // The poses sent against the filter's final trajectory (laser poses).
  std::vector<core::Pose2> sent, own;
  for (size_t i = 0; i < log->scans.size(); ++i) {
    sent.push_back(run->streamed_trajectory[i].pose);
    own.push_back(run->trajectory[i].pose * log->scans[i].base_from_laser);
  }
  const auto [rms_m, rms_rad] = RmsDifference(sent, own);
  EXPECT_NEAR(rms_m, run->streamed_rms_change_m, 1e-9);
  EXPECT_LT(rms_m, 0.1);
  EXPECT_LT(rms_rad, 0.02);
  EXPECT_LE(rms_m, run->streamed_max_change_m + 1e-12);
}

TEST(RbpfSubmapStreamerTest, ASinkErrorStopsTheRunAndComesBack) {
  auto log = core::ReadCarmenLog(std::string(ADIT_SOURCE_DIR) + kLog);
  ASSERT_TRUE(log.ok()) << log.status();
  RecordingSink sink(/*fail_at=*/1);
  auto run = RunRbpf(log->scans, TestOptions(), {}, &sink);
  ASSERT_FALSE(run.ok());
  EXPECT_EQ(run.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_EQ(sink.submaps.size(), 1u);  // nothing after the refused one
  EXPECT_EQ(sink.flushes, 0);
}

TEST(AditRbpfServerTest, StreamsTheBestParticlesSubmapsIntoAServerWhoseTrajectoryFollowsTheFilters) {
  server::testing::TempDir dir;
  server::ServerOptions server_options;
  server_options.data_dir = dir.file("data");
  server_options.listen_address = "127.0.0.1:0";
  server_options.announce = false;
  auto server = server::MapServer::Start(server_options);
  ASSERT_TRUE(server.ok()) << server.status();
  const std::string out = dir.file("out");
  const std::string log_path = std::string(ADIT_SOURCE_DIR) + kLog;
  const auto r = RunAdit("rbpf " + log_path + " --particles 8 --seed 1 --no-progress --server " +
                         (*server)->address() + " --robot rbpf-bot --out " + out);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = LastJsonLine(r.out);
  ASSERT_TRUE(j.contains("streamed")) << r.out;
  const nlohmann::json& streamed = j["streamed"];
  const int64_t submaps = streamed["submaps"];
  EXPECT_GE(submaps, 3);
  EXPECT_EQ(streamed["server_submaps"], submaps);
  EXPECT_EQ(streamed["uploads"]["acked"], submaps);
  EXPECT_EQ(streamed["uploads"]["resent"], 0);  // sent once, never revised
  (*server)->WaitUntilIdle();
  EXPECT_EQ(int64_t((*server)->snapshot()->submaps.size()), submaps);

  auto log = core::ReadCarmenLog(log_path);
  ASSERT_TRUE(log.ok()) << log.status();
  auto own = core::ReadTrajectoryText(out + "/trajectory.txt");
  auto from_server = core::ReadTrajectoryText(out + "/server_trajectory.txt");
  ASSERT_TRUE(own.ok()) << own.status();
  ASSERT_TRUE(from_server.ok()) << from_server.status();
  ASSERT_EQ(own->size(), log->scans.size());
  ASSERT_EQ(from_server->size(), log->scans.size());
  std::vector<core::Pose2> server_poses, own_poses, odometry;
  for (size_t i = 0; i < log->scans.size(); ++i) {
    EXPECT_NEAR((*from_server)[i].time_s, (*own)[i].time_s, 1e-6) << i;
    server_poses.push_back((*from_server)[i].pose);
    own_poses.push_back((*own)[i].pose * log->scans[i].base_from_laser);
    odometry.push_back(log->scans[i].laser_pose);
  }
  // The server (its own loop closures and optimisation over the submaps) stays close to the
  // filter's trajectory; the raw odometry does not (so the bound tells them apart).
  constexpr double kBoundM = 0.05, kBoundRad = 0.01;  // measured 0.009 m, 0.0012 rad
  const auto [rms_m, rms_rad] = RmsDifference(server_poses, own_poses);
  EXPECT_LT(rms_m, kBoundM);
  EXPECT_LT(rms_rad, kBoundRad);
  const auto [odometry_m, odometry_rad] = RmsDifference(odometry, own_poses);
  EXPECT_GT(odometry_m, 2 * kBoundM);
  RecordProperty("server_vs_rbpf_rms_m", std::to_string(rms_m));
  RecordProperty("odometry_vs_rbpf_rms_m", std::to_string(odometry_m));
  std::cerr << "server vs rbpf: " << rms_m << " m, " << rms_rad << " rad; odometry vs rbpf: " << odometry_m
            << " m, " << odometry_rad << " rad\n";
}

}  // namespace
}  // namespace adit::frontend
