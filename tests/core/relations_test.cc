#include "core/relations.h"

#include <chrono>
#include <cmath>
#include <fstream>
#include <numbers>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/carmen_reader.h"
#include "testing/source_dir.h"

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

TEST(RelationsTest, GapBinsHaveHalfOpenEdgesAndNames) {
  ASSERT_EQ(kRelationGapBins, 4);
  EXPECT_EQ(kRelationGapBinNames[0], "lt_2s");
  EXPECT_EQ(kRelationGapBinNames[1], "lt_10s");
  EXPECT_EQ(kRelationGapBinNames[2], "lt_60s");
  EXPECT_EQ(kRelationGapBinNames[3], "ge_60s");
  EXPECT_EQ(kRelationGapEdgesS[0], 2.0);
  EXPECT_EQ(kRelationGapEdgesS[1], 10.0);
  EXPECT_EQ(kRelationGapEdgesS[2], 60.0);
  auto bin = [](double t1, double t2) { return RelationGapBin({t1, t2, Pose2()}); };
  EXPECT_EQ(bin(100.0, 100.0), 0);
  EXPECT_EQ(bin(100.0, 101.999999), 0);
  EXPECT_EQ(bin(100.0, 102.0), 1);  // an edge belongs to the upper bin
  EXPECT_EQ(bin(100.0, 109.999999), 1);
  EXPECT_EQ(bin(100.0, 110.0), 2);
  EXPECT_EQ(bin(100.0, 159.999999), 2);
  EXPECT_EQ(bin(100.0, 160.0), 3);
  EXPECT_EQ(bin(100.0, 5000.0), 3);
  EXPECT_EQ(bin(102.0, 100.0), 1);  // reversed pair: the gap is |t2 - t1|
  // Real timestamps with 6 decimals: the gap is exactly 2 s / 60 s despite the subtraction.
  EXPECT_EQ(bin(976052905.167303, 976052907.167303), 1);
  EXPECT_EQ(bin(976052905.167303, 976052907.167302), 0);
  EXPECT_EQ(bin(976052905.167303, 976052965.167303), 3);
}

// The trajectory is exact except that every pose after t = 130 s (index 60) is rotated by 10°
// about the origin, on which the truth circles at radius 3: each relation spanning the jump has
// error p2⁻¹ · J · p2, i.e. rotation 10° and translation 2 · 3 · sin(5°); the others have none.
TEST(RelationsTest, PerGapBinStatisticsOfATrajectoryWithAJump) {
  const std::vector<TimedPose2> truth = Truth(140);
  std::vector<TimedPose2> jumped = truth;
  const Pose2 jump(0.0, 0.0, 10 * kDeg);
  for (int i = 61; i < 140; ++i) jumped[i].pose = jump * truth[i].pose;
  const double e = 6.0 * std::sin(5 * kDeg);
  std::vector<Relation> relations;
  auto add = [&](int i, int j) {
    relations.push_back({truth[i].time_s, truth[j].time_s, truth[i].pose.between(truth[j].pose)});
  };
  // lt_2s: gaps 0.5, 0.5 (spans), 1.5 (spans), 1.5 -> trans [0, e, e, 0].
  add(10, 11), add(60, 61), add(59, 62), add(0, 3);
  // lt_10s: gaps exactly 2.0, 5, 4 (spans), 9.5 -> [0, 0, e, 0].
  add(0, 4), add(20, 30), add(58, 66), add(100, 119);
  // lt_60s: gaps exactly 10, 15 (both after the jump), 59 (spans) -> [0, 0, e].
  add(0, 20), add(61, 91), add(2, 120);
  // ge_60s: gaps exactly 60 (spans), 65 (spans) -> [e, e].
  add(0, 120), add(5, 135);
  relations.push_back({truth[0].time_s, 500.0, Pose2()});  // missing: in no bin
  const RelationsResult r = EvaluateRelations(jumped, relations);
  EXPECT_EQ(r.pairs, 13);
  EXPECT_EQ(r.missing, 1);
  EXPECT_NEAR(r.trans_mean_m, 6 * e / 13, 1e-12);
  EXPECT_NEAR(r.rot_mean_deg, 60.0 / 13, 1e-9);
  int64_t sum = 0;
  for (const RelationsGapStats& b : r.by_gap) sum += b.pairs;
  EXPECT_EQ(sum, r.pairs);

  const RelationsGapStats& lt2 = r.by_gap[0];
  EXPECT_EQ(lt2.pairs, 4);
  EXPECT_NEAR(lt2.trans_mean_m, e / 2, 1e-12);
  EXPECT_NEAR(lt2.trans_std_m, e / 2, 1e-12);
  EXPECT_NEAR(lt2.trans_max_m, e, 1e-12);
  EXPECT_NEAR(lt2.rot_mean_deg, 5.0, 1e-9);
  EXPECT_NEAR(lt2.rot_std_deg, 5.0, 1e-9);
  EXPECT_NEAR(lt2.rot_max_deg, 10.0, 1e-9);

  const RelationsGapStats& lt10 = r.by_gap[1];
  EXPECT_EQ(lt10.pairs, 4);
  EXPECT_NEAR(lt10.trans_mean_m, e / 4, 1e-12);
  EXPECT_NEAR(lt10.trans_std_m, e * std::sqrt(3.0) / 4, 1e-12);
  EXPECT_NEAR(lt10.trans_max_m, e, 1e-12);
  EXPECT_NEAR(lt10.rot_mean_deg, 2.5, 1e-9);
  EXPECT_NEAR(lt10.rot_std_deg, 10 * std::sqrt(3.0) / 4, 1e-9);

  const RelationsGapStats& lt60 = r.by_gap[2];
  EXPECT_EQ(lt60.pairs, 3);
  EXPECT_NEAR(lt60.trans_mean_m, e / 3, 1e-12);
  EXPECT_NEAR(lt60.trans_std_m, e * std::sqrt(2.0) / 3, 1e-12);
  EXPECT_NEAR(lt60.rot_mean_deg, 10.0 / 3, 1e-9);
  EXPECT_NEAR(lt60.rot_max_deg, 10.0, 1e-9);

  const RelationsGapStats& ge60 = r.by_gap[3];
  EXPECT_EQ(ge60.pairs, 2);
  EXPECT_NEAR(ge60.trans_mean_m, e, 1e-12);
  EXPECT_NEAR(ge60.trans_std_m, 0.0, 1e-12);
  EXPECT_NEAR(ge60.rot_mean_deg, 10.0, 1e-9);
  EXPECT_NEAR(ge60.rot_std_deg, 0.0, 1e-9);
  EXPECT_NEAR(ge60.rot_max_deg, 10.0, 1e-9);
}

TEST(RelationsTest, EmptyGapBinsAreAllZero) {
  const std::vector<TimedPose2> truth = Truth(10);
  // Only short gaps, each with a 0.5 m error.
  std::vector<Relation> relations;
  for (int i = 0; i + 1 < 10; ++i) {
    relations.push_back({truth[i].time_s, truth[i + 1].time_s,
                         truth[i].pose.between(truth[i + 1].pose) * Pose2(0.3, 0.4, 0.0).inverse()});
  }
  const RelationsResult r = EvaluateRelations(truth, relations);
  EXPECT_EQ(r.by_gap[0].pairs, 9);
  EXPECT_NEAR(r.by_gap[0].trans_mean_m, 0.5, 1e-12);
  EXPECT_NEAR(r.by_gap[0].trans_mean_m, r.trans_mean_m, 1e-15);
  EXPECT_NEAR(r.by_gap[0].trans_std_m, r.trans_std_m, 1e-15);
  for (int b = 1; b < kRelationGapBins; ++b) {
    const RelationsGapStats& s = r.by_gap[b];
    EXPECT_EQ(s.pairs, 0) << b;
    EXPECT_EQ(s.trans_mean_m, 0.0) << b;
    EXPECT_EQ(s.trans_std_m, 0.0) << b;
    EXPECT_EQ(s.rot_mean_deg, 0.0) << b;
    EXPECT_EQ(s.rot_std_deg, 0.0) << b;
    EXPECT_EQ(s.trans_max_m, 0.0) << b;
    EXPECT_EQ(s.rot_max_deg, 0.0) << b;
  }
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
