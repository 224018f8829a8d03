// End-to-end on short slices of real logs: CARMEN reader -> LocalSlam -> MapBuilder with the
// LoopClosureFinder -> per-scan trajectory -> relations metric against the benchmark's ground
// truth (the relation pairs that fall inside each slice).
#include <string>

#include <gtest/gtest.h>

#include "bench/slam_pipeline.h"
#include "core/carmen_reader.h"
#include "core/relations.h"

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

}  // namespace
}  // namespace adit::bench
