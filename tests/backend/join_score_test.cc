// The wrong-join criterion of bench/join_bench (testing/join_score.h) on synthetic trajectories
// and transforms.
#include "testing/join_score.h"

#include <cmath>
#include <numbers>
#include <vector>

#include <gtest/gtest.h>

namespace adit::bench {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

std::vector<Eigen::Vector2d> Square(double half) {
  return {{-half, -half}, {half, -half}, {half, half}, {-half, half}};
}

TEST(FitJoinErrorTest, AgreeingFitsAreNoError) {
  const core::Pose2 fit(12.0, -3.0, 0.7);
  const JoinError e = FitJoinError(fit, fit, Square(20));
  EXPECT_NEAR(e.trans_m, 0.0, 1e-9);
  EXPECT_NEAR(e.rot_deg, 0.0, 1e-9);
  EXPECT_FALSE(IsWrongJoin(e));
}

TEST(FitJoinErrorTest, ShiftIsTheDisplacement) {
  const core::Pose2 a(1.0, 2.0, 0.3);
  const JoinError small = FitJoinError(a, a * core::Pose2(0.3, 0.0, 0.0), Square(10));
  EXPECT_NEAR(small.trans_m, 0.3, 1e-9);
  EXPECT_FALSE(IsWrongJoin(small));
  const JoinError large = FitJoinError(a, a * core::Pose2(0.0, 0.6, 0.0), Square(10));
  EXPECT_NEAR(large.trans_m, 0.6, 1e-9);
  EXPECT_TRUE(IsWrongJoin(large));
}

TEST(FitJoinErrorTest, RotationWeighsByTheLeverArm) {
  // 1° about the centre of a 2 m square moves its corners by 1.41 m · 1° = 0.025 m: right.
  const JoinError near = FitJoinError(core::Pose2(), core::Pose2(0, 0, 1 * kDeg), Square(1));
  EXPECT_NEAR(near.rot_deg, 1.0, 1e-9);
  EXPECT_NEAR(near.trans_m, std::sqrt(2.0) * 2 * std::sin(0.5 * kDeg), 1e-9);
  EXPECT_FALSE(IsWrongJoin(near));
  // The same 1° about a point 100 m away: 1.7 m, wrong.
  EXPECT_TRUE(IsWrongJoin(FitJoinError(core::Pose2(), core::Pose2(0, 0, 1 * kDeg), {{100, 0}, {101, 0}})));
  // 3° is wrong whatever the positions.
  EXPECT_TRUE(IsWrongJoin(FitJoinError(core::Pose2(), core::Pose2(0, 0, 3 * kDeg), {})));
}

TEST(FitJoinErrorTest, RotationIsWrappedAndUnsigned) {
  const JoinError e = FitJoinError(core::Pose2(0, 0, 179 * kDeg), core::Pose2(0, 0, -179 * kDeg), {});
  EXPECT_NEAR(e.rot_deg, 2.0, 1e-9);
  const JoinError f = FitJoinError(core::Pose2(0, 0, 0.5), core::Pose2(0, 0, 0.5 - 93 * kDeg), {});
  EXPECT_NEAR(f.rot_deg, 93.0, 1e-9);
  EXPECT_TRUE(IsWrongJoin(f));
}

// Robot a walks east along y = 0 for 20 m, robot b back west along y = 1 (they meet along the
// way): truth. The map holds them in one frame, `map_from_truth` away from the truth's.
ScoredTrajectory Walk(double y, double heading, const core::Pose2& map_from_truth) {
  ScoredTrajectory t;
  for (int i = 0; i <= 20; ++i) {
    const core::Pose2 truth(heading == 0 ? i : 20 - i, y, heading);
    t.truth.push_back(truth);
    t.estimate.push_back(map_from_truth * truth);
  }
  return t;
}

TEST(ScoreJoinTest, ARightJoinInAnyMapFrameIsNoError) {
  const core::Pose2 map(5, -7, 1.2);
  const JoinError e = ScoreJoin(Walk(0, 0, map), Walk(1, std::numbers::pi, map));
  EXPECT_GT(e.pairs, 100);
  EXPECT_NEAR(e.trans_m, 0, 1e-9);
  EXPECT_NEAR(e.rot_deg, 0, 1e-9);
  EXPECT_FALSE(IsWrongJoin(e));
}

TEST(ScoreJoinTest, BPlacedOffIsWrongBeyondTheThresholds) {
  const core::Pose2 map(5, -7, 1.2);
  // b 0.3 m off: right; 0.6 m off (along the walk, a corridor's aliasing): wrong.
  EXPECT_FALSE(IsWrongJoin(ScoreJoin(Walk(0, 0, map), Walk(1, std::numbers::pi, map * core::Pose2(0.3, 0, 0)))));
  const JoinError off = ScoreJoin(Walk(0, 0, map), Walk(1, std::numbers::pi, map * core::Pose2(0.6, 0, 0)));
  EXPECT_NEAR(off.trans_m, 0.6, 1e-9);
  EXPECT_TRUE(IsWrongJoin(off));
  // b turned by 93° about the truth's origin: wrong.
  const JoinError turned = ScoreJoin(Walk(0, 0, map), Walk(1, std::numbers::pi, map * core::Pose2(0, 0, 93 * kDeg)));
  EXPECT_NEAR(turned.rot_deg, 93, 1e-6);
  EXPECT_TRUE(IsWrongJoin(turned));
}

TEST(ScoreJoinTest, ARobotsOwnErrorAwayFromTheJoinIsNotTheJoins) {
  ScoredTrajectory a = Walk(0, 0, core::Pose2());
  // a's own chain bends by 20° after 40 m of further walking, far from b (more than near_m).
  for (int i = 1; i <= 20; ++i) {
    a.truth.push_back(core::Pose2(20 + 2 * i, 0, 0));
    a.estimate.push_back(core::Pose2(20, 0, 20 * kDeg) * core::Pose2(2 * i, 0, 0));
  }
  ScoredTrajectory b;
  for (int i = 0; i <= 10; ++i) {
    b.truth.push_back(core::Pose2(i, 2, 0));
    b.estimate.push_back(b.truth.back());
  }
  EXPECT_FALSE(IsWrongJoin(ScoreJoin(a, b)));
  // A fit of a's whole trajectory blames the join.
  EXPECT_TRUE(IsWrongJoin(ScoreJoin(a, b, /*near_m=*/0.1)));
}

TEST(ScoreJoinTest, RobotsThatNeverMeetAreJudgedByTheirFits) {
  const core::Pose2 map(5, -7, 1.2);
  ScoredTrajectory far = Walk(100, 0, map * core::Pose2(0, 0, 3 * kDeg));
  const JoinError e = ScoreJoin(Walk(0, 0, map), far);
  EXPECT_EQ(e.pairs, 0);
  EXPECT_NEAR(e.rot_deg, 3, 1e-6);
  EXPECT_TRUE(IsWrongJoin(e));
}

}  // namespace
}  // namespace adit::bench
