#include "core/relations.h"

#include <chrono>
#include <cmath>
#include <fstream>
#include <numbers>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/carmen_reader.h"

namespace adit::core {
namespace {

using ::testing::HasSubstr;
constexpr double kDeg = std::numbers::pi / 180.0;

std::string WriteTemp(const std::string& name, const std::string& contents) {
  const std::string path = ::testing::TempDir() + "/adit_relations_" + name;
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << contents;
  return path;
}

// A curved ground-truth trajectory with times 100.0, 100.5, ...
std::vector<TimedPose2> Truth(int n) {
  std::vector<TimedPose2> t;
  for (int i = 0; i < n; ++i) {
    const double a = 0.4 * i;
    t.push_back({100.0 + 0.5 * i, Pose2(3.0 * std::cos(a), 3.0 * std::sin(a), a + 0.3 * i)});
  }
  return t;
}

TEST(RelationsTest, ReadsRelationsFileKeepingXYYaw) {
  const std::string path = WriteTemp("ok.relations",
                                     "# comment\n"
                                     "976052905.167303 976052911.885496 -0.056990 -0.128430 0.000000 "
                                     "0.000000 0.000000 -1.682210\n"
                                     "\n"
                                     "1.0 2.0 0.5 0.25 9 9 9 0.125\n");
  absl::StatusOr<std::vector<Relation>> r = ReadRelations(path);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->size(), 2u);
  EXPECT_DOUBLE_EQ((*r)[0].t1_s, 976052905.167303);
  EXPECT_DOUBLE_EQ((*r)[0].t2_s, 976052911.885496);
  EXPECT_DOUBLE_EQ((*r)[0].delta.x(), -0.056990);
  EXPECT_DOUBLE_EQ((*r)[0].delta.y(), -0.128430);
  EXPECT_DOUBLE_EQ((*r)[0].delta.theta(), -1.682210);
  EXPECT_DOUBLE_EQ((*r)[1].delta.theta(), 0.125);
}

TEST(RelationsTest, MalformedRelationIsAnErrorWithFileAndLine) {
  const std::string seven = WriteTemp("seven.relations", "1 2 3 4 5 6 7 8\n1 2 3 4 5 6 7\n");
  absl::StatusOr<std::vector<Relation>> r = ReadRelations(seven);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(std::string(r.status().message()), HasSubstr(seven + ":2: "));
  const std::string word = WriteTemp("word.relations", "\n1 2 3 4 5 6 7 x8\n");
  r = ReadRelations(word);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(std::string(r.status().message()), HasSubstr(word + ":2: "));
  const std::string nan = WriteTemp("nan.relations", "1 2 3 nan 5 6 7 8\n");
  EXPECT_FALSE(ReadRelations(nan).ok());
  EXPECT_EQ(ReadRelations(::testing::TempDir() + "/none.relations").status().code(),
            absl::StatusCode::kNotFound);
}

TEST(RelationsTest, ExactTrajectoryHasZeroErrorAndIsInvariantToAGlobalTransform) {
  const std::vector<TimedPose2> truth = Truth(12);
  std::vector<Relation> relations;
  for (int i = 0; i + 3 < 12; ++i) {
    relations.push_back({truth[i].time_s, truth[i + 3].time_s, truth[i].pose.between(truth[i + 3].pose)});
  }
  std::vector<TimedPose2> moved = truth;
  const Pose2 world_from_other(10.0, -4.0, 2.5);
  for (TimedPose2& p : moved) p.pose = world_from_other * p.pose;
  const RelationsResult r = EvaluateRelations(moved, relations);
  EXPECT_EQ(r.pairs, 9);
  EXPECT_EQ(r.missing, 0);
  EXPECT_NEAR(r.trans_mean_m, 0.0, 1e-12);
  EXPECT_NEAR(r.rot_mean_deg, 0.0, 1e-10);
}

TEST(RelationsTest, KnownPerturbationGivesExactStatisticsAndMissingPairs) {
  const std::vector<TimedPose2> truth = Truth(10);
  // Relation i has ground truth δ* = δ · E_i⁻¹, so the error δ*⁻¹ · δ is exactly E_i.
  const std::vector<Pose2> errors = {Pose2(0.3, 0.4, 0.0), Pose2(0.0, 0.0, 10 * kDeg),
                                     Pose2(-0.6, 0.8, -20 * kDeg), Pose2()};
  std::vector<Relation> relations;
  for (size_t i = 0; i < errors.size(); ++i) {
    const Pose2 delta = truth[i].pose.between(truth[i + 2].pose);
    // Timestamps as printed with 6 decimals, plus up to 0.5 ms of jitter: still matched.
    relations.push_back({truth[i].time_s + 4e-4, truth[i + 2].time_s - 5e-4, delta * errors[i].inverse()});
  }
  relations.push_back({truth[0].time_s, 99.0, Pose2()});                    // not in trajectory
  relations.push_back({truth[1].time_s + 2e-3, truth[3].time_s, Pose2()});  // beyond 1 ms
  const RelationsResult r = EvaluateRelations(truth, relations);
  EXPECT_EQ(r.pairs, 4);
  EXPECT_EQ(r.missing, 2);
  // trans [0.5, 0, 1, 0], rot [0, 10, 20, 0] deg.
  EXPECT_NEAR(r.trans_mean_m, 0.375, 1e-12);
  EXPECT_NEAR(r.trans_std_m, std::sqrt(0.171875), 1e-12);
  EXPECT_NEAR(r.trans2_mean_m2, 0.3125, 1e-12);
  EXPECT_NEAR(r.trans2_std_m2, std::sqrt(0.265625 - 0.3125 * 0.3125), 1e-12);
  EXPECT_NEAR(r.rot_mean_deg, 7.5, 1e-9);
  EXPECT_NEAR(r.rot_std_deg, std::sqrt(68.75), 1e-9);
  EXPECT_NEAR(r.rot2_mean_deg2, 125.0, 1e-7);
  EXPECT_NEAR(r.rot2_std_deg2, std::sqrt(26875.0), 1e-7);
  EXPECT_NEAR(r.trans_max_m, 1.0, 1e-12);
  EXPECT_NEAR(r.rot_max_deg, 20.0, 1e-9);
}

TEST(RelationsTest, RotationalErrorWrapsAroundPi) {
  const std::vector<TimedPose2> traj = {{1.0, Pose2(0, 0, 3.1)}, {2.0, Pose2(0, 0, -3.1)}};
  // True relative rotation -0.1 rad, trajectory gives -6.2 ≡ +0.083 rad: error 0.183 rad.
  const RelationsResult r = EvaluateRelations(traj, {{1.0, 2.0, Pose2(0, 0, -0.1)}});
  EXPECT_NEAR(r.rot_mean_deg, (2 * std::numbers::pi - 6.2 + 0.1) / kDeg, 1e-9);
}

// The benchmark check of issue 2: raw odometry on the Intel lab relations must be far off.
TEST(RelationsTest, RawOdometryOnIntelHasLargeTranslationalError) {
  const auto start = std::chrono::steady_clock::now();
  absl::StatusOr<CarmenLog> log = ReadCarmenLog(std::string(ADIT_SOURCE_DIR) + "/data/intel.clf.gz");
  ASSERT_TRUE(log.ok()) << log.status();
  absl::StatusOr<std::vector<Relation>> relations =
      ReadRelations(std::string(ADIT_SOURCE_DIR) + "/data/intel.relations");
  ASSERT_TRUE(relations.ok()) << relations.status();
  ASSERT_EQ(log->scans.size(), 13631u);
  ASSERT_EQ(relations->size(), 2984u);
  std::vector<TimedPose2> odometry;
  for (const LaserScan& s : log->scans) odometry.push_back({s.time_s, s.laser_pose});
  const RelationsResult r = EvaluateRelations(odometry, *relations);
  EXPECT_EQ(r.pairs + r.missing, 2984);
  EXPECT_EQ(r.missing, 0);
  EXPECT_GT(r.trans_mean_m, 1.0);
  EXPECT_GT(r.rot_mean_deg, 1.0);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  RecordProperty("trans_mean_m", std::to_string(r.trans_mean_m));
  RecordProperty("seconds", std::to_string(seconds));
  std::printf("intel raw odometry: pairs %lld trans %.3f ± %.3f m, rot %.3f ± %.3f deg (%.2f s)\n",
              static_cast<long long>(r.pairs), r.trans_mean_m, r.trans_std_m, r.rot_mean_deg,
              r.rot_std_deg, seconds);
}

}  // namespace
}  // namespace adit::core
