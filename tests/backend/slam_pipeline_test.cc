// End-to-end on short slices of real logs: CARMEN reader -> LocalSlam -> MapBuilder with the
// LoopClosureFinder -> per-scan trajectory -> relations metric against the benchmark's ground
// truth (the relation pairs that fall inside each slice).
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include <gtest/gtest.h>

#include "testing/slam_pipeline.h"
#include "core/carmen_reader.h"
#include "core/relations.h"
#include "testing/source_dir.h"

namespace adit::bench {
namespace {

struct SliceResult {
  PipelineResult pipeline;
  core::RelationsResult slam, odometry;
  size_t scans = 0;
};

SliceResult RunSlice(const std::string& log_name, const std::string& relations_name) {
  SliceResult out;
  const std::string dir = std::string(ADIT_SOURCE_DIR) + "/data/";
  auto log = core::ReadCarmenLog(dir + log_name);
  EXPECT_TRUE(log.ok()) << log.status();
  auto relations = core::ReadRelations(dir + relations_name);
  EXPECT_TRUE(relations.ok()) << relations.status();
  if (!log.ok() || !relations.ok()) return out;
  out.scans = log->scans.size();
  // Only the relations whose two scans are in the slice.
  std::vector<core::TimedPose2> odometry;
  double t_max = -1e300;
  for (const auto& s : log->scans) {
    odometry.push_back({s.time_s, s.laser_pose});
    t_max = std::max(t_max, s.time_s);
  }
  std::vector<core::Relation> inside;
  for (const auto& r : *relations) {
    if (r.t1_s <= t_max && r.t2_s <= t_max) inside.push_back(r);
  }
  auto result = RunPipeline(log->scans, PipelineOptions{});
  EXPECT_TRUE(result.ok()) << result.status();
  if (!result.ok()) return out;
  out.pipeline = *result;
  out.slam = core::EvaluateRelations(result->trajectory, inside);
  out.odometry = core::EvaluateRelations(odometry, inside);
  return out;
}

TEST(SlamPipelineTest, IntelSliceMatchesGroundTruthRelations) {
  const SliceResult r = RunSlice("test/intel_1000.clf.gz", "intel.relations");
  ASSERT_EQ(r.pipeline.trajectory.size(), r.scans);  // every scan has a pose
  ASSERT_GE(r.slam.pairs, 80);
  EXPECT_EQ(r.slam.missing, 0);
  EXPECT_GT(r.pipeline.loop_closures, 0);
  EXPECT_LT(r.slam.trans_mean_m, 0.025);
  EXPECT_LT(r.slam.rot_mean_deg, 0.3);
  EXPECT_LT(r.slam.trans_max_m, 0.1);
  // Not worse than raw odometry on the same pairs (which is good at the start of intel).
  EXPECT_LT(r.slam.trans_mean_m, r.odometry.trans_mean_m);
}

TEST(SlamPipelineTest, AcesSliceMatchesGroundTruthRelations) {
  const SliceResult r = RunSlice("test/aces_700.clf.gz", "test/aces_700.relations");
  ASSERT_EQ(r.pipeline.trajectory.size(), r.scans);
  ASSERT_GE(r.slam.pairs, 100);
  EXPECT_EQ(r.slam.missing, 0);
  EXPECT_LT(r.slam.trans_mean_m, 0.05);
  EXPECT_LT(r.slam.rot_mean_deg, 0.45);
}

// The same real scans as ROBOTLASER1 messages with a 25 cm / 5 cm mount offset (the robot pose
// = laser pose ∘ offset⁻¹, the laser pose unchanged): the pipeline must work on the laser
// poses, so the per-scan trajectory is the FLASER one.
TEST(SlamPipelineTest, RobotLaserWithMountOffsetGivesTheSameLaserTrajectory) {
  const std::string dir = std::string(ADIT_SOURCE_DIR) + "/data/";
  auto flaser = core::ReadCarmenLog(dir + "test/intel_1000.clf.gz");
  ASSERT_TRUE(flaser.ok()) << flaser.status();
  std::vector<core::LaserScan> head(flaser->scans.begin(), flaser->scans.begin() + 400);
  const core::Pose2 base_from_laser(0.25, 0.05, 0.0);
  const auto path = std::filesystem::temp_directory_path() /
                    ("adit_robotlaser_" + std::to_string(::getpid()) + ".log");
  {
    std::ofstream out(path);
    out.precision(17);
    for (const core::LaserScan& s : head) {
      const core::Pose2 robot = s.laser_pose * base_from_laser.inverse();
      out << "ROBOTLASER1 0 " << s.angle_min_rad << " "
          << s.angle_increment_rad * double(s.ranges_m.size() - 1) << " " << s.angle_increment_rad
          << " " << s.max_range_m << " 0.01 0 " << s.ranges_m.size();
      for (float r : s.ranges_m) out << " " << r;
      out << " 0 " << s.laser_pose.x() << " " << s.laser_pose.y() << " " << s.laser_pose.theta()
          << " " << robot.x() << " " << robot.y() << " " << robot.theta()
          << " 0 0 0.5 0.3 0.1 " << s.time_s << " localhost " << s.time_s << "\n";
    }
  }
  auto robotlaser = core::ReadCarmenLog(path.string());
  std::filesystem::remove(path);
  ASSERT_TRUE(robotlaser.ok()) << robotlaser.status();
  ASSERT_EQ(robotlaser->scans.size(), head.size());
  EXPECT_NEAR(robotlaser->scans[100].base_from_laser.x(), 0.25, 1e-9);
  EXPECT_NEAR(robotlaser->scans[100].base_from_laser.y(), 0.05, 1e-9);
  auto a = RunPipeline(head, PipelineOptions{});
  auto b = RunPipeline(robotlaser->scans, PipelineOptions{});
  ASSERT_TRUE(a.ok()) << a.status();
  ASSERT_TRUE(b.ok()) << b.status();
  ASSERT_EQ(a->trajectory.size(), b->trajectory.size());
  double worst = 0;
  for (size_t i = 0; i < a->trajectory.size(); ++i) {
    EXPECT_EQ(a->trajectory[i].time_s, b->trajectory[i].time_s);
    worst = std::max(worst, (a->trajectory[i].pose.translation() - b->trajectory[i].pose.translation()).norm());
  }
  EXPECT_LT(worst, 1e-3);  // same laser poses in, same laser trajectory out
}

}  // namespace
}  // namespace adit::bench
