// Robots with unknown relative starts through one server, end to end (testing/multi_robot.h): the
// first 2 000 scans of the Intel log cut into two halves, each re-based to its own odometry
// frame (core/log_split.h), streamed concurrently by two robots (front-end + gRPC sink each)
// into one server. They must end as one component, and the merged trajectory (pairs across the
// two robots included) must score about as well as the same scans as one robot. The halves
// share 400 scans (the second robot starts where the first one passed ~100 s earlier): in this
// slice the second half explores new corridors and comes back to the first half's area only
// in its last ~150 scans, too late; and a join needs join.min_matches (3) consistent matches at
// places 10 m apart on both robots' paths (backend/loop_closure/join_evidence.h), which the
// 100 shared scans this test had before (two join matches in the whole run) cannot give. The
// full logs (bench/multi_robot_bench) are split without overlap.
#include <filesystem>
#include <string>

#include <gtest/gtest.h>

#include "testing/multi_robot.h"
#include "core/carmen_reader.h"
#include "core/log_split.h"
#include "core/relations.h"
#include "testing/source_dir.h"

namespace adit {
namespace {

namespace fs = std::filesystem;

TEST(MultiRobotTest, TwoHalvesWithUnknownStartsEndInOneMap) {
  const std::string dir = std::string(ADIT_SOURCE_DIR) + "/data/test/";
  auto log = core::ReadCarmenLog(dir + "intel_2000.clf.gz");
  ASSERT_TRUE(log.ok()) << log.status();
  auto relations = core::ReadRelations(dir + "intel_2000.relations");
  ASSERT_TRUE(relations.ok()) << relations.status();
  const fs::path work = fs::path(::testing::TempDir()) / "adit_multi_robot_test";

  bench::MultiRobotOptions options;
  options.data_dir = (work / "single").string();
  auto single = bench::RunMultiRobot({*log}, options);
  ASSERT_TRUE(single.ok()) << single.status();
  const core::RelationsResult one = core::EvaluateRelations(single->trajectory, *relations);

  core::LogSplitOptions split;
  split.parts = 2;
  split.overlap_scans = 400;
  auto halves = core::SplitCarmenLog(*log, split);
  ASSERT_TRUE(halves.ok()) << halves.status();
  // Re-based: the second half's odometry starts at the origin, far from where it really is.
  ASSERT_NEAR(halves->at(1).scans.front().odom_pose.translation().norm(), 0.0, 1e-9);
  options.data_dir = (work / "two").string();
  auto two = bench::RunMultiRobot(*halves, options);
  ASSERT_TRUE(two.ok()) << two.status();
  const core::RelationsResult merged = core::EvaluateRelations(two->trajectory, *relations);

  const auto& ls = two->loop_closure;
  SCOPED_TRACE(testing::Message() << "join searches " << ls.join_searches << ", global proposals "
                                  << ls.global_proposals << ", ambiguous " << ls.global_ambiguous
                                  << ", unsupported " << ls.global_unsupported << ", waiting "
                                  << two->inter_robot_waiting);
  EXPECT_EQ(two->robots, 2);
  EXPECT_EQ(two->components, 1);
  EXPECT_GT(two->inter_robot_constraints, 1);
  EXPECT_EQ(two->trajectory.size(), single->trajectory.size());
  EXPECT_EQ(merged.pairs, one.pairs);
  EXPECT_EQ(merged.missing, 0);
  // Within 25 % of the single robot here (bench/multi_robot_bench measures the full logs).
  EXPECT_LT(merged.trans_mean_m, 1.25 * one.trans_mean_m)
      << merged.trans_mean_m << " vs " << one.trans_mean_m;
  EXPECT_LT(merged.rot_mean_deg, 1.25 * one.rot_mean_deg)
      << merged.rot_mean_deg << " vs " << one.rot_mean_deg;
  EXPECT_GE(two->seconds_to_join, 0);
}

}  // namespace
}  // namespace adit
